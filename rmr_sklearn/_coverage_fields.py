"""Fields on a coverage raster, for the calibrated uncertainty: the distance
from a point to the training points (raw, or scaled by the size of its
hole), the local scale of the residuals, and their interpolation at rows and
on grids.

Plain functions on arrays and a :class:`~rmr_sklearn._domain.Coverage`; they
know nothing of estimators.
"""

import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from rmr_sklearn._domain import COVERAGE_CELLS

__all__ = [
    "FIELD_GRID_POINTS",
    "Raster",
    "cell_index",
    "coarse_axis",
    "field_at",
    "grid_distance",
    "grid_field",
    "grid_interpolation",
    "group_occupancy",
    "held_out_distance",
    "hole_scaled",
    "interpolation_weights",
    "local_scale_field",
    "residual_sums",
    "row_distance",
]

# The local scale of the residuals: each cell's mean squared training
# residual over a window of about this many points, shrunk towards the global
# mean as if it held this many more at that mean.
LOCAL_POINTS = 30
LOCAL_PRIOR = 10.0
# The scale is that RMS ratio to this power: a tempered one keeps the mean
# std near the RMSE (a std that varies as much as the errors' RMS has a mean
# well below it: 0.63 of the RMSE at planet's gaps, 0.70 at the power 0.5)
# and still ranks the errors (at 0.35: mean std 0.75 of the RMSE there, and
# the 10% largest stds held 61% of the gaps' squared error, 62% at 0.5).
LOCAL_EXPONENT = 0.35
# The posterior std of a grid is evaluated on at most this many points per
# axis and interpolated: it is smooth, and per point it costs M² a point.
COARSE_GRID_POINTS = 32
# The rest of a grid's calibrated std but the departure from a fill follows
# the coverage raster's fields (bilinear between its cells' centres) and the
# posterior: it is evaluated on at most this many points per axis, twice the
# raster's cells, and interpolated.
FIELD_GRID_POINTS = 2 * COVERAGE_CELLS


def group_occupancy(X, labels, n_groups, coverage, sample_weight=None):
    """The cells of ``coverage``'s raster that hold rows of each group,
    (n_groups, n_x, n_y) booleans, for numpy or dask rows X (and weights:
    a row of zero weight holds no cell)."""
    if hasattr(X, "to_delayed"):
        import dask

        bounds = np.concatenate([[0], np.cumsum(X.chunks[0])])
        weights = (
            [None] * len(bounds[1:])
            if sample_weight is None
            else sample_weight.to_delayed().ravel()
        )
        parts = [
            dask.delayed(_occupancy)(block, labels[a:b], n_groups, coverage, w)
            for block, a, b, w in zip(
                X.to_delayed()[:, 0], bounds[:-1], bounds[1:], weights, strict=True
            )
        ]
        return np.any(dask.compute(*parts), axis=0)
    return _occupancy(X, labels, n_groups, coverage, sample_weight)


def _occupancy(X, labels, n_groups, coverage, sample_weight=None):
    shape = np.array(coverage.shape)
    occupied = np.zeros((n_groups, *coverage.shape), dtype=bool)
    for start in range(0, len(X), 2**16):
        rows = slice(start, start + 2**16)
        block = np.asarray(X[rows], dtype=np.float64)
        held = slice(None) if sample_weight is None else sample_weight[rows] > 0
        index = np.floor((block[held] - coverage.origin) / coverage.cell)
        index = np.clip(index.astype(np.intp), 0, shape - 1)
        occupied[labels[rows][held], index[:, 0], index[:, 1]] = True
    return occupied


def _distance_field(occupied, cell, hole_near=None):
    """Distance from each cell's centre to the nearest occupied cell's; with
    ``hole_near``, beyond it scaled by the size of the hole (see
    :func:`hole_scaled`)."""
    if occupied.all() or not occupied.any():
        return np.zeros(occupied.shape)
    field = ndimage.distance_transform_edt(~occupied, sampling=cell)
    return field if hole_near is None else hole_scaled(field, hole_near)


