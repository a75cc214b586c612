"""The rows of a tiled model's tiles: which rows of a batch go to which tile
(numpy rows, or dask chunks on the workers), the sample each tile's choices
are made on, their statistics, and a tile model's held-out and plain
predictions. Plain functions and records on arrays and fitted models; the
estimator is :class:`~rmr_sklearn._tiled.TiledRMR`.
"""

import functools
from dataclasses import dataclass

import numpy as np

from rmr_sklearn._base import TrainingData
from rmr_sklearn._domain import bounding_box, merge_boxes
from rmr_sklearn._engine import sufficient_stats
from rmr_sklearn._mapping import weighted_mean_and_scale

__all__ = [
    "batch_rows",
    "batch_tiles",
    "add_tile_stats",
    "bottom_rows",
    "chunk_tile_stats",
    "chunk_tiles",
    "counts_within",
    "merge_tiles",
    "offsets",
    "positive_rows",
    "row_hash",
    "rows_stats",
    "sample_data",
    "search_sample",
    "target_columns",
    "Tile",
    "TileBuild",
    "TilePlan",
    "TileRows",
    "tile_data",
    "tiles_of_rows",
    "weighted_tile_rows",
    "TileStream",
]


@dataclass
class Tile:
    """What a batch brings to a tile: its support, the batch's rows of
    positive weight there (their positions in the batch, for numpy data;
    None for dask, whose rows are found chunk by chunk) and their weights in
    the tile's fit (see :func:`weighted_tile_rows`; None for dask), how
    many, their total weight and box, and the stream positions of the
    ``sample_size`` of them whose hash of their position is smallest (the
    sample a tile's choices are made on: the same for numpy and dask
    data)."""

    index: tuple
    support: np.ndarray
    rows: np.ndarray | None
    weights: np.ndarray | None
    n_rows: int
    sum_w: float
    box: np.ndarray
    sample: np.ndarray


@dataclass
class TileRows:
    """Numpy rows of a tile (of positive weight), with their positions in
    the stream (increasing)."""

    X: np.ndarray
    Y: np.ndarray
    sample_weight: np.ndarray
    positions: np.ndarray

    @classmethod
    def none(cls, n_features, n_targets, dtype):
        return cls(
            np.empty((0, n_features), dtype),
            np.empty((0, n_targets)),
            np.empty(0),
            np.empty(0, dtype=np.int64),
        )

    @property
    def n_rows(self):
        return self.positions.size

    @property
    def sum_w(self):
        return float(self.sample_weight.sum())

    @property
    def box(self):
        return bounding_box(self.X)

    def joined(self, other):
        """These rows, then ``other``'s (later in the stream)."""
        return TileRows(
            np.concatenate([self.X, other.X.astype(self.X.dtype, copy=False)]),
            np.concatenate([self.Y, other.Y]),
            np.concatenate([self.sample_weight, other.sample_weight]),
            np.concatenate([self.positions, other.positions]),
        )

    def at(self, positions):
        """The rows at stream ``positions`` (some of these rows')."""
        local = np.searchsorted(self.positions, positions)
        return TileRows(
            self.X[local], self.Y[local], self.sample_weight[local], positions
        )


@dataclass
class TileBuild:
    """A tile built (again) from its rows: all its rows so far as one tile
    (``tile``), those known in numpy (``rows``: all, or for a dask batch of
    many rows the kept ones and the batch's sample), the rows whose
    statistics are summed in numpy (``summed``; the rest of the batch's are
    summed chunk by chunk), its seed, and what the batch alone brings."""

    tile: Tile
    rows: TileRows
    summed: TileRows
    seed: int
    batch: Tile
    single_target: bool


@dataclass
class TilePlan:
    """A built tile's features, mapping, references, sample and the
    statistics of its ``summed`` rows (None when there are none)."""

    build: TileBuild
    n_components: object
    mapping: object
    references: tuple
    sample: TrainingData
    stats: object


@dataclass
class TileStream:
    """What continuing the fit needs beyond the tiles' models: the rows seen
    (positions of the next batch start there), the seeds of the row hash,
    of each tile and of the coarse model, the "auto" weight scale once fixed,
    and each tile's kept rows while it is short of rows for its full
    features (None once it continues from its statistics)."""

    n_seen: int
    hash_seed: int
    seeds: np.ndarray
    weight_scale: object
    kept: list


