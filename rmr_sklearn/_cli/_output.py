"""What the commands show: summary tables, sizes and progress."""

import sys
import threading
from contextlib import contextmanager

# The progress bar shows only for fits that last longer than this (seconds).
PROGRESS_DELAY = 0.5


def print_table(rows):
    """Print ``(name, value)`` rows as ``name:`` and the values in a column."""
    width = max(len(name) for name, _ in rows) + 2
    for name, value in rows:
        print(f"{name + ':':<{width}}{value}")


def size(n_bytes):
    """A file size in bytes, KiB, MiB or GiB."""
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n_bytes < 1024 or unit == "GiB":
            return (
                f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.1f} {unit}"
            )
        n_bytes /= 1024


def stderr_is_terminal():
    return sys.stderr.isatty()


@contextmanager
def progress(total, quiet, prog):
    """Report what the fit inside does, on stderr: one line per long step
    (:func:`rmr_sklearn.progress`), whether or not stderr is a terminal,
    and on a terminal a tqdm bar of the rows summed."""
    if quiet:
        yield
        return
    from rmr_sklearn._progress import progress as step_lines

    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is None or not stderr_is_terminal():
        with step_lines(prefix=f"{prog}: "):
            yield
        return
    from rmr_sklearn._parallel import reporting_progress

    lock = threading.Lock()
    with tqdm(
        total=total,
        desc="summing",
        unit=" points",
        unit_scale=True,
        file=sys.stderr,
        delay=PROGRESS_DELAY,
        leave=False,
        dynamic_ncols=True,
    ) as bar:

        def update(n_rows):  # called from the fit's worker threads
            with lock:
                bar.update(n_rows)

        def line(text):
            tqdm.write(text, file=sys.stderr)

        with step_lines(line, prefix=f"{prog}: "), reporting_progress(update):
            yield
