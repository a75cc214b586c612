"""The statistics engine: the backends behind one protocol, and the choice
between them.

A backend computes, for a fitted :class:`~rmr_sklearn._mapping.FeatureMap`:

- ``stats(feature_map, X, Y, sample_weight, labels, ...)``: the
  :class:`~rmr_sklearn._stats.SufficientStats` of validated numpy rows, one
  per group of ``labels``;
- ``predict(feature_map, coef, intercept, X, ...)``: a fitted model at rows;
- ``grid(feature_map, coef, intercept, xs, ys)``: a fitted model on a grid;
- ``seconds(feature_map, X, ...)``: the modelled time of ``stats``, or None
  where the backend cannot compute them.

Two backends implement it: :data:`DIRECT` (``_stats``: row blocks mapped and
multiplied on threads; any activation) and :data:`NUFFT` (``_fourier``,
``_fourier_eval``: non-uniform FFTs for sin and cos mappings of 1 to 3
columns). Every backend returns the same statistics, so nothing downstream
knows which ran. Dask arrays are summed by ``_dask``, which runs a numpy
backend on each chunk where the chunk lives. ``"auto"`` picks by the cost
models, calibrated by ``benchmarks/calibrate_fourier.py``.

This module knows nothing of estimators.
"""

from dataclasses import dataclass

import numpy as np

from rmr_sklearn._fourier import fourier_applies, fourier_stats, stats_seconds
from rmr_sklearn._fourier_eval import (
    fourier_grid,
    fourier_predict,
    predict_fits_memory,
)
from rmr_sklearn._parallel import compute_threads, map_in_threads, thread_count
from rmr_sklearn._stats import (
    accumulate_group_stats,
    accumulate_stats,
    block_rows,
    direct_seconds,
)

__all__ = [
    "DIRECT",
    "NUFFT",
    "grid_backend",
    "in_blocks",
    "modeled_speedup",
    "predict_backend",
    "stats_backend",
    "sufficient_stats",
]

# nufft is chosen only when predicted this much faster than direct, so that the
# model's errors never make auto slower than direct...
_MARGIN = 0.6
# ... and only when direct would take this long: below it, what nufft saves is
# a few milliseconds, less than its fixed costs vary from run to run.
_MIN_DIRECT_SECONDS = 0.1
# Prediction by nufft pays off above this much direct work (points x
# features, about 0.15 s of mapping here) and for M above a few tens: the
# transform took 0.57 s for 1M points at M=1000 where direct took 14.6 s.
_PREDICT_MIN_WORK = 1e7
_PREDICT_MIN_COMPONENTS = 64


def in_blocks(function, X, rows, n_jobs):
    """``function`` over blocks of ``rows`` rows of X on threads, its (n, T)
    results concatenated in row order (bounded memory for many points)."""
    starts = range(0, X.shape[0], rows)
    n_threads = thread_count(compute_threads(n_jobs), len(starts))
    parts = map_in_threads(
        lambda start: function(X[start : start + rows]), starts, n_threads
    )
    return np.concatenate(parts) if len(parts) > 1 else parts[0]


