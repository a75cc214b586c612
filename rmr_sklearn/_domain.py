"""Where the training data was: its bounding box and, for 2-d inputs, a coarse
coverage raster, small enough to keep in a compact model.

A random mapping model does not extrapolate: outside the data its
predictions follow no data and can be orders of magnitude off. The model
keeps the training domain to warn when asked to predict far from it, and the
raster to mask grid cells far from every training point (as verde's
``distance_mask`` does from the data themselves).
"""

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "Coverage",
    "Domain",
    "OutsideDomainWarning",
    "bounding_box",
    "grid_outside_share",
    "merge_boxes",
    "outside_share",
]

# Cells along the longer side of the coverage raster: 256 x 256 bits pack into
# 8 KiB, which a compact model can afford (its own arrays are a few times M).
COVERAGE_CELLS = 256

# Rows of one block of the coverage's pass over the points.
_COVERAGE_BLOCK_ROWS = 2**16

# Rows this far outside the training box, in widths of the box, are "far".
FAR_OUTSIDE = 0.05
# A prediction warns when at least this share of its rows are far outside,
# or any row is this many widths outside: one test row of a routine
# cross-validation just beyond a 10-d training box is not a warning.
OUTSIDE_SHARE = 0.1
WELL_OUTSIDE = 0.25


class OutsideDomainWarning(UserWarning):
    """Points to predict at lie outside the training domain, where a random
    mapping model follows no data."""


def bounding_box(X):
    """``(min, max)`` of each column, shape (n_features, 2), float64."""
    X = np.asarray(X)
    return np.column_stack([X.min(axis=0), X.max(axis=0)]).astype(np.float64)


def merge_boxes(box, other):
    """The smallest box holding both."""
    return np.column_stack(
        [np.minimum(box[:, 0], other[:, 0]), np.maximum(box[:, 1], other[:, 1])]
    )


def _grown(box, margin):
    """``(low, high)`` of ``box`` grown by ``margin`` of its width on every
    side."""
    width = box[:, 1] - box[:, 0]
    return box[:, 0] - margin * width, box[:, 1] + margin * width


def outside_share(X, box, margin=FAR_OUTSIDE):
    """Number of rows of X outside ``box`` grown by ``margin`` of its width on
    every side."""
    low, high = _grown(box, margin)
    return int(np.count_nonzero(np.any((X < low) | (X > high), axis=1)))


def grid_outside_share(xs, ys, box, margin=FAR_OUTSIDE):
    """:func:`outside_share` of the points of the grid ``xs`` x ``ys`` (a
    2-d box), from its axes: the grid less the points inside on both."""
    low, high = _grown(box, margin)
    inside = [
        np.count_nonzero((axis >= low[k]) & (axis <= high[k]))
        for k, axis in enumerate((xs, ys))
    ]
    return int(xs.size * ys.size - inside[0] * inside[1])


