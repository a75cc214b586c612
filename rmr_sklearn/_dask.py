"""The dask backend: sufficient statistics summed as tasks over row chunks.

Install with ``pip install rmr_sklearn[dask]``. Each chunk's rows are
validated and summed where the chunk lives, and the parts are tree-summed, so
only per-chunk moments of X and M x M statistics ever reach the client. The
result equals the numpy statistics on the same data up to floating-point
rounding. A chunk is validated by the same function as a numpy input, so
errors are the same, word for word.

This module knows nothing of estimators: arrays and a function that sums one
chunk's statistics come in, statistics go out.
"""

import functools
from dataclasses import dataclass

import dask
import dask.array as da
import numpy as np

from rmr_sklearn._compat import ALL_ZERO_WEIGHTS
from rmr_sklearn._domain import Coverage, bounding_box, merge_boxes
from rmr_sklearn._parallel import single_threaded_blas

__all__ = [
    "DaskMoments",
    "as_row_chunked",
    "dask_box",
    "dask_coverage",
    "dask_moments",
    "dask_predict",
    "dask_reduce",
    "dask_row_values",
    "dask_stats",
    "is_dask_array",
]


def is_dask_array(X):
    """Whether X is a dask collection (checked without importing dask)."""
    return hasattr(X, "__dask_graph__")


def _row_chunked(array, row_chunks, name):
    """``array`` (numpy or dask) as a dask array chunked like X's rows."""
    array = da.asarray(array)
    if array.shape[0] != sum(row_chunks):
        raise ValueError(
            f"{name} has {array.shape[0]} rows but X has {sum(row_chunks)}; pass "
            "one value per row of X."
        )
    return array.rechunk((row_chunks,) + (-1,) * (array.ndim - 1))


def as_row_chunked(X, y=None, sample_weight=None):
    """X as a 2-d dask array with whole rows in each chunk, and y and
    sample_weight (numpy or dask, or a scalar weight) chunked like its rows.

    Only shapes are checked here, without computing anything; values are
    checked chunk by chunk where the statistics are summed.
    """
    X = da.asarray(X)
    if X.ndim != 2:
        raise ValueError(
            f"Expected a 2-D dask array X of shape (n_samples, n_features), got "
            f"{X.ndim} dimension(s); reshape it, e.g. X.reshape(-1, 1)."
        )
    if any(np.isnan(size) for size in X.chunks[0]):
        raise ValueError(
            "X has unknown chunk sizes (e.g. after boolean indexing); call "
            "X.compute_chunk_sizes() first."
        )
    X = X.rechunk({1: -1})
    if y is not None:
        y = _row_chunked(y, X.chunks[0], "y")
    if sample_weight is not None:
        if np.ndim(sample_weight) == 0:
            sample_weight = da.full(
                X.shape[0], float(sample_weight), chunks=X.chunks[0]
            )
        sample_weight = _row_chunked(sample_weight, X.chunks[0], "sample_weight")
    return X, y, sample_weight


def _blocks(array, n_chunks):
    """The row chunks of a row-chunked dask array as delayed objects (None for
    a missing array)."""
    if array is None:
        return [None] * n_chunks
    return list(array.to_delayed().ravel())


@dataclass
class DaskMoments:
    """What the first pass over a dask training set learns."""

    n_samples: int
    sum_w: float
    mean: np.ndarray
    variance: np.ndarray
    y_mean: np.ndarray
    box: np.ndarray


def _per_chunk(X, y, sample_weight, function, *args):
    """``function(*args, X, y, sample_weight)`` of every row chunk, computed
    on the workers; the list of results, in row order, on the client."""
    n_chunks = X.numblocks[0]
    (results,) = dask.compute(
        [
            dask.delayed(function)(*args, x, yc, w)
            for x, yc, w in zip(
                _blocks(X, n_chunks),
                _blocks(y, n_chunks),
                _blocks(sample_weight, n_chunks),
                strict=True,
            )
        ]
    )
    return results


def _chunk_moments(validate, X, y, sample_weight):
    X, Y, w = validate(X, y, sample_weight)
    sum_w = float(w.sum())
    X64 = X.astype(np.float64)
    mean = w @ X64 / sum_w if sum_w > 0 else np.zeros(X.shape[1])
    return sum_w, mean, w @ (X64 - mean) ** 2, w @ Y, _fitted_box(X64, w)