@dataclass(frozen=True)
class _Direct:
    """Row blocks mapped and multiplied on threads, for any activation."""

    name = "direct"

    def applies(self, feature_map):
        return True

    def stats(
        self,
        feature_map,
        X,
        Y,
        sample_weight,
        labels=None,
        *,
        y_offset,
        s_offset,
        n_groups=1,
        n_jobs=None,
        batch_size=None,
        progress=None,
    ):
        common = {
            "y_offset": y_offset,
            "s_offset": s_offset,
            "sample_weight": sample_weight,
            "batch_size": batch_size,
            "n_jobs": n_jobs,
            "progress": progress,
        }
        if labels is None:
            return [accumulate_stats(X, Y, feature_map, **common)]
        return accumulate_group_stats(X, Y, feature_map, labels, n_groups, **common)

    def predict(self, feature_map, coef, intercept, X, *, n_jobs=None, batch_size=None):
        coef, intercept = coef.astype(X.dtype), intercept.astype(X.dtype)

        def predict_block(block):
            return feature_map(block) @ coef + intercept

        if X.shape[0] == 0:
            return np.empty((0, coef.shape[1]), dtype=X.dtype)
        rows = batch_size or block_rows(feature_map.n_components, X.dtype.itemsize)
        return in_blocks(predict_block, X, rows, n_jobs)

    def grid(self, feature_map, coef, intercept, xs, ys, *, n_jobs=None):
        points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
        values = self.predict(feature_map, coef, intercept, points, n_jobs=n_jobs)
        return np.moveaxis(values.reshape(ys.size, xs.size, -1), -1, 0)

    def seconds(self, feature_map, X, *, n_targets=1, n_groups=1, n_threads=1):
        return direct_seconds(
            X.shape[0], feature_map.n_components, feature_map.n_features, n_threads
        )


@dataclass(frozen=True)
class _Fourier:
    """Non-uniform FFTs for sin and cos mappings of 1 to 3 columns: about
    n + M² work for the statistics and n + M for predictions, instead of
    n M² and n M; grids by exact separable products."""

    name = "nufft"

    def applies(self, feature_map):
        return fourier_applies(feature_map)

    def stats(
        self,
        feature_map,
        X,
        Y,
        sample_weight,
        labels=None,
        *,
        y_offset,
        s_offset,
        n_groups=1,
        n_jobs=None,
        batch_size=None,
        progress=None,
    ):
        stats = fourier_stats(
            feature_map,
            X,
            Y,
            sample_weight,
            labels,
            y_offset=y_offset,
            s_offset=s_offset,
            n_groups=n_groups,
            n_threads=thread_count(compute_threads(n_jobs), X.shape[0]),
        )
        if progress is not None:
            progress(X.shape[0])
        return stats

    def predict(self, feature_map, coef, intercept, X, *, n_jobs=None, batch_size=None):
        n_threads = thread_count(compute_threads(n_jobs), X.shape[0])
        prediction = fourier_predict(
            feature_map, coef, intercept, X, n_threads=n_threads
        )
        return prediction.astype(X.dtype, copy=False)

    def grid(self, feature_map, coef, intercept, xs, ys, *, n_jobs=None):
        return fourier_grid(feature_map, coef, intercept, xs, ys)

    def seconds(self, feature_map, X, *, n_targets=1, n_groups=1, n_threads=1):
        return stats_seconds(
            feature_map,
            X,
            n_targets=n_targets,
            n_groups=n_groups,
            n_threads=n_threads,
        )


DIRECT = _Direct()
NUFFT = _Fourier()
_BY_NAME = {DIRECT.name: DIRECT, NUFFT.name: NUFFT}


def _clearly_faster(fourier, direct):
    return fourier < _MARGIN * direct and direct > _MIN_DIRECT_SECONDS


def stats_backend(algorithm, feature_map, X, *, n_targets=1, n_groups=1, n_threads=1):
    """The backend of the statistics of rows ``X``: the one ``algorithm``
    names, or for "auto" nufft where its cost model predicts it clearly
    faster than direct, else direct. A named nufft that cannot compute this
    mapping is an error naming the fix."""
    if algorithm == "nufft" and not NUFFT.applies(feature_map):
        raise ValueError(
            "algorithm='nufft' computes sin and cos mappings of 1 to 3 input "
            f"columns; this one has activation={feature_map.activation!r} and "
            f"{feature_map.n_features} columns. Use algorithm='auto' or 'direct'."
        )
    if algorithm != "auto":
        return _BY_NAME[algorithm]
    work = {"n_targets": n_targets, "n_groups": n_groups, "n_threads": n_threads}
    fourier = NUFFT.seconds(feature_map, X, **work)
    if fourier is not None and _clearly_faster(
        fourier, DIRECT.seconds(feature_map, X, **work)
    ):
        return NUFFT
    return DIRECT


