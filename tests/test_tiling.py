"""Tests of the tiles and their blending weights."""

import numpy as np
import pytest

from rmr_sklearn._tiling import Tiling


@pytest.fixture
def tiling():
    return Tiling.over(np.array([[0.0, 10.0], [0.0, 6.0]]), [4, 3], 0.1)


def test_weights_sum_to_one_everywhere(tiling):
    u = np.linspace(-5, 15, 2001)
    for axis in (0, 1):
        weights = tiling.axis_weights(axis, u)
        np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=0, atol=1e-15)
        assert np.all(weights >= 0)
    X = np.random.default_rng(0).uniform(-2, 12, size=(500, 2))
    total = np.zeros(len(X))
    for _, rows, weights in tiling.tiles_of(X):
        total[rows] += weights
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-15)


def test_weights_have_continuous_first_derivatives(tiling):
    # Finite differences of the weights change smoothly: no kink at the
    # ends of the ramps (their derivative is 0 there) or anywhere else.
    h = 1e-4
    u = np.arange(0.0, 10.0, h)
    slope = np.diff(tiling.axis_weights(0, u), axis=0) / h
    assert np.abs(np.diff(slope, axis=0)).max() < 1e-2


def test_a_tile_weighs_only_on_its_support(tiling):
    edges, half = tiling.edges[0], tiling.overlap[0]
    np.testing.assert_allclose(half, 0.25)
    support = tiling.support((1, 0))
    np.testing.assert_allclose(support, [[2.5 - half, 5.0 + half], [0.0, 2.0 + 0.2]])
    u = np.array([support[0, 0] - 1e-9, support[0, 0] + 1e-3, 3.5, support[0, 1]])
    w = tiling.axis_weights(0, u)[:, 1]
    assert w[0] == 0.0 and 0 < w[1] < 1e-3 and w[2] == 1.0 and w[3] == 0.0
    assert edges[0] == 0.0 and edges[-1] == 10.0


def test_tiles_of_yields_only_tiles_with_rows(tiling):
    X = np.array([[0.1, 0.1], [9.9, 5.9]])
    found = {index: rows.tolist() for index, rows, _ in tiling.tiles_of(X)}
    assert found == {(0, 0): [0], (3, 2): [1]}
    assert tiling.shape == (4, 3) and tiling.n_tiles == 12
    assert tiling.indices()[:2] == [(0, 0), (0, 1)]


def test_no_overlap_is_a_partition():
    tiling = Tiling.over(np.array([[0.0, 1.0]]), [2], 0.0)
    weights = tiling.axis_weights(0, np.array([0.2, 0.5, 0.8]))
    np.testing.assert_array_equal(weights, [[1, 0], [0, 1], [0, 1]])