def _fitted_box(X, sample_weight):
    """The bounding box of a chunk's rows of positive weight (a row of zero
    weight covers nothing), ``[inf, -inf]`` on each column when there are
    none: nothing, for :func:`~rmr_sklearn._domain.merge_boxes`."""
    if sample_weight is not None:
        X = X[sample_weight > 0]
    if not X.shape[0]:
        return np.full((X.shape[1], 2), [np.inf, -np.inf])
    return bounding_box(X)


def _chunk_box(X, y, sample_weight):
    return _fitted_box(np.asarray(X, dtype=np.float64), sample_weight)


def dask_box(X, sample_weight):
    """The bounding box of a dask array's rows of positive weight (one more
    pass over X), chunk by chunk on the workers."""
    boxes = _per_chunk(X, None, sample_weight, _chunk_box)
    return functools.reduce(merge_boxes, boxes)


def dask_moments(X, y, sample_weight, validate):
    """One pass: each chunk validated by ``validate(X, y, sample_weight) ->
    (X, Y, sample_weight)`` (the numpy path's checks), then the weighted
    mean and variance of X's columns (chunks combined as Chan et al.) and the
    weighted mean of the targets."""
    chunks = _per_chunk(X, y, sample_weight, _chunk_moments, validate)
    sum_w = sum(chunk[0] for chunk in chunks)
    if sum_w <= 0:
        raise ValueError(ALL_ZERO_WEIGHTS)
    mean = sum(chunk[0] * chunk[1] for chunk in chunks) / sum_w
    m2 = sum(chunk[2] + chunk[0] * (chunk[1] - mean) ** 2 for chunk in chunks)
    y_mean = sum(chunk[3] for chunk in chunks) / sum_w
    box = chunks[0][4]
    for chunk in chunks[1:]:
        box = merge_boxes(box, chunk[4])
    return DaskMoments(X.shape[0], sum_w, mean, m2 / sum_w, y_mean, box)


def _chunk_row_values(validate, row_values, X, y, sample_weight):
    return row_values(*validate(X, y, sample_weight))


def dask_row_values(X, y, sample_weight, validate, row_values):
    """Per-row values computed where each row chunk lives and gathered on
    the client: ``row_values(X, Y, sample_weight) -> tuple of arrays of
    shape (n_rows,)`` for each chunk validated by ``validate`` (the numpy
    path's checks), the chunks' arrays concatenated in row order. Only those
    arrays reach the client, never X.

    Returns
    -------
    values : tuple of ndarray of shape (n_samples,)
    """
    chunks = _per_chunk(X, y, sample_weight, _chunk_row_values, validate, row_values)
    return tuple(np.concatenate(parts) for parts in zip(*chunks, strict=True))


def _chunk_stats(validate, chunk_stats, X, y, sample_weight, extra):
    """``chunk_stats(X, Y, sample_weight, extra)`` of one chunk, validated
    (``extra``: the chunk's labels, or its first row's position)."""
    X, Y, w = validate(X, y, sample_weight)
    # A dask worker thread is one unit of parallelism: one BLAS thread in it.
    with single_threaded_blas():
        return chunk_stats(X, Y, w, extra)


def _add_parts(left, right):
    return [a + b for a, b in zip(left, right, strict=True)]


def _tree_reduce(items, combine):
    """Pairwise ``combine`` of delayed items, log2(n) levels deep."""
    while len(items) > 1:
        pairs = [
            dask.delayed(combine)(items[i], items[i + 1])
            for i in range(0, len(items) - 1, 2)
        ]
        items = pairs + (items[-1:] if len(items) % 2 else [])
    return items[0]


