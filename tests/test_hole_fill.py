"""Tests of the hole fill's engine: cell sums, the biharmonic surface, the
spacing and the blend."""

import numpy as np
import pytest

from rmr_sklearn._domain import Coverage, bounding_box
from rmr_sklearn._hole_fill import (
    biharmonic_fill,
    cell_sums,
    data_spacing,
    fill_holes,
)


def _plane(X):
    return 3.0 + 0.5 * X[..., 0] - 0.25 * X[..., 1]


def _holed_grid(step=1.0, hole=(20.0, 30.0)):
    axis = np.arange(0.0, 50.0, step)
    X = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    inside = np.all((X >= hole[0]) & (X <= hole[1]), axis=1)
    return X[~inside], X[inside]


def test_biharmonic_fill_keeps_the_known_cells_and_continues_a_plane():
    # A plane has no Laplacian inside the raster: the fill of an interior
    # hole is the plane itself.
    ix, iy = np.meshgrid(np.arange(40.0), np.arange(30.0), indexing="ij")
    values = _plane(np.stack([ix, iy], axis=-1))[..., None]
    known = np.ones(values.shape[:2], dtype=bool)
    known[10:25, 8:20] = False
    filled = biharmonic_fill(np.where(known[..., None], values, 0.0), known)
    np.testing.assert_allclose(filled, values, atol=1e-8)
    # Two targets at once, each its own fill.
    both = np.concatenate([values, 2 * values], axis=-1)
    filled = biharmonic_fill(np.where(known[..., None], both, 0.0), known)
    np.testing.assert_allclose(filled[..., 1], 2 * filled[..., 0], atol=1e-8)


def test_cell_sums_are_additive_over_rows_and_groups():
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 10, size=(1000, 2))
    Y = np.column_stack([_plane(X), X[:, 0] ** 2])
    weight = rng.uniform(0, 2, size=1000)
    weight[:50] = 0.0  # rows of no weight are not data
    coverage = Coverage.of_points(X, bounding_box(X))
    (whole,) = cell_sums(X, Y, weight, coverage)
    (first,) = cell_sums(X[:400], Y[:400], weight[:400], coverage)
    (second,) = cell_sums(X[400:], Y[400:], weight[400:], coverage)
    both = first + second
    for name in ("rows", "weight", "targets"):
        np.testing.assert_allclose(getattr(both, name), getattr(whole, name))
    assert whole.rows.sum() == 950
    np.testing.assert_allclose(whole.targets.sum(axis=(0, 1)), Y.T @ weight)
    labels = rng.randint(0, 3, size=1000)
    groups = cell_sums(X, Y, weight, coverage, labels, 3)
    np.testing.assert_allclose(sum(g.weight for g in groups), whole.weight)
    one = labels == 1
    (group_one,) = cell_sums(X[one], Y[one], weight[one], coverage)
    np.testing.assert_allclose(groups[1].targets, group_one.targets)


def test_cell_sums_on_a_larger_raster_keep_their_totals():
    rng = np.random.RandomState(1)
    X = rng.uniform(0, 10, size=(500, 2))
    Y = _plane(X)[:, None]
    small = Coverage.of_points(X, bounding_box(X))
    (sums,) = cell_sums(X, Y, None, small)
    assert sums.on(small) is sums
    larger = Coverage.of_points(X, np.array([[-5.0, 12.0], [0.0, 20.0]]))
    moved = sums.on(larger)
    assert moved.rows.shape == larger.shape
    for name in ("rows", "weight", "targets"):
        np.testing.assert_allclose(
            getattr(moved, name).sum(axis=(0, 1)), getattr(sums, name).sum(axis=(0, 1))
        )


@pytest.mark.parametrize("step", [1.0, 3.0])
def test_data_spacing_is_the_step_of_a_grid_with_a_hole(step):
    known = np.zeros((90, 90), dtype=bool)
    stride = int(step)
    known[::stride, ::stride] = True
    known[30:60, 30:60] = False  # a hole does not count
    spacing = data_spacing(known, cell=2.0, n_rows=int(known.sum()))
    assert spacing == pytest.approx(2.0 * step, rel=0.1)


def test_fill_continues_a_plane_across_a_hole_and_leaves_the_data():
    X, holed = _holed_grid()
    Y = _plane(X)[:, None]
    coverage = Coverage.of_points(X, bounding_box(X))
    fill = fill_holes(cell_sums(X, Y, None, coverage)[0])
    # At the data the fill has no share; at the hole's centre it has it all,
    # and continues the plane.
    model = np.zeros((len(X), 1))
    np.testing.assert_array_equal(fill.blended(X, model), model)
    centre = np.array([[25.0, 25.0], [24.0, 26.5]])
    np.testing.assert_allclose(
        fill.blended(centre, np.zeros((2, 1)))[:, 0], _plane(centre), atol=0.05
    )
    assert fill.share(np.array([0.0, fill.near, fill.far, 10 * fill.far])).tolist() == [
        0.0,
        0.0,
        1.0,
        1.0,
    ]
    # On a grid, as at its points.
    xs, ys = np.linspace(15, 35, 9), np.linspace(18, 33, 7)
    grid = fill.blended_grid(xs, ys, np.zeros((1, ys.size, xs.size)))
    points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    at_points = fill.blended(points, np.zeros((len(points), 1)))
    np.testing.assert_allclose(grid.reshape(-1), at_points[:, 0], atol=1e-9)


