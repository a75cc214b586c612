"""Tests of the training domain: bounding box and coverage raster."""

import tracemalloc

import numpy as np
import pytest

from rmr_sklearn._domain import COVERAGE_CELLS, Coverage, bounding_box, outside_share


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