def hole_scaled(field, near):
    """A distance field whose cells farther than ``near`` from the data read
    ``near + sqrt((d - near) (R - near))``, R the largest distance of their
    hole (the connected cells farther than ``near``): the same distance to
    the data is farther in a larger hole, up to R at its centre. The error
    of a point in a hole grows with the hole's size, not only with its
    distance to the hole's edge: at the same distance, a hole larger than
    the calibration's blocks was filled worse than they were, a smaller one
    better."""
    holes, n_holes = ndimage.label(field > near, structure=np.ones((3, 3)))
    if n_holes == 0:
        return field
    radius = np.concatenate(
        [[near], ndimage.maximum(field, holes, np.arange(1, n_holes + 1))]
    )
    depth = np.sqrt(np.maximum(field - near, 0.0) * (radius[holes] - near))
    return np.where(holes > 0, near + depth, field)


def held_out_distance(occupancy, left_out, coverage, X, hole_near=None):
    """:func:`row_distance` of rows X to the cells of the groups not in
    ``left_out``."""
    kept = np.delete(occupancy, list(left_out), axis=0).any(axis=0)
    field = _distance_field(kept, coverage.cell, hole_near)
    return field_at(field, coverage, X)


def row_distance(coverage, X, hole_near=None):
    """Distance from rows X (n, 2) to the training points, as the calibration
    measures it: the distance between coverage cells' centres (an exact
    transform of the raster; with ``hole_near``, :func:`hole_scaled`),
    interpolated bilinearly at X, plus the distance to the raster for rows
    outside it. Zeros without a coverage."""
    if coverage is None:
        return np.zeros(len(X))
    return field_at(_coverage_distance_field(coverage, hole_near), coverage, X)


def _coverage_distance_field(coverage, hole_near):
    """:func:`_distance_field` of a coverage's occupied cells, kept for the
    coverages last asked about: a prediction of a few rows otherwise spends
    most of its time on the transform (3 ms of 10 ms for 10 rows of the
    DEM's tiled model). Read-only."""
    return _cached_distance_field(
        coverage.bits.tobytes(),
        tuple(coverage.shape),
        float(coverage.cell),
        None if hole_near is None else float(hole_near),
    )


@functools.lru_cache(maxsize=8)
def _cached_distance_field(bits, shape, cell, hole_near):
    occupied = (
        np.unpackbits(np.frombuffer(bits, dtype=np.uint8), count=shape[0] * shape[1])
        .reshape(shape)
        .astype(bool)
    )
    field = _distance_field(occupied, cell, hole_near)
    field.setflags(write=False)
    return field


@dataclass(frozen=True)
class Raster:
    """The geometry :func:`field_at` reads from a coverage, for fields on
    rasters of their own."""

    origin: np.ndarray
    cell: float
    shape: tuple


def field_at(field, coverage, X, *, beyond=True):
    """A cell-centred field of ``coverage``'s raster interpolated bilinearly
    at rows X, constant beyond the centres, plus (``beyond``, for distances)
    the distance to the raster for rows outside it."""
    X = np.asarray(X, dtype=np.float64)
    index = (X - coverage.origin) / coverage.cell - 0.5
    limit = np.array(coverage.shape) - 1
    clamped = np.clip(index, 0, limit)
    values = ndimage.map_coordinates(field, clamped.T, order=1, mode="nearest")
    if not beyond:
        return values
    return values + np.hypot(*((index - clamped) * coverage.cell).T)


def grid_distance(coverage, xs, ys, hole_near=None):
    """:func:`row_distance` at the points of the grid ``xs`` x ``ys``, shape
    (n_y, n_x): separable interpolation, about ``4 n_x n_y`` work."""
    if coverage is None:
        return np.zeros((ys.size, xs.size))
    field = _coverage_distance_field(coverage, hole_near)
    centres = _cell_centres(coverage.origin, coverage.cell, field.shape)
    outside_x = np.maximum(centres[0][0] - xs, 0) + np.maximum(xs - centres[0][-1], 0)
    outside_y = np.maximum(centres[1][0] - ys, 0) + np.maximum(ys - centres[1][-1], 0)
    distance = grid_interpolation(field, *centres, xs, ys)
    return distance + np.hypot(outside_y[:, None], outside_x[None, :])


def _cell_centres(origin, cell, shape):
    """The centres of a raster's cells along each of its two axes."""
    return [origin[axis] + (np.arange(shape[axis]) + 0.5) * cell for axis in (0, 1)]