@dataclass(frozen=True)
class Coverage:
    """The cells of a square-celled raster over a 2-d box that hold training
    points, packed one bit a cell.

    Attributes
    ----------
    origin : ndarray of shape (2,)
        The raster's lower-left corner.
    cell : float
        Side of a cell.
    shape : tuple of int
        Cells along x and along y.
    bits : ndarray of uint8
        ``np.packbits`` of the occupancy, x-major.
    """

    origin: np.ndarray
    cell: float
    shape: tuple
    bits: np.ndarray

    @classmethod
    def of_points(cls, X, box):
        """The coverage of the points X over ``box`` (which holds them)."""
        width = np.maximum(box[:, 1] - box[:, 0], 0.0)
        cell = max(float(width.max()) / COVERAGE_CELLS, np.finfo(np.float64).tiny)
        shape = tuple(int(n) for n in np.maximum(np.ceil(width / cell), 1))
        occupied = np.zeros(shape, dtype=bool)
        # In blocks of rows: the cells' indices are 16 bytes a point, and a
        # fit's memory must not grow with the number of points.
        for start in range(0, len(X), _COVERAGE_BLOCK_ROWS):
            block = np.asarray(X[start : start + _COVERAGE_BLOCK_ROWS], np.float64)
            index = np.floor((block - box[:, 0]) / cell).astype(np.intp)
            index = np.clip(index, 0, np.array(shape) - 1)
            occupied[index[:, 0], index[:, 1]] = True
        return cls(box[:, 0].copy(), cell, shape, np.packbits(occupied, axis=None))

    def occupied(self):
        return (
            np.unpackbits(self.bits, count=self.shape[0] * self.shape[1])
            .reshape(self.shape)
            .astype(bool)
        )

    def centres(self):
        """Centres of the occupied cells, shape (n_cells, 2)."""
        ix, iy = np.nonzero(self.occupied())
        return self.origin + (np.column_stack([ix, iy]) + 0.5) * self.cell

    def merged(self, X, box):
        """The coverage of these cells and the points X over the larger
        ``box``: each old cell counts as a point at its centre."""
        return Coverage.of_points(np.vstack([self.centres(), X]), box)

    def distance(self, points):
        """Distance from each point to the nearest occupied cell's centre,
        within half a cell's diagonal of the distance to the nearest training
        point."""
        return cKDTree(self.centres()).query(points, k=1)[0]


@dataclass(frozen=True)
class Domain:
    """The training domain a fitted model keeps: the bounding box of its
    training rows (``domain_``) and, for 2-d inputs, their coverage raster.

    Attributes
    ----------
    box : ndarray of shape (n_features, 2)
        ``(min, max)`` of each column.
    coverage : Coverage or None
        The occupied cells, for 2-d inputs; None otherwise.
    """

    box: np.ndarray
    coverage: Coverage | None = None

    @classmethod
    def of_points(cls, X, box=None, raster_box=None):
        """The domain of the rows X (numpy), of bounding box ``box`` when
        known already, its coverage raster over ``raster_box`` (which holds
        ``box``; None is ``box``)."""
        box = bounding_box(X) if box is None else box
        raster_box = box if raster_box is None else raster_box
        coverage = Coverage.of_points(X, raster_box) if X.shape[1] == 2 else None
        return cls(box, coverage)

    def extended(self, X, box=None, raster_box=None):
        """The domain of this one's rows and the numpy rows X (of bounding
        box ``box`` when known already), its raster over ``raster_box`` (None:
        the merged box)."""
        box = merge_boxes(self.box, bounding_box(X) if box is None else box)
        if self.coverage is None:
            return Domain(box)
        return Domain(
            box, self.coverage.merged(X, box if raster_box is None else raster_box)
        )

    def n_outside(self, X):
        """How many rows of X lie far outside the box (see
        :func:`outside_share`) when they are worth a warning: at least
        ``OUTSIDE_SHARE`` of the rows, or any of them ``WELL_OUTSIDE`` widths
        out; else 0."""
        return self._worth_warning(
            functools.partial(outside_share, X, self.box), X.shape[0]
        )

    def n_outside_grid(self, xs, ys):
        """:meth:`n_outside` of the points of the grid ``xs`` x ``ys``."""
        return self._worth_warning(
            functools.partial(grid_outside_share, xs, ys, self.box), xs.size * ys.size
        )

    @staticmethod
    def _worth_warning(count_outside, n_points):
        """``count_outside(margin)`` at ``FAR_OUTSIDE`` when a warning is
        worth it (see :meth:`n_outside`), else 0."""
        far = count_outside(FAR_OUTSIDE)
        if far >= OUTSIDE_SHARE * n_points or count_outside(WELL_OUTSIDE):
            return far
        return 0

    def distance(self, points):
        """Distance from 2-d points to the nearest training point, within
        half a coverage cell's diagonal."""
        return self.coverage.distance(points)
