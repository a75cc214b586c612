"""Filling the holes of 2-d data: a biharmonic surface anchored on the
training rows around each cell of the coverage raster, blended into a
model's predictions by the distance to the data.

Inside a hole the features of a random mapping model are pinned by data on
one side only, and their sum follows no data: on the synthetic terrains of
``benchmarks/bench_hole_fill.py`` a tiled model filled 160 m holes at 74-104
m RMSE where cubic griddata gets 8-10 m. The surface of least squared
Laplacian through the data's cells (a discrete thin-plate spline, one sparse
solve for the cells of the holes) carries the slopes at a hole's edge across
it, as a surveyor's minimum-curvature gridding does. Its statistics are
per-cell sums of weights, weighted targets and weighted moments of the
rows' positions, additive like the models' own: ``partial_fit``, dask
chunks and the calibration's held-out sets add them up.

Plain functions on arrays and a :class:`~rmr_sklearn._domain.Coverage`; they
know nothing of estimators.
"""

import functools
import operator
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.linalg import splu

from rmr_sklearn._coverage_fields import (
    Raster,
    cell_index,
    field_at,
    grid_distance,
    grid_field,
    row_distance,
)
from rmr_sklearn._domain import Coverage

__all__ = [
    "CellSums",
    "HoleFill",
    "biharmonic_fill",
    "cell_sums",
    "chunk_cell_sums",
    "data_spacing",
    "fill_holes",
    "held_out_hole_fills",
    "summed_groups",
]

# The fill takes over from the model between these many point spacings (see
# data_spacing) from the nearest training point, a smooth step. Nearer, at
# the random gaps, the model is the better; farther, the fill. Over
# bench_hole_fill's scenarios, from 0.75 to 2 the gaps' RMSE rose by at most
# 0.6% (the synthetic terrains' scattered points) and the DEM's 10-cell hole
# was 29.3 m (65.8 m by the model alone); from 1 to 2, 0.3% and 32.4 m; from
# 0.75 to 1.5, 2.7% and 26.5 m; from 1.5 to 3 (an earlier fill), 56.0 m.
FILL_NEAR, FILL_FAR = 0.75, 2.0

# Rows of one block of the pass that bins rows into cells.
_BLOCK_ROWS = 2**16