def target_columns(data):
    """Columns of the targets of validated numpy or dask training data."""
    if not data.is_dask:
        return data.Y.shape[1]
    return 1 if data.Y.ndim == 1 else data.Y.shape[1]


def positive_rows(data):
    """Rows of positive weight (a cheap reduction for dask data)."""
    if not data.is_dask:
        return np.count_nonzero(data.sample_weight)
    if data.sample_weight is None:
        return data.n_samples
    return int((data.sample_weight > 0).sum().compute())


def offsets(stats):
    return stats.y_offset, stats.s_offset


def weighted_tile_rows(tiling, X, sample_weight):
    """For every tile that rows of X of positive weight touch: its index,
    those rows, and their weights in the tile's fit, the sample weight times
    the tile's blending weight. A tile so fits its rows as much as the blend
    uses it there: the blend's squared error, ``(sum_t w_t e_t)²`` with
    weights that sum to one, is at most ``sum_t w_t e_t²``, the sum of what
    the tiles minimise."""
    for index, rows, blend in tiling.tiles_of(X):
        weights = sample_weight[rows] * blend
        positive = weights > 0
        if positive.any():
            yield index, rows[positive], weights[positive]


def tiles_of_rows(tiling, seed, size, X, sample_weight, start):
    """Each tile that rows X of positive weight touch (the first row at
    stream position ``start``): ``(rows, weights, n_rows, sum_w, box,
    sample)`` as :class:`Tile` has them."""
    found = {}
    for index, rows, weights in weighted_tile_rows(tiling, X, sample_weight):
        found[index] = (
            rows,
            weights,
            rows.size,
            float(weights.sum()),
            bounding_box(X[rows]),
            bottom_rows(start + rows, seed, size),
        )
    return found


def chunk_tiles(found, offset, X, Y, sample_weight, start):
    """A dask chunk's tiles (their rows' positions stay on the worker)."""
    return {
        index: (None, None, *summary[2:])
        for index, summary in found(X, sample_weight, offset + start).items()
    }


def merge_tiles(seed, size, left, right):
    """Two chunks' tiles as one: counts and weights added, boxes merged,
    the samples' hash-smallest kept (those of all the rows)."""
    merged = dict(left)
    for index, (_, _, n_rows, sum_w, box, sample) in right.items():
        if index in merged:
            _, _, n_left, w_left, box_left, sample_left = merged[index]
            positions = np.sort(np.concatenate([sample_left, sample]))
            merged[index] = (
                None,
                None,
                n_left + n_rows,
                w_left + sum_w,
                merge_boxes(box_left, box),
                bottom_rows(positions, seed, size),
            )
        else:
            merged[index] = (None, None, n_rows, sum_w, box, sample)
    return merged


def rows_stats(X, Y, sample_weight, request, engine):
    """The statistics of numpy rows under ``request``, ``(feature_map,
    y_offset, s_offset)``."""
    feature_map, y_offset, s_offset = request
    (stats,) = sufficient_stats(
        feature_map,
        X,
        Y,
        sample_weight,
        y_offset=y_offset,
        s_offset=s_offset,
        **engine,
    )
    return stats


def chunk_tile_stats(tiling, wanted, engine, X, Y, sample_weight, start):
    """A dask chunk's statistics in each tile of ``wanted`` its rows of
    positive weight touch."""
    parts = {}
    for index, rows, weights in weighted_tile_rows(tiling, X, sample_weight):
        if index in wanted:
            parts[index] = rows_stats(X[rows], Y[rows], weights, wanted[index], engine)
    return parts


def add_tile_stats(left, right):
    merged = dict(left)
    for index, stats in right.items():
        merged[index] = merged[index] + stats if index in merged else stats
    return merged


