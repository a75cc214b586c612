"""Filling the holes of 2-d data: a biharmonic surface anchored on the
training rows' mean target per cell of the coverage raster, blended into a
model's predictions by the distance to the data.

Inside a hole the features of a random mapping model are pinned by data on
one side only, and their sum follows no data: on the synthetic terrains of
``benchmarks/bench_hole_fill.py`` a tiled model filled 160 m holes at 74-104
m RMSE where cubic griddata gets 8-10 m. The surface of least squared
Laplacian through the data's cell means (a discrete thin-plate spline, one
sparse solve) carries the slopes at a hole's edge across it, as a surveyor's
minimum-curvature gridding does. Its statistics are per-cell sums of weights
and weighted targets, additive like the models' own: ``partial_fit``, dask
chunks and the calibration's held-out sets add and subtract them.

Plain functions on arrays and a :class:`~rmr_sklearn._domain.Coverage`; they
know nothing of estimators.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.linalg import splu

from rmr_sklearn._coverage_fields import grid_distance, grid_interpolation, row_distance
from rmr_sklearn._domain import Coverage

__all__ = [
    "CellSums",
    "HoleFill",
    "biharmonic_fill",
    "cell_sums",
    "chunk_cell_sums",
    "data_spacing",
    "fill_holes",
]

# The fill takes over from the model between these many point spacings (see
# data_spacing) from the nearest training point, a smooth step. Nearer, at
# the random gaps, the model is the better: blended so, no gap RMSE of
# bench_hole_fill's scenarios changed by more than 0.2%. Farther, the fill:
# the DEM's 10-cell hole was 65.8 m by the model, 33.8 m blended from 1 to 2
# spacings, 56.0 m from 1.5 to 3 (with every empty cell solved for).
FILL_NEAR, FILL_FAR = 1.0, 2.0

# Rows of one block of the pass that bins rows into cells.
_BLOCK_ROWS = 2**16


@dataclass(frozen=True)
class CellSums:
    """Per cell of a coverage raster, the training rows of positive weight,
    their weight and their weighted targets: additive statistics.

    Attributes
    ----------
    origin : ndarray of shape (2,)
        The raster's lower-left corner.
    cell : float
        Side of a cell.
    rows : ndarray of shape (n_x, n_y)
        Rows of positive weight in each cell.
    weight : ndarray of shape (n_x, n_y)
        Their summed weight.
    targets : ndarray of shape (n_x, n_y, n_targets)
        Their summed weighted targets.
    """

    origin: np.ndarray
    cell: float
    rows: np.ndarray
    weight: np.ndarray
    targets: np.ndarray

    def __add__(self, other):
        return CellSums(
            self.origin,
            self.cell,
            self.rows + other.rows,
            self.weight + other.weight,
            self.targets + other.targets,
        )

    def on(self, coverage):
        """These sums on ``coverage``'s raster, each cell's moved to the cell
        holding its centre (as :meth:`Coverage.merged` moves occupancy)."""
        if (
            np.array_equal(self.origin, coverage.origin)
            and self.cell == coverage.cell
            and self.rows.shape == coverage.shape
        ):
            return self
        ix, iy = np.nonzero(self.rows)
        centres = self.origin + (np.column_stack([ix, iy]) + 0.5) * self.cell
        flat = _cell_index(centres, coverage)
        (moved,) = _binned(
            flat,
            self.rows[ix, iy],
            self.weight[ix, iy],
            self.targets[ix, iy],
            coverage,
            n_groups=1,
        )
        return moved


def cell_sums(X, Y, sample_weight, coverage, labels=None, n_groups=1):
    """The :class:`CellSums` of the numpy rows X (n, 2), targets Y (n, T) and
    weights on ``coverage``'s raster: one per group of ``labels`` (all rows
    one group without them)."""
    n_samples = len(X)
    weight = np.ones(n_samples) if sample_weight is None else sample_weight
    weight = np.asarray(weight, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64).reshape(n_samples, -1)
    labels = np.zeros(n_samples, np.intp) if labels is None else labels
    size = int(np.prod(coverage.shape))
    totals = None
    for start in range(0, n_samples, _BLOCK_ROWS):
        block = slice(start, start + _BLOCK_ROWS)
        positive = weight[block] > 0
        flat = _cell_index(X[block], coverage)[positive]
        flat = flat + size * np.asarray(labels[block])[positive]
        w = weight[block][positive]
        weighted = Y[block][positive] * w[:, None]
        part = _binned(flat, np.ones_like(w), w, weighted, coverage, n_groups)
        if totals is not None:
            part = [a + b for a, b in zip(totals, part, strict=True)]
        totals = part
    if totals is None:  # no rows
        empty = np.zeros((0, Y.shape[1]))
        totals = _binned(np.zeros(0, np.intp), [], [], empty, coverage, n_groups)
    return totals


def chunk_cell_sums(coverage, X, Y, sample_weight, start):
    """The :class:`CellSums` of one validated dask chunk (``start``, its
    first row, unused: the sums do not depend on the rows' order)."""
    return cell_sums(X, Y, sample_weight, coverage)[0]


def _cell_index(X, coverage):
    """The flat index of the cell of ``coverage``'s raster holding each row."""
    index = np.floor((np.asarray(X, np.float64) - coverage.origin) / coverage.cell)
    index = np.clip(index.astype(np.intp), 0, np.array(coverage.shape) - 1)
    return np.ravel_multi_index(tuple(index.T), coverage.shape)


def _binned(flat, rows, weight, targets, coverage, n_groups):
    """Sums per (group, cell) of flat index ``flat`` (group * cells + cell),
    as one CellSums per group."""
    size = int(np.prod(coverage.shape))
    length = n_groups * size

    def binned(values):
        sums = np.bincount(flat, weights=values, minlength=length)
        return sums.reshape(n_groups, *coverage.shape)

    rows, weight = binned(np.asarray(rows, float)), binned(np.asarray(weight, float))
    targets = np.stack([binned(column) for column in np.asarray(targets).T], axis=-1)
    return [
        CellSums(coverage.origin, coverage.cell, rows[g], weight[g], targets[g])
        for g in range(n_groups)
    ]


def data_spacing(known, cell, n_rows):
    """The spacing of ``n_rows`` points in the cells ``known`` (cell side
    ``cell``): ``sqrt(A / n_rows)``, A the area within that spacing of a
    known cell (found by fixed-point iteration). It is the step of a grid,
    about twice the median nearest-neighbour distance of a scatter, and
    holes farther than it from the data do not count in A."""
    distance = ndimage.distance_transform_edt(~known, sampling=cell)
    spacing = cell
    for _ in range(20):
        area = np.count_nonzero(distance <= spacing) * cell**2
        updated = float(np.sqrt(area / max(n_rows, 1.0)))
        if abs(updated - spacing) <= 1e-3 * spacing:
            return updated
        spacing = updated
    return spacing


def biharmonic_fill(values, known):
    """``values`` (n_x, n_y, T) where ``known``; elsewhere the values that
    minimise the squared discrete Laplacian of the raster (reflecting at its
    edges), one sparse factorisation for all T."""
    laplacian = _grid_laplacian(*known.shape)
    system = (laplacian @ laplacian).tocsr()
    unknown, anchored = ~known.ravel(), known.ravel()
    if not unknown.any():
        return values
    flat = values.reshape(known.size, -1)
    right = -(system[unknown][:, anchored] @ flat[anchored])
    filled = flat.copy()
    # The system is symmetric: a symmetric ordering factors it 2x faster
    # than the default (0.38 s against 0.71 s for 50,000 cells to solve).
    factor = splu(
        system[unknown][:, unknown].tocsc(),
        permc_spec="MMD_AT_PLUS_A",
        options={"SymmetricMode": True},
    )
    filled[unknown] = factor.solve(right)
    return filled.reshape(values.shape)


def _grid_laplacian(n_x, n_y):
    """The 5-point graph Laplacian of an n_x x n_y raster."""

    def path(n):
        degree = np.full(n, 2.0)
        degree[[0, -1]] -= 1.0
        off = -np.ones(n - 1)
        return sparse.diags([degree, off, off], [0, -1, 1], shape=(n, n))

    return (
        sparse.kron(path(n_x), sparse.identity(n_y))
        + sparse.kron(sparse.identity(n_x), path(n_y))
    ).tocsr()


@dataclass(frozen=True)
class HoleFill:
    """The fill of a model's holes, and where it takes over.

    Attributes
    ----------
    known : Coverage
        The cells holding training rows of positive weight, whose distance
        says how far a point is from the data.
    values : ndarray of shape (n_x, n_y, n_targets), float32
        The fill at the centres of the cells of its raster.
    origin : ndarray of shape (2,)
        The fill raster's lower-left corner.
    cell : float
        Its cells' side, a whole number of coverage cells: about the data's
        spacing, where that is coarser than the coverage.
    near, far : float
        The distances to the data where the fill starts to take over, and
        where it has.
    """

    known: Coverage
    values: np.ndarray
    origin: np.ndarray
    cell: float
    near: float
    far: float

    def share(self, distance):
        """The fill's share of a prediction at ``distance`` from the data: a
        smooth step from 0 at ``near`` to 1 at ``far``."""
        t = np.clip((distance - self.near) / (self.far - self.near), 0.0, 1.0)
        return t * t * (3.0 - 2.0 * t)

    def at(self, X):
        """The fill's values at rows X (n, 2), (n, T): bilinear between its
        cells' centres."""
        index = (np.asarray(X, np.float64) - self.origin) / self.cell - 0.5
        return np.column_stack(
            [
                ndimage.map_coordinates(
                    self.values[..., k].astype(np.float64),
                    index.T,
                    order=1,
                    mode="nearest",
                )
                for k in range(self.values.shape[-1])
            ]
        )

    def blended(self, X, mean):
        """The predictions ``mean`` (n, T) at rows X (n, 2), the fill taking
        over far from the data."""
        share = self.share(row_distance(self.known, X))
        if not share.any():
            return mean
        fill = self.at(X)
        return (mean + share[:, None] * (fill - mean)).astype(mean.dtype, copy=False)

    def blended_grid(self, xs, ys, grid):
        """The predictions ``grid`` (T, n_y, n_x) on the grid ``xs`` x ``ys``,
        the fill taking over far from the data."""
        share = self.share(grid_distance(self.known, xs, ys))
        if not share.any():
            return grid
        centres = [
            self.origin[axis] + (np.arange(self.values.shape[axis]) + 0.5) * self.cell
            for axis in (0, 1)
        ]
        fill = np.moveaxis(grid_interpolation(self.values, *centres, xs, ys), -1, 0)
        return grid + share * (fill - grid)


def fill_holes(sums):
    """The :class:`HoleFill` of the data summed in ``sums`` (a
    :class:`CellSums`), or None when every cell or none holds data."""
    known = sums.weight > 0
    if known.all() or not known.any():
        return None
    spacing = data_spacing(known, sums.cell, float(sums.rows.sum()))
    # Cells of about a point each where the points are sparser than the
    # coverage's cells: a raster mostly to solve for is slow (1.8 s for
    # 1,000 points on 256 x 256 cells) and large to keep.
    factor = max(1, int(spacing // sums.cell))
    cell = sums.cell * factor
    weight, targets = _coarsened(sums.weight, factor), _coarsened(sums.targets, factor)
    anchored = weight > 0
    means = targets / np.where(anchored, weight, 1.0)[..., None]
    values = np.where(anchored[..., None], means, 0.0)
    between, local = _between_points(weight, means, spacing / cell)
    if between.any():
        values[between] = local[between]
    values = biharmonic_fill(values, anchored | between)
    reach = max(spacing, sums.cell)
    return HoleFill(
        Coverage(sums.origin, sums.cell, known.shape, np.packbits(known, axis=None)),
        # Kept in float32: 225 KB for the DEM's 256 x 220 cells, not 450
        # (its tiles' coefficients are 256 KB), to 1e-7 of the surface.
        values.astype(np.float32),
        sums.origin,
        cell,
        FILL_NEAR * reach,
        FILL_FAR * reach,
    )


def _between_points(weight, means, spacing):
    """The empty cells within ``spacing`` (in cells) of a cell holding data,
    and the fill there: the intercept of the plane fitted through the cells'
    means around it, Gaussian-weighted (a local linear regression, which
    keeps the slope at a hole's edge where a local mean would flatten it).
    Left to the sparse solve, these cells between the points were most of
    its unknowns (0.44 s for the synthetic terrain's 20,000 points, 0.07 s
    without them) and filled its seed-0 160 m hole at 15.4 m against
    12.8 m."""
    holding = weight > 0
    between = ~holding & (ndimage.distance_transform_edt(~holding) <= spacing)
    if not between.any():
        return between, None
    sigma = max(spacing, 1.0)

    def smoothed(field):
        return ndimage.gaussian_filter(field, sigma, mode="constant")[between]

    # Moments about each cell of the weights at offsets (u, v) = (i - i0, j - j0).
    axes = (np.arange(n, dtype=float) for n in weight.shape)
    i, j = np.meshgrid(*axes, indexing="ij")
    i0, j0 = i[between], j[between]
    s, si, sj = smoothed(weight), smoothed(weight * i), smoothed(weight * j)
    sii, sij, sjj = (smoothed(weight * a * b) for a, b in ((i, i), (i, j), (j, j)))
    su, sv = si - i0 * s, sj - j0 * s
    suu = sii - 2 * i0 * si + i0**2 * s
    svv = sjj - 2 * j0 * sj + j0**2 * s
    suv = sij - i0 * sj - j0 * si + i0 * j0 * s
    # A slight ridge on the slopes: a cell whose neighbours lie on a line
    # gets their mean there rather than an unstable plane.
    ridge = 1e-3 * s
    system = np.stack(
        [
            np.stack([s, su, sv], axis=-1),
            np.stack([su, suu + ridge, suv], axis=-1),
            np.stack([sv, suv, svv + ridge], axis=-1),
        ],
        axis=-2,
    )
    reached = s > 1e-12 * weight.max()  # within the Gaussian's reach
    local = np.zeros(means.shape)
    for k in range(means.shape[-1]):
        z = weight * np.where(holding, means[..., k], 0.0)
        sz, siz, sjz = smoothed(z), smoothed(z * i), smoothed(z * j)
        right = np.stack([sz, siz - i0 * sz, sjz - j0 * sz], axis=-1)
        plane = np.linalg.solve(system[reached], right[reached][..., None])
        values = np.zeros(len(i0))
        values[reached] = plane[:, 0, 0]
        local[..., k][between] = values
    cells = np.zeros_like(between)
    cells[between] = reached
    return cells, local


def _coarsened(values, factor):
    """Sums over blocks of ``factor`` x ``factor`` cells (the last ones of
    each axis padded with zeros)."""
    if factor == 1:
        return values
    n_x, n_y = -(-values.shape[0] // factor), -(-values.shape[1] // factor)
    padded = np.zeros((n_x * factor, n_y * factor, *values.shape[2:]))
    padded[: values.shape[0], : values.shape[1]] = values
    blocks = padded.reshape(n_x, factor, n_y, factor, *values.shape[2:])
    return blocks.sum(axis=(1, 3))
