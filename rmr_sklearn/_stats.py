"""The sufficient-statistics engine and its direct backend.

Every closed-form solve needs only sums over points (DESIGN.md section 3)::

    sum_w = Σ w,  sum_s = Σ w s,  G = Σ w s sᵀ,  c = Σ w s yᵀ,  sum_y = Σ w y,
    yy = Σ w y²

They are additive, so rows can be streamed in blocks (memory O(M² + block·M)),
summed on several threads, on dask workers, or batch by batch in partial_fit,
and still add up to exactly the single-pass statistics. This module knows
nothing of estimators: it maps blocks with a function it is given.
"""

import os
from dataclasses import dataclass, fields, replace

import numpy as np

from rmr_sklearn._parallel import compute_threads, map_in_threads, thread_count

__all__ = [
    "SufficientStats",
    "accumulate_group_stats",
    "accumulate_stats",
    "block_rows",
    "check_gram_fits_memory",
    "direct_seconds",
]

# Rows of one feature block are sized so that the block takes about this much
# memory: large enough for BLAS to run at full speed, small enough that a fit's
# peak memory does not grow with the number of points.
_BLOCK_BYTES = 32 * 2**20


@dataclass
class SufficientStats:
    """Additive sums over (weighted) rows of mapped features and targets.

    Targets and features are accumulated relative to references, ``y_offset``
    and ``s_offset`` (e.g. the targets' mean and the features at the inputs'
    mean): centring in the solver subtracts large, nearly equal numbers when
    elevations sit far from zero or when unbounded features of raw projected
    coordinates do, and the references keep those numbers small. Statistics
    add or subtract only when their references agree.

    Attributes
    ----------
    n_samples : int
        Number of rows summed.
    sum_w : float
        Sum of sample weights.
    sum_s : ndarray of shape (M,)
        Weighted sum of ``S - s_offset``.
    gram : ndarray of shape (M, M)
        ``(S - s_offset)ᵀ diag(w) (S - s_offset)``.
    cross : ndarray of shape (M, T)
        ``(S - s_offset)ᵀ diag(w) (Y - y_offset)``.
    sum_y : ndarray of shape (T,)
        Weighted sum of ``Y - y_offset``.
    yy : ndarray of shape (T,)
        Weighted sum of ``(Y - y_offset)**2``.
    y_offset : ndarray of shape (T,)
        Reference subtracted from the targets before summing.
    s_offset : ndarray of shape (M,)
        Reference subtracted from the features before summing.
    """

    n_samples: int
    sum_w: float
    sum_s: np.ndarray
    gram: np.ndarray
    cross: np.ndarray
    sum_y: np.ndarray
    yy: np.ndarray
    y_offset: np.ndarray
    s_offset: np.ndarray

    @classmethod
    def zeros(cls, y_offset, s_offset):
        """Empty statistics for ``len(s_offset)`` features and
        ``len(y_offset)`` targets."""
        y_offset = np.array(y_offset, dtype=np.float64)
        s_offset = np.array(s_offset, dtype=np.float64)
        n_components, n_targets = s_offset.shape[0], y_offset.shape[0]
        return cls(
            n_samples=0,
            sum_w=0.0,
            sum_s=np.zeros(n_components),
            gram=np.zeros((n_components, n_components)),
            cross=np.zeros((n_components, n_targets)),
            sum_y=np.zeros(n_targets),
            yy=np.zeros(n_targets),
            y_offset=y_offset,
            s_offset=s_offset,
        )

    @property
    def n_components(self):
        return self.sum_s.shape[0]

    @property
    def n_targets(self):
        return self.sum_y.shape[0]

    def _check_compatible(self, other):
        if not isinstance(other, SufficientStats):
            return NotImplemented
        if self.gram.shape != other.gram.shape or self.cross.shape != other.cross.shape:
            raise ValueError(
                "Cannot combine statistics of different shapes: "
                f"{self.n_components} features x {self.n_targets} targets and "
                f"{other.n_components} features x {other.n_targets} targets."
            )
        if not (
            np.array_equal(self.y_offset, other.y_offset)
            and np.array_equal(self.s_offset, other.s_offset)
        ):
            raise ValueError(
                "Cannot combine statistics accumulated with different references "
                "(y_offset, s_offset)."
            )
        return None

    def _combine(self, other, sign):
        return SufficientStats(
            n_samples=self.n_samples + sign * other.n_samples,
            sum_w=self.sum_w + sign * other.sum_w,
            sum_s=self.sum_s + sign * other.sum_s,
            gram=self.gram + sign * other.gram,
            cross=self.cross + sign * other.cross,
            sum_y=self.sum_y + sign * other.sum_y,
            yy=self.yy + sign * other.yy,
            y_offset=self.y_offset,
            s_offset=self.s_offset,
        )

    def __add__(self, other):
        if (bad := self._check_compatible(other)) is not None:
            return bad
        return self._combine(other, 1)

    def __sub__(self, other):
        if (bad := self._check_compatible(other)) is not None:
            return bad
        return self._combine(other, -1)

    def iadd(self, other):
        """Add ``other`` into these statistics in place (no M x M temporary)."""
        self._check_compatible(other)
        self.n_samples += other.n_samples
        self.sum_w += other.sum_w
        self.sum_s += other.sum_s
        self.gram += other.gram
        self.cross += other.cross
        self.sum_y += other.sum_y
        self.yy += other.yy
        return self

    def copy(self):
        """Statistics with arrays of their own (e.g. to keep a leading block
        without the larger statistics it views)."""
        arrays = {
            field.name: np.array(getattr(self, field.name))
            for field in fields(self)
            if isinstance(getattr(self, field.name), np.ndarray)
        }
        return replace(self, **arrays)

    def leading(self, m):
        """Statistics of the model that uses only the first ``m`` features.

        With nested mappings the m-feature Gram is the leading m x m block of
        the M-feature Gram, so one pass serves every mapping dimension.
        """
        return self.subset(slice(m))

    def subset(self, features):
        """Statistics of the model that uses only ``features`` (a slice or an
        index array): the corresponding rows and columns."""
        if not isinstance(features, slice):
            features = np.asarray(features)
        gram = (
            self.gram[features, features]
            if isinstance(features, slice)
            else self.gram[np.ix_(features, features)]
        )
        return SufficientStats(
            n_samples=self.n_samples,
            sum_w=self.sum_w,
            sum_s=self.sum_s[features],
            gram=gram,
            cross=self.cross[features],
            sum_y=self.sum_y,
            yy=self.yy,
            y_offset=self.y_offset,
            s_offset=self.s_offset[features],
        )


