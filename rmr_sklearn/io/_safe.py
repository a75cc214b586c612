"""Safe writes: a file is replaced whole, or not at all.

Every writer of :mod:`rmr_sklearn.io`, :func:`~rmr_sklearn.io.save_model` and
the ``rmr`` command write through :func:`atomic_write`, so that an error
half-way (a model that cannot be pickled, a full disk, Ctrl-C) never leaves a
truncated file where a good one was.
"""

import errno
import os
import secrets
import stat
from contextlib import contextmanager, suppress


@contextmanager
def atomic_write(path, mode="wb", **kwargs):
    """Open a new file that takes the place of ``path`` once it is complete.

    The file is created beside ``path``, in the same folder, so that the
    final rename is atomic: when the ``with`` block ends without an error the
    file is flushed to disk and renamed onto ``path`` (``os.replace``); when
    anything fails, the new file is removed and ``path`` is left as it was,
    whether it existed or not. A new file gets the permissions that the umask
    gives any new file; a file that is replaced keeps its permissions. A
    symbolic link at ``path`` stays a link: the file it points to is
    replaced.

    Parameters
    ----------
    path : str or path-like
        The file to write.
    mode : {"wb", "w"}, default="wb"
        Binary or text.
    **kwargs
        Passed to :func:`open`, e.g. ``encoding``.

    Yields
    ------
    file : file object
        The new file, open for writing.

    Raises
    ------
    IsADirectoryError
        If ``path`` is a folder.

    Examples
    --------
    >>> import os, tempfile
    >>> from rmr_sklearn.io._safe import atomic_write
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "notes.txt")
    ...     with atomic_write(path, "w") as f:
    ...         _ = f.write("kept")
    ...     try:
    ...         with atomic_write(path, "w") as f:
    ...             _ = f.write("half")
    ...             raise RuntimeError("the writer failed")
    ...     except RuntimeError:
    ...         pass
    ...     print(open(path).read(), os.listdir(folder))
    kept ['notes.txt']
    """
    target = os.path.realpath(path)
    if os.path.isdir(target):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    folder, name = os.path.split(target)
    temporary = os.path.join(folder, f".{name}.{secrets.token_hex(8)}.tmp")
    # "x": a file of our own, never one or a link that is there already; with
    # the permissions open() gives any new file.
    try:
        f = open(temporary, mode.replace("w", "x"), **kwargs)
    except OSError as exc:
        exc.filename = str(path)  # the file asked for, not our temporary name
        raise
    try:
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _keep_mode(target, temporary)
        os.replace(temporary, target)
    except BaseException as exc:
        with suppress(OSError):  # never hide the error that got us here
            os.unlink(temporary)
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)  # a full disk says which file it stopped
        raise


def _keep_mode(target, temporary):
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        return
    os.chmod(temporary, mode)