def dask_stats(X, y, sample_weight, validate, chunk_stats, labels=None):
    """The statistics of all rows (or of each labelled group of rows), summed
    on the dask workers; the tree-summed M x M results come to the client.

    Parameters
    ----------
    X, y, sample_weight : dask arrays chunked alike along the rows
    validate : callable
        ``validate(X, y, sample_weight) -> (X, Y, sample_weight)`` for one
        chunk: the numpy path's checks and conversions.
    chunk_stats : callable
        ``chunk_stats(X, Y, sample_weight, labels) -> list of SufficientStats``
        for one validated chunk (picklable, for process workers).
    labels : ndarray of shape (n_samples,), default=None
        The group of each row; None sums all rows into one.

    Returns
    -------
    stats : list of SufficientStats
    """
    n_chunks = X.numblocks[0]
    label_blocks = (
        [None] * n_chunks
        if labels is None
        else _blocks(da.from_array(np.asarray(labels), chunks=(X.chunks[0],)), n_chunks)
    )
    return _reduce_chunks(
        X, y, sample_weight, validate, chunk_stats, label_blocks, _add_parts
    )


def dask_reduce(X, y, sample_weight, validate, chunk_function, combine):
    """``chunk_function`` of every row chunk, combined pairwise on the
    workers; only the combined result comes to the client.

    Parameters
    ----------
    X, y, sample_weight : dask arrays chunked alike along the rows
    validate : callable
        ``validate(X, y, sample_weight) -> (X, Y, sample_weight)`` for one
        chunk: the numpy path's checks and conversions.
    chunk_function : callable
        ``chunk_function(X, Y, sample_weight, start)`` for one validated
        chunk whose first row is row ``start`` of X (picklable, for process
        workers).
    combine : callable
        ``combine(left, right)``: two chunks' results as one, associative.

    Returns
    -------
    result : object
        The combined result of all chunks.
    """
    starts = np.concatenate([[0], np.cumsum(X.chunks[0][:-1])]).astype(int)
    return _reduce_chunks(
        X, y, sample_weight, validate, chunk_function, starts.tolist(), combine
    )


def _reduce_chunks(X, y, sample_weight, validate, chunk_function, extras, combine):
    """``chunk_function(X, Y, sample_weight, extra)`` of every validated
    chunk (``extras`` one per chunk), tree-combined on the workers."""
    n_chunks = X.numblocks[0]
    parts = [
        dask.delayed(_chunk_stats)(validate, chunk_function, x, yc, w, extra)
        for x, yc, w, extra in zip(
            _blocks(X, n_chunks),
            _blocks(y, n_chunks),
            _blocks(sample_weight, n_chunks),
            extras,
            strict=True,
        )
    ]
    (result,) = dask.compute(_tree_reduce(parts, combine))
    return result


def _chunk_coverage(X, sample_weight, box):
    if sample_weight is not None:
        X = X[sample_weight > 0]
    return Coverage.of_points(X, box).occupied() if X.shape[0] else None


def _union(left, right):
    if left is None or right is None:
        return right if left is None else left
    return left | right


def dask_coverage(X, sample_weight, box):
    """The :class:`~rmr_sklearn._domain.Coverage` of a dask array's rows of
    positive weight over ``box`` (one more pass over X), the chunks' rasters
    OR-ed."""
    n_chunks = X.numblocks[0]
    parts = [
        dask.delayed(_chunk_coverage)(x, w, box)
        for x, w in zip(
            _blocks(X, n_chunks), _blocks(sample_weight, n_chunks), strict=True
        )
    ]
    (occupied,) = dask.compute(_tree_reduce(parts, _union))
    empty = Coverage.of_points(np.empty((0, 2)), box)
    return Coverage(empty.origin, empty.cell, empty.shape, np.packbits(occupied))


def _predict_chunk(predict, n_targets, X):
    """``predict(X)``, or no predictions for a chunk without rows (which the
    numpy path's validation refuses, as it refuses empty input)."""
    if X.shape[0] == 0:
        return np.empty((0,) if n_targets is None else (0, n_targets), dtype=X.dtype)
    return predict(X)


def dask_predict(predict, X, n_targets):
    """``predict`` applied to each row chunk of X, lazily: a dask array of
    shape (n_samples,) for ``n_targets=None`` or (n_samples, n_targets)."""
    predict = functools.partial(_predict_chunk, predict, n_targets)
    if n_targets is None:
        return X.map_blocks(predict, drop_axis=1, dtype=X.dtype)
    return X.map_blocks(predict, chunks=(X.chunks[0], (n_targets,)), dtype=X.dtype)