def test_no_fill_without_an_empty_cell():
    # A 300 x 300 grid: a point in each of the raster's 256 x 256 cells.
    axis = np.linspace(0.0, 1.0, 300)
    X = np.stack(np.meshgrid(axis, axis), axis=-1).reshape(-1, 2)
    coverage = Coverage.of_points(X, bounding_box(X))
    assert fill_holes(cell_sums(X, X[:, :1], None, coverage)[0]) is None


def test_sparse_points_are_filled_on_cells_of_about_their_spacing():
    # 1,000 points on a 256-cell raster: cells of about a point each, so the
    # solve and the kept raster stay small.
    rng = np.random.RandomState(3)
    X = rng.uniform(0, 100, size=(1000, 2))
    coverage = Coverage.of_points(X, bounding_box(X))
    fill = fill_holes(cell_sums(X, _plane(X)[:, None], None, coverage)[0])
    assert fill.cell >= 4 * coverage.cell
    assert fill.values.shape[0] <= 256 // 4


def test_cells_between_scattered_points_continue_their_plane():
    # Scattered points leave most cells empty between them: those near a
    # point take the local plane through its neighbours, not their mean.
    rng = np.random.RandomState(4)
    X = rng.uniform(0, 50, size=(6000, 2))
    X = X[~np.all((X > 20) & (X < 32), axis=1)]
    coverage = Coverage.of_points(X, bounding_box(X))
    (sums,) = cell_sums(X, _plane(X)[:, None], None, coverage)
    assert (sums.weight == 0).mean() > 0.8
    fill = fill_holes(sums)
    points = rng.uniform(2, 48, size=(2000, 2))
    error = fill.at(points)[:, 0] - _plane(points)
    # The planes place each point where it is: with each cell's mean at its
    # centre, up to half a fill cell (0.29) from its points on a slope of
    # 0.56, the error was 0.052 RMS.
    assert fill.cell > 2 * coverage.cell
    assert np.sqrt(np.mean(error**2)) < 0.005 and np.abs(error).max() < 0.02


def test_position_moments_follow_the_raster():
    rng = np.random.RandomState(6)
    X = rng.uniform(0, 10, size=(800, 2))
    Y = np.column_stack([_plane(X), X[:, 1]])
    small = Coverage.of_points(X, bounding_box(X))
    larger = Coverage.of_points(X, np.array([[-5.0, 12.0], [-1.0, 20.0]]))
    (on_small,) = cell_sums(X, Y, None, small)
    (on_larger,) = cell_sums(X, Y, None, larger)
    moved = on_small.on(larger)
    for name in ("moments", "target_moments"):
        np.testing.assert_allclose(
            getattr(moved, name).sum(axis=(0, 1)),
            getattr(on_larger, name).sum(axis=(0, 1)),
        )
    # Each row's position, in cells from the origin.
    (one,) = cell_sums(X[:1], Y[:1], None, small)
    i, j = (X[0] - small.origin) / small.cell
    np.testing.assert_allclose(
        one.moments.sum(axis=(0, 1)), [i, j, i * i, i * j, j * j]
    )


def test_a_fill_with_no_cell_left_to_solve():
    # Cells between the points are filled locally; with no hole there is
    # nothing left for the sparse solve.
    values = np.arange(12.0).reshape(3, 4, 1)
    np.testing.assert_array_equal(
        biharmonic_fill(values, np.ones((3, 4), bool)), values
    )
    X, _ = _holed_grid(step=2.0, hole=(-1.0, -1.0))
    coverage = Coverage.of_points(X, bounding_box(X))
    fill = fill_holes(cell_sums(X, _plane(X)[:, None], None, coverage)[0])
    assert np.all(np.isfinite(fill.values))
    model = np.zeros((len(X), 1))
    np.testing.assert_array_equal(fill.blended(X, model), model)


def test_each_target_has_its_own_fill():
    X, _ = _holed_grid()
    Y = np.column_stack([_plane(X), np.sin(X[:, 0] / 7.0)])
    coverage = Coverage.of_points(X, bounding_box(X))
    both = fill_holes(cell_sums(X, Y, None, coverage)[0])
    for k in range(2):
        alone = fill_holes(cell_sums(X, Y[:, k], None, coverage)[0])
        np.testing.assert_allclose(both.values[..., k], alone.values[..., 0])