def modeled_speedup(feature_map, X, *, algorithm="auto", n_threads=1):
    """How many times faster than direct the statistics of ``X`` are, by the
    cost models, with the backend ``algorithm`` runs (1 for direct): what a
    caller budgeting work by a direct fit's cost divides it by."""
    if algorithm == "direct":
        return 1.0
    fourier = NUFFT.seconds(feature_map, X, n_threads=n_threads)
    if fourier is None:
        return 1.0
    direct = DIRECT.seconds(feature_map, X, n_threads=n_threads)
    if algorithm == "auto" and not _clearly_faster(fourier, direct):
        return 1.0
    return max(1.0, direct / fourier)


def predict_backend(algorithm, feature_map, X, *, n_targets=1, n_threads=1):
    """The backend that evaluates a fitted model at rows ``X``: for "auto",
    nufft where it is clearly faster than mapping the rows (and its grid fits
    in memory), else direct; a named nufft where it applies."""
    if algorithm == "direct" or not NUFFT.applies(feature_map):
        return DIRECT
    if algorithm == "nufft":
        return NUFFT
    if (
        X.shape[0] * feature_map.n_components < _PREDICT_MIN_WORK
        or feature_map.n_components < _PREDICT_MIN_COMPONENTS
        or not predict_fits_memory(
            feature_map, X, n_targets=n_targets, n_threads=n_threads
        )
    ):
        return DIRECT
    return NUFFT


def grid_backend(feature_map):
    """The backend that evaluates a fitted model on a grid: nufft's exact
    separable products for sin and cos mappings of 2 columns, else direct."""
    if NUFFT.applies(feature_map) and feature_map.n_features == 2:
        return NUFFT
    return DIRECT


def sufficient_stats(
    feature_map,
    X,
    Y,
    sample_weight,
    labels=None,
    *,
    y_offset,
    s_offset,
    n_groups=1,
    algorithm="auto",
    batch_size=None,
    n_jobs=None,
    progress=None,
):
    """The statistics of numpy rows: one entry point for every backend.

    Parameters
    ----------
    feature_map : FeatureMap
    X, Y, sample_weight : ndarray
        Validated rows, 2-d float64 targets and float64 weights.
    labels : ndarray of shape (n_samples,), default=None
        The group of each row, in ``[0, n_groups)``; None sums all rows.
    y_offset, s_offset : ndarray
        References of the targets and the features.
    n_groups : int, default=1
    algorithm : {"auto", "direct", "nufft"}, default="auto"
        The backend, or "auto" (see :func:`stats_backend`).
    batch_size, n_jobs, progress
        As in :func:`~rmr_sklearn._stats.accumulate_stats` (the nufft backend
        has no blocks: it reports all rows at the end).

    Returns
    -------
    stats : list of SufficientStats
        One per group (one for all rows when ``labels`` is None).
    """
    # Chosen as on n_jobs's own threads (None: 1), whatever the backend then
    # runs on (compute_threads): the one-thread costs the models were fitted
    # on. On two, direct gains more than nufft (1.76-1.98 against 1.44-1.54
    # times, rmr_sklearn._stats and _fourier), which only choices near the
    # margin would feel.
    n_threads = thread_count(n_jobs, X.shape[0])
    backend = stats_backend(
        algorithm,
        feature_map,
        X,
        n_targets=Y.shape[1],
        n_groups=n_groups if labels is not None else 1,
        n_threads=n_threads,
    )
    return backend.stats(
        feature_map,
        X,
        Y,
        sample_weight,
        labels,
        y_offset=y_offset,
        s_offset=s_offset,
        n_groups=n_groups,
        n_jobs=n_jobs,
        batch_size=batch_size,
        progress=progress,
    )