def available_memory():
    """Bytes of memory the operating system reports as available."""
    try:
        with open("/proc/meminfo") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def gram_bytes(n_components):
    """Bytes of one M x M float64 matrix."""
    return 8 * n_components**2


def check_gram_fits_memory(n_components, n_matrices=4):
    """Refuse, before allocating, an M x M problem that cannot fit in memory.

    Parameters
    ----------
    n_components : int
        Mapping dimension M.
    n_matrices : int, default=4
        How many M x M float64 matrices the work holds at once (a fit: one
        accumulator and about three for the solve).

    Raises
    ------
    MemoryError
        Naming ``n_components`` and the memory the work would need.
    """
    needed = gram_bytes(n_components) * n_matrices
    available = available_memory()
    if available is not None and needed > available:
        raise MemoryError(
            f"n_components={n_components} needs about {needed / 2**30:.1f} GiB for "
            f"{n_matrices} {n_components} x {n_components} float64 matrices (the "
            f"statistics and their solve), but only {available / 2**30:.1f} GiB of "
            "memory is available. Reduce n_components."
        )


def block_rows(n_components, itemsize):
    """Rows per block of features: about 32 MiB of them. The one block rule,
    for fits, predictions and SGD."""
    return max(1, _BLOCK_BYTES // (n_components * itemsize))


def _block_bounds(n_samples, batch_size, n_threads):
    """Start rows of the blocks: ``batch_size`` rows each, or, by default, the
    block rule's size evened out so that every thread gets as many blocks.
    No rows make no blocks (an empty chunk of a dask array, whose statistics
    are zero)."""
    if n_samples == 0:
        return range(0)
    n_blocks = -(-n_samples // batch_size)
    n_blocks = -(-n_blocks // n_threads) * n_threads
    return range(0, n_samples, max(1, -(-n_samples // n_blocks)))


class _Accumulator:
    """Running sums of one thread. A block's Gram ``SᵀS`` is numpy's (BLAS
    syrk, into a scratch M x M matrix that each block reuses), then added:
    numpy releases the GIL where scipy's BLAS wrappers hold it, so threads
    sum blocks at once, and the features' own products are numpy's, so one
    BLAS library runs the pass. Two copies of OpenBLAS (numpy's and
    scipy's wheels each ship one) alternating with two threads each slowed
    each other down: with scipy's in-place syrk a direct fit of 20,000 rows
    and 1,000 features took 1.25-1.32 times as long on two BLAS threads as
    on one, and ``n_jobs=2`` as long as one thread
    (``benchmarks/bench_threads.py``)."""

    def __init__(self, y_offset, s_offset):
        self.stats = SufficientStats.zeros(y_offset, s_offset)
        self._block_gram = np.empty_like(self.stats.gram)

    def add(self, S, Y, sample_weight):
        stats = self.stats
        # float32 features are widened before the products: a Gram whose
        # products are rounded to float32 is no longer the Gram of any feature
        # matrix, and at small penalties that noise costs accuracy, while the
        # widening costs one pass over the block.
        S = np.subtract(S, stats.s_offset, dtype=np.float64)
        Yc = Y - stats.y_offset
        if sample_weight is None:
            stats.sum_w += S.shape[0]
            stats.sum_s += S.sum(axis=0)
            stats.sum_y += Yc.sum(axis=0)
        else:
            stats.sum_w += float(sample_weight.sum())
            stats.sum_s += sample_weight @ S
            stats.sum_y += sample_weight @ Yc
            root_w = np.sqrt(sample_weight)[:, None]
            S *= root_w
            Yc = Yc * root_w
        stats.n_samples += S.shape[0]
        # numpy computes one triangle of SᵀS and mirrors it: exactly symmetric.
        stats.gram += np.matmul(S.T, S, out=self._block_gram)
        stats.cross += S.T @ Yc
        stats.yy += np.einsum("ij,ij->j", Yc, Yc)


def accumulate_stats(
    X,
    Y,
    featurize,
    *,
    y_offset,
    s_offset,
    sample_weight=None,
    batch_size=None,
    n_jobs=None,
    progress=None,
):
    """Stream X in row blocks, map each block and sum its statistics.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32 or float64
        Validated input rows.
    Y : ndarray of shape (n_samples, n_targets)
        Targets, float64.
    featurize : callable
        Maps a block of X rows to its (n_rows, n_components) features, in X's
        dtype; ``n_components = len(s_offset)``.
    y_offset : ndarray of shape (n_targets,)
        Reference subtracted from Y before summing.
    s_offset : ndarray of shape (n_components,)
        Reference subtracted from the features before summing.
    sample_weight : ndarray of shape (n_samples,), default=None
        Non-negative row weights; None means all ones.
    batch_size : int, default=None
        Rows per block; None picks about 32 MiB of features per block.
    n_jobs : int, default=None
        Threads that map and sum blocks (numpy's ufuncs and BLAS release the
        GIL), each with a single-threaded BLAS. None means as many as BLAS has
        (:func:`~rmr_sklearn._parallel.compute_threads`), -1 all cores; never
        more threads than blocks, nor than memory holds accumulators for.
    progress : callable, default=None
        Called with the number of rows of each block once it is summed
        (possibly from a worker thread).

    Returns
    -------
    stats : SufficientStats
        The sums over all rows. For a given ``n_jobs`` and ``batch_size`` the
        reduction order is fixed, so the result is reproducible; other values
        change it only by floating-point rounding.
    """
    n_samples, n_components = X.shape[0], len(s_offset)
    check_gram_fits_memory(n_components)
    default_rows = block_rows(n_components, X.dtype.itemsize)
    rows = default_rows if batch_size is None else batch_size
    # Per thread: an accumulator, its block Gram, and a block with its float64
    # widening.
    per_thread = 2 * gram_bytes(n_components) + rows * n_components * (
        X.dtype.itemsize + 8
    )
    available = available_memory()
    n_threads = thread_count(
        compute_threads(n_jobs),
        -(-n_samples // rows),
        bytes_per_thread=per_thread,
        available_bytes=None
        if available is None
        else available - 3 * gram_bytes(n_components),
    )
    starts = (
        range(0, n_samples, batch_size)
        if batch_size is not None
        else _block_bounds(n_samples, default_rows, n_threads)
    )
    step = starts.step

    def run(thread_index):
        # Blocks are dealt round-robin to threads and each thread sums its own
        # in order: a fixed reduction order for a given n_jobs and batch_size.
        accumulator = _Accumulator(y_offset, s_offset)
        for start in starts[thread_index::n_threads]:
            block = slice(start, start + step)
            weights = None if sample_weight is None else sample_weight[block]
            accumulator.add(featurize(X[block]), Y[block], weights)
            if progress is not None:
                progress(min(step, n_samples - start))
        return accumulator.stats

    parts = map_in_threads(run, range(n_threads), n_threads)
    total = parts[0]
    for part in parts[1:]:
        total.iadd(part)
    return total


def accumulate_group_stats(X, Y, featurize, groups, n_groups, **kwargs):
    """Statistics of each group of rows (e.g. each CV fold), in one pass.

    Every row is mapped exactly once, so all ``n_groups`` statistics together
    cost one :func:`accumulate_stats` pass; the groups' sums add up to the
    statistics of all rows. Rows are taken group by group (a copy of one
    group's rows of X at a time, never of the features).

    Parameters
    ----------
    X, Y, featurize
        As in :func:`accumulate_stats`.
    groups : ndarray of shape (n_samples,), int
        Group label of each row, in ``[0, n_groups)``.
    n_groups : int
        Number of groups; a group without rows gets zero statistics.
    **kwargs
        ``y_offset``, ``s_offset``, ``sample_weight``, ``batch_size``,
        ``n_jobs`` and ``progress``, as in :func:`accumulate_stats`.

    Returns
    -------
    stats : list of SufficientStats
        ``stats[g]`` sums the rows labelled ``g``; all share the references.
    """
    groups = np.asarray(groups)
    # The groups' statistics, and a fit's matrices besides.
    check_gram_fits_memory(len(kwargs["s_offset"]), n_matrices=n_groups + 4)
    sample_weight = kwargs.pop("sample_weight", None)
    order = np.argsort(groups, kind="stable")
    bounds = np.searchsorted(groups[order], np.arange(n_groups + 1))
    result = []
    for group in range(n_groups):
        rows = order[bounds[group] : bounds[group + 1]]
        if rows.size == 0:
            result.append(SufficientStats.zeros(kwargs["y_offset"], kwargs["s_offset"]))
            continue
        result.append(
            accumulate_stats(
                X[rows],
                Y[rows],
                featurize,
                sample_weight=None if sample_weight is None else sample_weight[rows],
                **kwargs,
            )
        )
    return result


# -- the direct backend's cost model ---------------------------------------

# Seconds per unit of work on one thread, fitted by benchmarks/calibrate_fourier.py
# (``calibrate --repeats 2``, with the nufft constants, on the 2-core
# development machine, 2026-12-18).
_DIRECT_COST = {
    "call": 3.05e-3,
    "product": 1.78e-11,  # n M²: the Gram's syrk
    "feature": 1.04e-8,  # n M: projection, sine, widening, cross terms
}
# Share of a second thread's speed that the direct backend's Gram products
# gain in the model that picks a backend (its mapping gains all of it): the
# direct statistics ran 1.76-1.98 times as fast on two threads as on one in
# the calibration's runs (2-d, 100,000 rows at M = 1000, 1,000,000 at 500).
# It was 0.1 while the nufft constants of the calibration before put nufft
# at twice its time: with those, 0.8 made auto pick direct for planet on two
# threads, 2.6 times slower.
_DIRECT_PRODUCT_THREAD_GAIN = 0.8


def _direct_work(n_samples, n_components, n_features):
    """The direct backend's work, per term of its cost model."""
    return {
        "call": 1.0,
        "product": n_samples * n_components**2,
        "feature": n_samples * n_components * (1 + n_features / 8),
    }


def direct_seconds(n_samples, n_components, n_features=2, n_threads=1):
    """Estimated seconds of the direct backend's statistics (float64 rows).

    Parameters
    ----------
    n_samples, n_components, n_features : int
    n_threads : int, default=1
        Threads of the direct backend, each with a one-thread BLAS (never
        more than its blocks of rows).

    Returns
    -------
    seconds : float
    """
    work = _direct_work(n_samples, n_components, n_features)
    seconds = {term: _DIRECT_COST[term] * units for term, units in work.items()}
    threads = max(1, min(n_threads, -(-n_samples // block_rows(n_components, 8))))
    product_threads = 1 + _DIRECT_PRODUCT_THREAD_GAIN * (threads - 1)
    return (
        seconds["call"]
        + seconds["product"] / product_threads
        + seconds["feature"] / threads
    )