@dataclass(frozen=True)
class CellSums:
    """Per cell of a coverage raster, the training rows of positive weight,
    their weight, their weighted targets and the weighted moments of their
    positions: additive statistics.

    Positions are in cells from the raster's origin, ``(x - origin) / cell``,
    so that the fill places each row where it is, not at its cell's centre.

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
    moments : ndarray of shape (n_x, n_y, 5)
        Their summed weighted ``i``, ``j``, ``i²``, ``i j`` and ``j²``
        (positions ``(i, j)``).
    target_moments : ndarray of shape (n_x, n_y, n_targets, 2)
        Their summed weighted ``i y`` and ``j y``.
    """

    origin: np.ndarray
    cell: float
    rows: np.ndarray
    weight: np.ndarray
    targets: np.ndarray
    moments: np.ndarray
    target_moments: np.ndarray

    def __add__(self, other):
        return CellSums(
            self.origin,
            self.cell,
            self.rows + other.rows,
            self.weight + other.weight,
            self.targets + other.targets,
            self.moments + other.moments,
            self.target_moments + other.target_moments,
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
        scale = self.cell / coverage.cell
        shift = (self.origin - coverage.origin) / coverage.cell
        moments, target_moments = _affine_moments(self, scale, shift)
        ix, iy = np.nonzero(self.rows)
        centres = self.origin + (np.column_stack([ix, iy]) + 0.5) * self.cell
        columns = _columns(
            self.rows[ix, iy],
            self.weight[ix, iy],
            self.targets[ix, iy],
            moments[ix, iy],
            target_moments[ix, iy],
        )
        (moved,) = _binned(cell_index(centres, coverage), columns, coverage, 1)
        return moved


def _affine_moments(sums, scale, shift):
    """The position moments of ``sums`` in coordinates ``scale * i + shift``
    (per axis ``shift``): ``(moments, target_moments)``."""
    w, (si, sj, sii, sij, sjj) = sums.weight, np.moveaxis(sums.moments, -1, 0)
    (bi, bj), a = shift, scale
    moments = np.stack(
        [
            a * si + bi * w,
            a * sj + bj * w,
            a * a * sii + 2 * a * bi * si + bi * bi * w,
            a * a * sij + a * bj * si + a * bi * sj + bi * bj * w,
            a * a * sjj + 2 * a * bj * sj + bj * bj * w,
        ],
        axis=-1,
    )
    z = sums.targets
    target_moments = np.stack(
        [
            a * sums.target_moments[..., 0] + bi * z,
            a * sums.target_moments[..., 1] + bj * z,
        ],
        axis=-1,
    )
    return moments, target_moments


def cell_sums(X, Y, sample_weight, coverage, labels=None, n_groups=1):
    """The :class:`CellSums` of the numpy rows X (n, 2), targets Y (n, T) and
    weights on ``coverage``'s raster: one per group of ``labels`` (all rows
    one group without them)."""
    n_samples = len(X)
    weight = np.ones(n_samples) if sample_weight is None else sample_weight
    weight = np.asarray(weight, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    Y = Y[:, None] if Y.ndim == 1 else Y  # (n, T), also for a chunk of no rows
    labels = np.zeros(n_samples, np.intp) if labels is None else labels
    size = int(np.prod(coverage.shape))
    totals = None
    for start in range(0, n_samples, _BLOCK_ROWS):
        block = slice(start, start + _BLOCK_ROWS)
        positive = weight[block] > 0
        X_block = np.asarray(X[block], np.float64)[positive]
        flat = cell_index(X_block, coverage)
        flat = flat + size * np.asarray(labels[block])[positive]
        w = weight[block][positive]
        i, j = ((X_block - coverage.origin) / coverage.cell).T
        wy = Y[block][positive] * w[:, None]
        columns = _columns(
            np.ones_like(w),
            w,
            wy,
            np.column_stack([w * i, w * j, w * i * i, w * i * j, w * j * j]),
            np.stack([wy * i[:, None], wy * j[:, None]], axis=-1),
        )
        part = _binned(flat, columns, coverage, n_groups)
        if totals is not None:
            part = [a + b for a, b in zip(totals, part, strict=True)]
        totals = part
    if totals is None:  # no rows
        n_targets = Y.shape[1]
        columns = _columns(
            *(
                np.zeros((0, *tail))
                for tail in [(), (), (n_targets,), (5,), (n_targets, 2)]
            )
        )
        totals = _binned(np.zeros(0, np.intp), columns, coverage, n_groups)
    return totals


def chunk_cell_sums(coverage, labels, n_groups, X, Y, sample_weight, start):
    """:func:`cell_sums` of one validated dask chunk whose first row is row
    ``start``: of each group, its rows' groups ``labels[start : start +
    len(X)]``, or of all its rows when ``labels`` is None."""
    if labels is not None:
        labels = labels[start : start + len(X)]
    return cell_sums(X, Y, sample_weight, coverage, labels, n_groups)


def summed_groups(left, right):
    """Two lists of each group's :class:`CellSums`, added group by group."""
    return [a + b for a, b in zip(left, right, strict=True)]


def held_out_hole_fills(groups, plan):
    """Each held-out set's :class:`HoleFill` (None where it has no hole),
    from the :class:`CellSums` of the groups it keeps; ``groups`` holds one
    per group of ``plan`` (a :class:`~rmr_sklearn._calibration.CalibrationPlan`)."""
    return [
        fill_holes(
            functools.reduce(
                operator.add,
                [sums for group, sums in enumerate(groups) if group not in left_out],
            )
        )
        for left_out, _ in plan.held_out
    ]


def _columns(rows, weight, targets, moments, target_moments):
    """The per-row quantities a CellSums sums, as one (n, k) array (the
    widths spelt out: a reshape to (0, -1) has none)."""

    def flat(values):
        return values.reshape(len(values), int(np.prod(values.shape[1:])))

    return np.column_stack(
        [rows, weight, flat(targets), flat(moments), flat(target_moments)]
    )


def _binned(flat, columns, coverage, n_groups):
    """Sums of ``columns`` (see :func:`_columns`) per (group, cell) of flat
    index ``flat`` (group * cells + cell), as one CellSums per group."""
    length = n_groups * int(np.prod(coverage.shape))
    sums = np.stack(
        [np.bincount(flat, weights=c, minlength=length) for c in columns.T], axis=-1
    ).reshape(n_groups, *coverage.shape, -1)
    n_targets = (sums.shape[-1] - 7) // 3
    t = 2 + n_targets
    return [
        CellSums(
            coverage.origin,
            coverage.cell,
            group[..., 0],
            group[..., 1],
            group[..., 2:t],
            group[..., t : t + 5],
            group[..., t + 5 :].reshape(*coverage.shape, n_targets, 2),
        )
        for group in sums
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
        raster = Raster(self.origin, self.cell, self.values.shape[:2])
        return np.column_stack(
            [
                field_at(
                    self.values[..., k].astype(np.float64), raster, X, beyond=False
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
        fill = np.moveaxis(
            grid_field(self.values, self.origin, self.cell, xs, ys), -1, 0
        )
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
    coarse = _coarsened_sums(sums, factor)
    values, anchored = _anchors(coarse, spacing / coarse.cell)
    values = biharmonic_fill(values, anchored)
    reach = max(spacing, sums.cell)
    return HoleFill(
        Coverage(sums.origin, sums.cell, known.shape, np.packbits(known, axis=None)),
        # Kept in float32: 225 KB for the DEM's 256 x 220 cells, not 450
        # (its tiles' coefficients are 256 KB), to 1e-7 of the surface.
        values.astype(np.float32),
        sums.origin,
        coarse.cell,
        FILL_NEAR * reach,
        FILL_FAR * reach,
    )


def _anchors(sums, spacing):
    """The fill's fixed values at the cells' centres (n_x, n_y, T) and
    which cells they are: the cells holding data, and the empty ones within
    ``spacing`` (in cells) of one, between the points. Each takes the plane
    fitted through the points around it (Gaussian weights, the points where
    they are): a cell holding data its mean moved along that plane from its
    points' centroid to its centre, an empty one the plane's value there (a
    local mean would flatten the slope at a hole's edge). Left to the sparse
    solve, the cells between the points were most of its unknowns (0.44 s
    for the synthetic terrain's 20,000 points, 0.07 s without them). With
    each mean at its cell's centre, that terrain's seed-0 160 m hole was
    filled at 12.8 m, against 7.3 m with the points where they are."""
    weight = sums.weight
    holding = weight > 0
    between = ~holding & (ndimage.distance_transform_edt(~holding) <= spacing)
    sigma = max(spacing, 1.0)
    centre_i, centre_j = np.meshgrid(
        *(np.arange(n) + 0.5 for n in weight.shape), indexing="ij"
    )

    def smoothed(field):
        return ndimage.gaussian_filter(field, sigma, mode="constant")

    # Moments about each cell's centre (ci, cj) of the smoothed points.
    s = smoothed(weight)
    si, sj, sii, sij, sjj = (smoothed(m) for m in np.moveaxis(sums.moments, -1, 0))
    su, sv = si - centre_i * s, sj - centre_j * s
    suu = sii - 2 * centre_i * si + centre_i**2 * s
    svv = sjj - 2 * centre_j * sj + centre_j**2 * s
    suv = sij - centre_i * sj - centre_j * si + centre_i * centre_j * s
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
    planned = (holding | between) & (s > 1e-12 * weight.max())
    system = system[planned]
    n_targets = sums.targets.shape[-1]
    values = np.zeros((*weight.shape, n_targets))
    at_points = np.where(holding, weight, 1.0)
    centroid = [sums.moments[..., k] / at_points for k in (0, 1)]
    for t in range(n_targets):
        sz = smoothed(sums.targets[..., t])
        siz, sjz = (smoothed(sums.target_moments[..., t, k]) for k in (0, 1))
        right = np.stack([sz, siz - centre_i * sz, sjz - centre_j * sz], axis=-1)
        plane = np.linalg.solve(system, right[planned][..., None])[..., 0]
        intercept, slope_i, slope_j = np.zeros((3, *weight.shape))
        intercept[planned], slope_i[planned], slope_j[planned] = plane.T
        mean = sums.targets[..., t] / at_points
        moved = (
            mean
            + slope_i * (centre_i - centroid[0])
            + slope_j * (centre_j - centroid[1])
        )
        values[..., t] = np.where(holding, moved, intercept)
    anchored = holding | (between & planned)
    return values, anchored


def _coarsened_sums(sums, factor):
    """``sums`` on the raster of cells ``factor`` times larger (same
    origin)."""
    if factor == 1:
        return sums
    moments, target_moments = _affine_moments(sums, 1.0 / factor, np.zeros(2))
    return CellSums(
        sums.origin,
        sums.cell * factor,
        *(
            _coarsened(field, factor)
            for field in (sums.rows, sums.weight, sums.targets, moments, target_moments)
        ),
    )


def _coarsened(values, factor):
    """Sums over blocks of ``factor`` x ``factor`` cells (the last ones of
    each axis padded with zeros)."""
    n_x, n_y = -(-values.shape[0] // factor), -(-values.shape[1] // factor)
    padded = np.zeros((n_x * factor, n_y * factor, *values.shape[2:]))
    padded[: values.shape[0], : values.shape[1]] = values
    blocks = padded.reshape(n_x, factor, n_y, factor, *values.shape[2:])
    return blocks.sum(axis=(1, 3))
