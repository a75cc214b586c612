"""Overlapping tiles over a box, and blending weights that sum to one.

The box is cut into ``counts[d]`` intervals along each axis d; around each
interior cut ``b`` the two neighbouring intervals overlap on ``[b - o, b + o]``
(``o`` the axis's ``overlap``), where the left one's weight falls from 1 to 0
as ``cos²`` and the right one's rises as ``sin²`` of the same angle. So along
every axis the weights sum to one exactly, and have continuous first
derivatives (the ramps are flat at both ends); a tile's weight is the product
of its axes' weights, and the tiles' weights sum to one everywhere, outside
the box too (the outer tiles reach to infinity). A tile's support, where its
weight is positive, is its interval widened by ``o`` on each interior side.

This module knows nothing of estimators: boxes and arrays go in.
"""

import itertools
from dataclasses import dataclass

import numpy as np

__all__ = ["Tiling"]


@dataclass(frozen=True)
class Tiling:
    """Tiles over a box: cuts along each axis and the overlap around them.

    Attributes
    ----------
    edges : tuple of ndarray
        Per axis, the ``counts[d] + 1`` ends of the tiles' intervals, the
        first and last those of the box.
    overlap : ndarray of shape (n_axes,)
        Per axis, the half-width of the blending ramps around each cut.
    """

    edges: tuple
    overlap: np.ndarray

    @classmethod
    def over(cls, box, counts, overlap):
        """``counts[d]`` equal tiles along each axis of ``box`` (shape
        (n_axes, 2)), neighbours overlapping by ``overlap`` of a tile's width
        on each side of their cut (at most 0.5: the ramps of a tile's two cuts
        then meet in its middle)."""
        box = np.asarray(box, dtype=np.float64)
        counts = [int(c) for c in counts]
        edges = tuple(
            np.linspace(low, high, count + 1)
            for (low, high), count in zip(box, counts, strict=True)
        )
        widths = np.array(
            [(high - low) / c for (low, high), c in zip(box, counts, strict=True)]
        )
        return cls(edges, overlap * widths)

    @property
    def shape(self):
        """Tiles along each axis."""
        return tuple(len(edges) - 1 for edges in self.edges)

    @property
    def n_tiles(self):
        return int(np.prod(self.shape))

    def indices(self):
        """Every tile's index, one tuple of per-axis positions each, in
        C order (the last axis fastest)."""
        return list(itertools.product(*(range(n) for n in self.shape)))

    def axis_weights(self, axis, u):
        """The weights of the tiles along ``axis`` at coordinates ``u``,
        shape (len(u), counts[axis]); each row sums to one."""
        u = np.asarray(u, dtype=np.float64)
        edges, half = self.edges[axis], self.overlap[axis]
        weights = np.ones((u.size, len(edges) - 1))
        for cut in range(1, len(edges) - 1):
            if half > 0:
                ramp = np.clip((u - (edges[cut] - half)) / (2 * half), 0.0, 1.0)
            else:
                ramp = (u >= edges[cut]).astype(np.float64)
            # Exactly 0 past the ramp (cos² of pi/2 is not), for the supports.
            left = np.where(ramp < 1.0, np.cos(0.5 * np.pi * ramp) ** 2, 0.0)
            weights[:, :cut] *= left[:, None]
            weights[:, cut:] *= (1.0 - left)[:, None]
        return weights

    def weights_of(self, index, X):
        """The weights of tile ``index`` at rows ``X``, shape (len(X),)."""
        weights = np.ones(len(X))
        for axis, position in enumerate(index):
            weights *= self.axis_weights(axis, X[:, axis])[:, position]
        return weights

    def support(self, index):
        """The box, shape (n_axes, 2), where tile ``index`` has weight: its
        interval widened by the overlap on its interior sides (the outer
        tiles' outer sides are those of the tiling's box)."""
        box = []
        for axis, position in enumerate(index):
            edges, half = self.edges[axis], self.overlap[axis]
            low = edges[position] - (half if position > 0 else 0.0)
            high = edges[position + 1] + (half if position < len(edges) - 2 else 0.0)
            box.append((low, high))
        return np.array(box)

    def tiles_of(self, X):
        """For every tile with rows of X in its support: its index, those
        rows and their weights in it (positive)."""
        per_axis = [self.axis_weights(axis, X[:, axis]) for axis in range(X.shape[1])]
        for index in self.indices():
            weight = per_axis[0][:, index[0]].copy()
            for axis in range(1, len(index)):
                weight *= per_axis[axis][:, index[axis]]
            rows = np.flatnonzero(weight > 0)
            if rows.size:
                yield index, rows, weight[rows]
