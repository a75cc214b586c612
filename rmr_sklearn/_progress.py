"""Progress of the long steps of a fit or a prediction, one line a step.

Opt-in, as scikit-learn's ``verbose``: nothing is reported outside a
:func:`progress` context. The steps are marked where they start, by
:func:`report_step` (one line at each call site: choosing the weight scale,
summing the statistics, choosing the penalty and solving, the predictive
standard deviations); the reporter shows each with the time since the
context began, so the gaps between lines are what each step cost. Works the
same whether or not the output is a terminal.

The context is a :class:`~contextvars.ContextVar`: worker threads (bagged
members, dask tasks) do not inherit it, so the lines come from the thread
that entered it, in order.
"""

import sys
import time
from contextlib import contextmanager
from contextvars import ContextVar

__all__ = ["progress", "report_step", "steps_hidden"]

_reporter = ContextVar("rmr_sklearn_steps", default=None)


class _Lines:
    """Writes ``[elapsed] step`` lines to a file, or passes them to a
    callable."""

    def __init__(self, file, prefix):
        self.file = file
        self.prefix = prefix
        self.start = time.perf_counter()

    def __call__(self, text):
        line = f"{self.prefix}[{time.perf_counter() - self.start:7.1f} s] {text}"
        if callable(self.file) and not hasattr(self.file, "write"):
            self.file(line)
            return
        file = sys.stderr if self.file is None else self.file
        print(line, file=file, flush=True)


@contextmanager
def progress(file=None, *, prefix="rmr_sklearn: "):
    """Report the long steps of the fits and predictions inside, one line each.

    Each line names a step as it starts (choosing the weight scale, summing
    the statistics of the rows, choosing the penalty and solving, the
    predictive standard deviations) after the seconds since the context was
    entered; a last line, ``done``, closes it. Lines are written as they
    happen, also when the output is not a terminal (a log file, a CI job).

    Parameters
    ----------
    file : file-like or callable, default=None
        Where the lines go: a text file (``sys.stderr`` when None), or a
        function called with each line.
    prefix : str, default="rmr_sklearn: "
        Text before each line.

    Yields
    ------
    None

    See Also
    --------
    reporting_progress : the rows summed so far, for a progress bar.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor, progress
    >>> X = np.random.RandomState(0).uniform(size=(200, 2))
    >>> lines = []
    >>> with progress(lines.append):
    ...     _ = RMRegressor(n_components=20).fit(X, X[:, 0])
    >>> [line.split("] ")[1] for line in lines]  # doctest: +NORMALIZE_WHITESPACE
    ['choosing the weight scale', 'summing the statistics of 200 rows',
     'solving', 'done']
    """
    reporter = _Lines(file, prefix)
    token = _reporter.set(reporter)
    try:
        yield
    finally:
        _reporter.reset(token)
    reporter("done")


def report_step(text):
    """Mark the start of a long step for the innermost :func:`progress`
    context; nothing without one."""
    reporter = _reporter.get()
    if reporter is not None:
        reporter(text)


@contextmanager
def steps_hidden():
    """Report no step inside: the parts of a step reported as one (a tiled
    model's tiles, each a fit of its own, inside "fitting N tiles")."""
    token = _reporter.set(None)
    try:
        yield
    finally:
        _reporter.reset(token)
