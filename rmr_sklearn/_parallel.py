"""Thread and BLAS policy: how many threads a piece of work gets, and one
process-wide, reference-counted limit of BLAS to a single thread.

Our worker threads call numpy and BLAS, which release the GIL; each such
thread should run a single-threaded BLAS, or a 2-core machine runs 2 x n BLAS
threads. ``threadpoolctl.threadpool_limits`` changes a process-wide setting and
restores what it saw on entry, so two overlapping uses from different Python
threads restore in the wrong order (the second to leave restores the limit the
first one set, leaving BLAS at one thread for the rest of the process).
:func:`single_threaded_blas` keeps one limit for all the threads that ask for
it and restores the original settings when the last of them leaves.

The limit is set and restored from one control thread, which then ends.
OpenBLAS (0.3.30 and 0.3.31 here) ignores some requests to change its thread
count from another thread than the one that changed it before, while that
one is alive (measured): a raise from another thread than the one that
lowered it, so a restore from whichever worker happened to leave last would
silently not happen; and, while a control thread that lowered and restored
it lived on, every later ``threadpool_limits`` of the user's main thread.
"""

import threading
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar

# scipy.linalg loads scipy's own BLAS, which our worker threads' factorisations
# call: loaded with this module, it is among the libraries found once, and
# under any limit a user sets after importing an estimator.
import scipy.linalg  # noqa: F401
from joblib import effective_n_jobs
from threadpoolctl import ThreadpoolController

__all__ = [
    "blas_threads",
    "compute_threads",
    "current_progress",
    "map_in_threads",
    "reporting_progress",
    "single_threaded_blas",
    "thread_count",
]

_lock = threading.Lock()
_holders = 0
_limiter = None
_control = None
_blas_controller = None


@contextmanager
def single_threaded_blas():
    """Limit BLAS to one thread while any thread of the process is inside.

    Re-entrant and thread-safe: the first thread in sets the limit, the last
    one out restores the settings that were in place before the first came in.
    """
    global _holders, _limiter, _control
    with _lock:
        if _holders == 0:
            _control = ThreadPoolExecutor(1, thread_name_prefix="rmr-blas")
            # The libraries found once: threadpool_limits looks for them again
            # on every call (1 ms, six times in a default fit of 1,000 rows).
            _limiter = _control.submit(_blas_libraries().limit, limits=1).result()
        _holders += 1
    try:
        yield
    finally:
        with _lock:
            _holders -= 1
            if _holders == 0:
                _control.submit(_limiter.restore_original_limits).result()
                _control.shutdown()
                _limiter = _control = None


def blas_threads():
    """The threads BLAS would use here and now: 1 inside
    :func:`single_threaded_blas` (our worker threads) or under a user's
    ``threadpool_limits``/``OMP_NUM_THREADS``, else the cores BLAS was given.
    Work that runs single-threaded LAPACK routines on Python threads instead
    (a weight-scale search's candidates) takes this many, so that it uses
    the cores a threaded BLAS would, and no more."""
    return max([1] + [lib.num_threads for lib in _blas_libraries().lib_controllers])


def _blas_libraries():
    """The BLAS libraries loaded, found once (that takes a millisecond);
    their thread counts are read and set afresh on every use. A BLAS that
    another package loads later is not limited."""
    global _blas_controller
    if _blas_controller is None:
        _blas_controller = ThreadpoolController().select(user_api="blas")
    return _blas_controller


def compute_threads(n_jobs):
    """``n_jobs`` for work that would otherwise leave the cores to BLAS (a
    statistics pass, a tiled model's tiles): None is the threads BLAS has
    (its cores; 1 inside our workers or under a user's
    ``threadpool_limits``/``OMP_NUM_THREADS``), or a
    ``joblib.parallel_config`` context's n_jobs where that is more. Work on
    Python threads, each with a single-threaded BLAS, also shares out what
    lies between the products (the sines, the widening), which BLAS threads
    leave to one core: a direct fit of 40,000 rows and 1,000 features on two
    cores took 0.97 s on two BLAS threads and 0.67 s on two of these
    (``benchmarks/bench_threads.py``)."""
    if n_jobs is not None:
        return n_jobs
    return max(effective_n_jobs(None), blas_threads())


def thread_count(n_jobs, n_tasks, *, bytes_per_thread=0, available_bytes=None):
    """Threads for ``n_tasks`` independent pieces of work.

    ``n_jobs`` is resolved as joblib does (None is 1 outside a
    ``joblib.parallel_config`` context, -1 all cores); the count is at most one
    per task and, when each thread holds ``bytes_per_thread`` of its own, at
    most what ``available_bytes`` holds, but never below one: work that fits
    in memory on one thread is never refused for lack of room for more.
    """
    n_threads = max(1, min(effective_n_jobs(n_jobs), n_tasks))
    if bytes_per_thread > 0 and available_bytes is not None:
        n_threads = max(1, min(n_threads, int(available_bytes // bytes_per_thread)))
    return n_threads


def map_in_threads(func, items, n_threads):
    """``[func(item) for item in items]``, on ``n_threads`` threads (each with
    a single-threaded BLAS) when that is more than one."""
    if n_threads <= 1:
        return [func(item) for item in items]
    with single_threaded_blas(), ThreadPoolExecutor(n_threads) as pool:
        return list(pool.map(func, items))


_progress = ContextVar("rmr_sklearn_progress", default=None)


@contextmanager
def reporting_progress(callback):
    """Report the rows each fit made in this context sums, as it goes.

    ``callback(n_rows)`` is called after each block of rows of a fit's main
    pass (possibly from a worker thread; all at once for the nufft backend
    and for dask arrays). This is how the ``rmr`` command draws its progress
    bar.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor, reporting_progress
    >>> X = np.random.RandomState(0).uniform(size=(500, 2))
    >>> rows = []
    >>> with reporting_progress(rows.append):
    ...     _ = RMRegressor(n_components=50, weight_scale=2.0, alpha=1.0).fit(
    ...         X, X[:, 0]
    ...     )
    >>> sum(rows)
    500
    """
    token = _progress.set(callback)
    try:
        yield
    finally:
        _progress.reset(token)


def current_progress():
    """The callback of the innermost :func:`reporting_progress`, or None."""
    return _progress.get()
