"""Tests of the training domain: bounding box and coverage raster."""

import tracemalloc
import warnings

import numpy as np
import pytest

from rmr_sklearn._domain import (
    COVERAGE_CELLS,
    Coverage,
    Domain,
    OutsideDomainWarning,
    bounding_box,
    outside_share,
)


@pytest.fixture
def points():
    rng = np.random.RandomState(0)
    return rng.uniform([0, 0], [1000, 200], size=(5000, 2))


def test_bounding_box_and_points_outside_it(points):
    box = bounding_box(points)
    np.testing.assert_allclose(
        box,
        [
            [points[:, 0].min(), points[:, 0].max()],
            [points[:, 1].min(), points[:, 1].max()],
        ],
    )
    queries = np.array([[500, 100], [1040, 100], [1060, 100], [500, -20]])
    # 5% of the width (1000 and 200) is a margin of 50 and 10.
    assert outside_share(queries, box) == 2


def test_coverage_cells_are_square_and_small():
    dense = np.random.RandomState(1).uniform([0, 0], [1000, 200], size=(60000, 2))
    coverage = Coverage.of_points(dense, bounding_box(dense))
    assert max(coverage.shape) == COVERAGE_CELLS and coverage.shape[1] < 60
    assert coverage.bits.nbytes <= COVERAGE_CELLS**2 // 8
    assert coverage.occupied().mean() > 0.9


def test_distance_to_the_nearest_point_within_half_a_cell(points):
    box = bounding_box(points)
    coverage = Coverage.of_points(points[points[:, 0] < 500], box)
    queries = np.array([[250.0, 100.0], [700.0, 100.0], [1500.0, 100.0]])
    distance = coverage.distance(queries)
    half_diagonal = coverage.cell / np.sqrt(2)
    assert distance[0] <= half_diagonal
    assert distance[1] == pytest.approx(200, abs=half_diagonal + 2)
    assert distance[2] == pytest.approx(1000, abs=half_diagonal + 2)


def test_merged_coverage_holds_both(points):
    left, right = points[points[:, 0] < 400], points[points[:, 0] > 600]
    coverage = Coverage.of_points(left, bounding_box(left))
    merged = coverage.merged(right, bounding_box(points))
    far = merged.distance(np.array([[100.0, 100.0], [900.0, 100.0], [500.0, 100.0]]))
    # Old cells count as points at their centres: within a cell and a half.
    assert far[0] < 1.5 * merged.cell and far[1] < merged.cell and far[2] > 90


def test_coverage_memory_does_not_grow_with_the_points():
    def peak(n):
        X = np.random.default_rng(0).uniform(size=(n, 2))
        box = bounding_box(X)
        tracemalloc.start()
        Coverage.of_points(X, box)
        used = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return used

    assert peak(1_000_000) < 1.2 * peak(250_000)


def test_a_few_rows_just_outside_are_no_warning_but_many_or_far_ones_are():
    box = np.array([[0.0, 1.0]] * 10)
    rows = np.full((89, 10), 0.5)
    rows[0, 3] = 1.1  # one test row of 89 a tenth of a width beyond the box
    domain = Domain(box)
    assert domain.n_outside(rows) == 0
    rows[:10, 3] = 1.1  # a meaningful share
    assert domain.n_outside(rows) == 10
    rows[:10, 3] = 0.5
    rows[0, 3] = 1.5  # one row half a width out
    assert domain.n_outside(rows) == 1
    assert domain.n_outside(np.array([[1.1] * 10])) == 1  # a lone query


def test_a_grid_counts_its_points_outside_from_its_axes():
    from rmr_sklearn._domain import grid_outside_share, outside_share
    from rmr_sklearn._model import grid_points

    box = np.array([[0.0, 10.0], [-5.0, 5.0]])
    xs, ys = np.linspace(-3, 14, 41), np.linspace(-9, 4, 23)
    for margin in (0.0, 0.05, 0.5):
        assert grid_outside_share(xs, ys, box, margin) == outside_share(
            grid_points(xs, ys), box, margin
        )
    domain = Domain(box)
    assert domain.n_outside_grid(xs, ys) == domain.n_outside(grid_points(xs, ys)) > 0
    inside = np.linspace(0, 10, 5), np.linspace(-5, 5, 5)
    assert domain.n_outside_grid(*inside) == 0


def test_a_routine_cross_validation_in_10_d_does_not_warn():
    from sklearn.datasets import make_regression
    from sklearn.model_selection import cross_val_score

    from rmr_sklearn import RMRegressor

    # Gaussian inputs: 0 to 5 of each fold's 89 test rows lie up to 0.22
    # widths beyond its training box.
    X, y = make_regression(n_samples=445, n_features=10, random_state=0)
    model = RMRegressor(n_components=50, weight_scale=0.5, alpha=1.0, random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", OutsideDomainWarning)
        scores = cross_val_score(model, X, y, cv=5)
    assert np.all(np.isfinite(scores))