def interpolation_weights(points, knots):
    """``(left, right, t)`` of linear interpolation at ``points`` between
    increasing ``knots``, constant beyond them: the value at a point is
    ``(1 - t) * values[left] + t * values[right]``."""
    points = np.asarray(points, dtype=np.float64)
    if knots.size == 1:
        first = np.zeros(points.size, dtype=np.intp)
        return first, first, np.zeros(points.size)
    right = np.clip(np.searchsorted(knots, points), 1, knots.size - 1)
    left = right - 1
    t = np.clip((points - knots[left]) / (knots[right] - knots[left]), 0.0, 1.0)
    return left, right, t


def grid_interpolation(field, x_knots, y_knots, xs, ys):
    """A field at the knots, ``field[i, j, ...]`` at ``(x_knots[i],
    y_knots[j])``, interpolated bilinearly at the grid ``xs`` x ``ys``,
    shape (n_y, n_x, ...), constant beyond the knots, by gathers of
    :func:`interpolation_weights` along each axis: about ``4 n_x n_y`` work
    (products with dense interpolation matrices cost ``n_x n_y`` times the
    knots: a 2000 x 2000 grid of a 256-cell raster, 10⁹)."""
    field = np.asarray(field, dtype=np.float64)
    trailing = (1,) * (field.ndim - 2)
    left, right, t = interpolation_weights(xs, x_knots)
    t = t.reshape(-1, 1, *trailing)
    along_x = np.swapaxes(field[left] * (1.0 - t) + field[right] * t, 0, 1)
    left, right, t = interpolation_weights(ys, y_knots)
    t = t.reshape(-1, 1, *trailing)
    return along_x[left] * (1.0 - t) + along_x[right] * t


def coarse_axis(axis, size=COARSE_GRID_POINTS):
    """At most ``size`` evenly spaced coordinates spanning ``axis``; the axis
    itself when it is as short."""
    if axis.size <= size:
        return np.unique(axis)  # increasing, as interpolation_weights needs
    return np.linspace(axis.min(), axis.max(), size)


def cell_index(X, coverage):
    """The flat index of the cell of ``coverage``'s raster holding each row
    of X (n, 2); rows outside the raster go to its edge cells."""
    index = np.floor((np.asarray(X, np.float64) - coverage.origin) / coverage.cell)
    index = np.clip(index.astype(np.intp), 0, np.array(coverage.shape) - 1)
    return np.ravel_multi_index(tuple(index.T), coverage.shape)


def residual_sums(X, squared, coverage):
    """Per cell of ``coverage``'s raster, the sum of ``squared`` (n,) over
    the rows X in it and their number: two (n_x, n_y) arrays."""
    flat = cell_index(X, coverage)
    size = int(np.prod(coverage.shape))
    sums = np.bincount(flat, weights=squared, minlength=size).reshape(coverage.shape)
    counts = np.bincount(flat, minlength=size).reshape(coverage.shape)
    return sums, counts.astype(np.float64)


def local_scale_field(sums, counts):
    """The local scale of the residuals, per cell: the RMS over a square
    window of about ``LOCAL_POINTS`` points, shrunk towards the global one
    (``LOCAL_PRIOR`` points' worth), over the global RMS, to the power
    ``LOCAL_EXPONENT``; cells with no point in their window take their
    nearest window's."""
    total = counts.sum()
    if total == 0 or sums.sum() == 0:
        return np.ones(counts.shape)
    mean = sums.sum() / total
    # Points per cell over the raster, which may have more cells than points.
    per_cell = total / counts.size
    side = int(np.clip(np.ceil(np.sqrt(LOCAL_POINTS / per_cell)), 1, 63)) | 1
    window_sums = ndimage.uniform_filter(sums, side, mode="constant") * side**2
    window_counts = ndimage.uniform_filter(counts, side, mode="constant") * side**2
    empty = window_counts < 0.5
    if empty.all():
        return np.ones(counts.shape)
    ratio = (window_sums + LOCAL_PRIOR * mean) / (window_counts + LOCAL_PRIOR) / mean
    if empty.any():
        nearest = ndimage.distance_transform_edt(
            empty, return_distances=False, return_indices=True
        )
        ratio = ratio[tuple(nearest)]
    return np.maximum(ratio, 0.0) ** (LOCAL_EXPONENT / 2)


def grid_field(field, origin, cell, xs, ys):
    """A cell-centred field interpolated bilinearly at the grid ``xs`` x
    ``ys``, (n_y, n_x), constant beyond the centres."""
    return grid_interpolation(field, *_cell_centres(origin, cell, field.shape), xs, ys)