def counts_within(width, side, n_tiles):
    """Tiles per column of sides about ``side`` whose number is at most
    ``n_tiles`` (the coefficient budget): the floor of each count, then one
    more along the column of the longest tiles while the budget allows."""
    counts = np.array(
        [max(1, int(w // s)) if w > 0 else 1 for w, s in zip(width, side, strict=True)]
    )
    while np.prod(counts) > max(n_tiles, 1):
        # Scattered data covers less of the box than its occupied cells say.
        counts[int(np.argmax(counts))] -= 1
    while True:
        longest = int(np.argmax(np.where(width > 0, width / counts, 0.0)))
        grown = counts.copy()
        grown[longest] += 1
        if width[longest] <= 0 or np.prod(grown) > n_tiles:
            return [int(c) for c in counts]
        counts = grown


def _sample_training_data(rows, sum_w, single_target):
    weights = rows.sample_weight
    sample = TrainingData(rows.X, rows.Y, weights, single_target, is_dask=False)
    sample.x_mean, sample.x_scale = weighted_mean_and_scale(rows.X, weights)
    sample.y_mean = np.average(rows.Y, axis=0, weights=weights)
    sample.sum_w = sum_w
    sample.box = bounding_box(rows.X)
    return sample


def sample_data(build):
    """The training data of a built tile's sample, with its moments, weighted
    as the tile fits it; its weight is the tile's (weights count as
    repeated rows, as everywhere)."""
    rows = build.rows.at(build.tile.sample)
    return _sample_training_data(rows, build.tile.sum_w, build.single_target)


def search_sample(build, tiling):
    """The training data of a built tile's sample as a weight-scale search
    scores it: weighted as the tile fits it, with the total weight of the
    rows' own weights (the tile's blending weights divided out; exactly the
    tile's total when the sample holds every row), from which the search
    starts (the detail rows resolve grows with their number). From the
    blended total the search started lower, on a grid of scales that put
    none near the ceiling the DEM's tiles' best lies under: they chose 15.7
    or 16.4 where 18.6 gave 7.1 and 7.0 m against 6.2 and 6.3 m (overlap
    0.085 and 0.1)."""
    rows = build.rows.at(build.tile.sample)
    own = rows.sample_weight / tiling.weights_of(build.tile.index, rows.X)
    sum_w = build.tile.sum_w * own.sum() / rows.sample_weight.sum()
    return _sample_training_data(rows, sum_w, build.single_target)


def bottom_rows(rows, seed, size):
    """The ``size`` rows of ``rows`` whose hash of their position is smallest
    (all of them when they are fewer): a sample that does not depend on how
    the rows are chunked."""
    if rows.size <= size:
        return rows
    return np.sort(rows[np.argsort(row_hash(rows, seed), kind="stable")[:size]])


def row_hash(rows, seed):
    """A seeded hash of row positions (splitmix64)."""
    with np.errstate(over="ignore"):
        z = rows.astype(np.uint64) + np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))


def batch_tiles(tiling, stream, data, sample_size, chunk_validator):
    """The tiles a batch's weighted rows touch (see :class:`Tile`): numpy
    rows at once, dask chunks on the workers, checked by
    ``chunk_validator``; positions count from ``stream.n_seen``."""
    found = functools.partial(tiles_of_rows, tiling, stream.hash_seed, sample_size)
    if not data.is_dask:
        summaries = found(data.X, data.sample_weight, stream.n_seen)
    else:
        from rmr_sklearn._dask import dask_reduce

        summaries = dask_reduce(
            data.X,
            data.Y,
            data.sample_weight,
            chunk_validator,
            functools.partial(chunk_tiles, found, stream.n_seen),
            functools.partial(merge_tiles, stream.hash_seed, sample_size),
        )
    return [
        Tile(index, tiling.support(index), *summary)
        for index, summary in sorted(summaries.items())
    ]


def tile_data(data, tile):
    """``(X, Y, weights)`` of a numpy batch's rows of ``tile``, weighted as
    the tile fits them (see :func:`weighted_tile_rows`)."""
    X, Y, _ = data.rows(tile.rows)
    return X, Y, tile.weights


def batch_rows(tiling, offset, data, tiles):
    """The batch's rows of ``tiles`` known in numpy (the batch's first row
    at stream position ``offset``), weighted as each tile fits them: all of
    them for numpy data; for dask, each tile's sample (all its rows when
    they are few), fetched in one computation."""
    if not data.is_dask:
        return {
            tile.index: TileRows(*tile_data(data, tile), offset + tile.rows)
            for tile in tiles
        }
    if not tiles:
        return {}
    positions = np.unique(np.concatenate([tile.sample for tile in tiles]))
    X, Y, sample_weight = data.rows(positions - offset)
    fetched = {
        index: TileRows(X[rows], Y[rows], weights, positions[rows])
        for index, rows, weights in weighted_tile_rows(tiling, X, sample_weight)
    }
    return {tile.index: fetched[tile.index].at(tile.sample) for tile in tiles}
