import pickle

import numpy as np
import pytest

from rmr_sklearn._calibration import (
    GAP_SHARE,
    N_BLOCK_FOLDS,
    VARIOGRAM_ROWS,
    UncertaintyCalibration,
    block_of,
    calibration_plan,
    fit_calibration,
    near_distance,
    remainder_groups,
    sums_match,
    terrain_variogram,
    variogram_rows,
)
from rmr_sklearn._coverage_fields import (
    LOCAL_EXPONENT,
    coarse_axis,
    field_at,
    grid_distance,
    grid_interpolation,
    group_occupancy,
    held_out_distance,
    interpolation_weights,
    local_scale_field,
    residual_sums,
    row_distance,
)
from rmr_sklearn._domain import Coverage


def grid_points(n=60):
    xs = np.arange(n, dtype=float)
    return np.column_stack([np.tile(xs, n), np.repeat(xs, n)])


def test_plan_holds_out_blocks_and_gaps():
    X = grid_points()
    plan = calibration_plan(X, len(X), 2, seed=0)
    gap = N_BLOCK_FOLDS + 1
    assert plan.n_groups == N_BLOCK_FOLDS + 2
    assert abs(np.mean(plan.labels == gap) - GAP_SHARE) < 0.02
    # Every block fold's model leaves the gaps out too; the gaps' only them.
    assert all(gap in left_out for left_out, _ in plan.held_out)
    assert plan.held_out[-1] == ((gap,), gap) and plan.gaps[-1]
    for (_, group), rows in zip(plan.held_out, plan.evaluated, strict=True):
        assert np.all(plan.labels[rows] == group)


def test_plan_without_two_columns_is_random_folds():
    X = np.random.RandomState(0).normal(size=(500, 3))
    plan = calibration_plan(X, len(X), 3, seed=0)
    assert all(plan.gaps)
    assert np.bincount(plan.labels).min() >= 500 // plan.n_groups


def test_interpolation_is_linear_and_constant_beyond():
    knots = np.array([0.0, 1.0, 3.0])
    left, right, t = interpolation_weights(np.array([-1.0, 0.5, 2.0, 5.0]), knots)
    values = (1 - t) * knots[left] + t * knots[right]
    np.testing.assert_allclose(values, [0.0, 0.5, 2.0, 3.0])
    assert coarse_axis(np.arange(10.0), 4).tolist() == [0.0, 3.0, 6.0, 9.0]


def test_grid_interpolation_is_bilinear_on_every_trailing_column():
    x_knots, y_knots = np.array([0.0, 1.0, 3.0, 4.0]), np.array([0.0, 2.0, 5.0])
    xx, yy = np.meshgrid(x_knots, y_knots, indexing="ij")
    field = np.stack([1 + 2 * xx - yy + 0.5 * xx * yy, xx * yy], axis=-1)
    xs, ys = np.array([-1.0, 0.5, 2.5, 4.0, 6.0]), np.array([-2.0, 1.0, 3.5, 9.0])
    grid = grid_interpolation(field, x_knots, y_knots, xs, ys)
    assert grid.shape == (ys.size, xs.size, 2)
    # Bilinear in each cell is exact on a bilinear field; beyond the knots
    # each axis is clamped.
    cx, cy = np.clip(xs, 0, 4)[None, :], np.clip(ys, 0, 5)[:, None]
    np.testing.assert_allclose(grid[..., 0], 1 + 2 * cx - cy + 0.5 * cx * cy)
    np.testing.assert_allclose(grid[..., 1], cx * cy)
    np.testing.assert_allclose(
        grid_interpolation(field[..., 1], x_knots, y_knots, xs, ys), grid[..., 1]
    )


def test_distances_agree_on_rows_and_grids_and_see_holes():
    X = grid_points()
    keep = ~np.all((X >= 20) & (X < 40), axis=1)  # a 20 x 20 hole
    box = np.array([[0.0, 59.0], [0.0, 59.0]])
    coverage = Coverage.of_points(X[keep], box)
    xs = ys = np.linspace(-5.0, 64.0, 23)
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    np.testing.assert_allclose(
        grid_distance(coverage, xs, ys).ravel(), row_distance(coverage, points)
    )
    centre = row_distance(coverage, np.array([[29.5, 29.5], [5.0, 5.0]]))
    assert centre[0] == pytest.approx(10.0, abs=1.0)
    assert centre[1] < 0.5


def test_distances_of_each_coverage_are_their_own_when_remembered():
    # The distance field is kept between calls: a second coverage of the
    # same raster (another model's) must get its own, and the first its
    # own again.
    X = grid_points()
    box = np.array([[0.0, 59.0], [0.0, 59.0]])
    hole = np.all((X >= 20) & (X < 40), axis=1)
    with_hole = Coverage.of_points(X[~hole], box)
    whole = Coverage.of_points(X, box)
    centre = np.array([[29.5, 29.5]])
    for _ in range(2):
        assert row_distance(with_hole, centre)[0] == pytest.approx(10.0, abs=1.0)
        assert row_distance(whole, centre)[0] < 1.0
        # Scaled by the hole's size off its centre (the same at it).
        off_centre = centre - [5.0, 0.0]
        assert (
            row_distance(with_hole, off_centre, 2.0)[0]
            > row_distance(with_hole, off_centre)[0]
        )


def test_held_out_distance_leaves_the_groups_out():
    X = grid_points(40)
    labels = (X[:, 0] >= 20).astype(int)  # the right half is group 1
    coverage = Coverage.of_points(X, np.array([[0.0, 39.0], [0.0, 39.0]]))
    occupancy = group_occupancy(X, labels, 2, coverage)
    far = held_out_distance(occupancy, (1,), coverage, np.array([[39.0, 10.0]]))
    near = held_out_distance(occupancy, (), coverage, np.array([[39.0, 10.0]]))
    assert far[0] == pytest.approx(20.0, abs=1.0) and near[0] < 0.5


def synthetic_residuals(n=6000, seed=0):
    rng = np.random.RandomState(seed)
    distance = np.concatenate([rng.uniform(0, 1, n // 2), rng.uniform(1, 20, n // 2)])
    posterior = np.full((n, 1), 2.0)
    truth_std = posterior[:, 0] * (1 + distance)
    residuals = (truth_std * rng.normal(size=n))[:, None]
    return residuals, posterior, distance, truth_std


def test_fit_calibration_learns_the_growth_with_distance():
    residuals, posterior, distance, truth_std = synthetic_residuals()
    calibration = fit_calibration(residuals, posterior, distance, near=1.0)
    assert np.all(np.diff(calibration.ratios[:, 0]) >= 0)
    std = calibration.std(posterior, distance)[:, 0]
    far = distance > 5
    assert np.median(std[far] / truth_std[far]) == pytest.approx(1.0, abs=0.15)
    # Gaussian scores: the 90% quantile of |z| is 1.645 in both classes.
    np.testing.assert_allclose(calibration.quantile(0.9)[:, 0], 1.645, atol=0.12)
    lower = calibration.quantile(0.5)[:, 0]
    assert np.all(lower < calibration.quantile(0.9)[:, 0])
    # Beyond the table: a power law, still growing.
    assert calibration.ratio(np.array([40.0]))[0, 0] > calibration.ratios[-1, 0]


def test_fit_calibration_without_posterior_is_on_the_residuals_scale():
    residuals, _, distance, truth_std = synthetic_residuals()
    calibration = fit_calibration(residuals, None, distance, near=1.0)
    assert not calibration.uses_posterior
    std = calibration.std(None, distance)[:, 0]
    near = distance <= 1
    assert np.mean(std[near]) == pytest.approx(np.mean(truth_std[near]), rel=0.2)


def test_heavy_tails_widen_the_conformal_quantile():
    rng = np.random.RandomState(0)
    n = 4000
    residuals = rng.standard_t(2.5, size=(n, 1))
    calibration = fit_calibration(residuals, np.ones((n, 1)), np.zeros(n), near=0.0)
    std = calibration.std(np.ones((n, 1)), np.zeros(n))
    half = calibration.half_width(std, np.zeros(n), 0.9)
    assert np.mean(np.abs(residuals) <= half) == pytest.approx(0.9, abs=0.02)


def test_far_interval_covers_holes_as_hard_as_the_hardest_block():
    # Far from the data the errors of one block move together (each block
    # its own scale): the far quantile is the hardest block's, so that every
    # held-out block has 90% of its rows covered at coverage 0.9 (a quantile
    # pooled over rows, or the conformal one over blocks, leaves the worse
    # blocks uncovered).
    rng = np.random.RandomState(0)
    n_blocks, per_block = 40, 100
    block = np.repeat(np.arange(n_blocks), per_block)
    scale = np.exp(0.6 * rng.normal(size=n_blocks))[block]
    n = n_blocks * per_block
    residuals = (scale * rng.normal(size=n))[:, None]
    distance = np.full(n, 10.0)
    calibration = fit_calibration(
        residuals, np.ones((n, 1)), distance, near=1.0, block=block
    )
    std = calibration.std(np.ones((n, 1)), distance)
    covered = np.abs(residuals) <= calibration.half_width(std, distance, 0.9)
    per_block_coverage = np.bincount(block, covered[:, 0]) / per_block
    assert np.all(per_block_coverage >= 0.9)
    assert np.mean(covered) < 0.995


@pytest.mark.parametrize("growth", [1.0, 2.0])
def test_far_std_grows_as_the_blocks_show_with_the_posterior(growth):
    # Far from the data, blocks whose error grows as the posterior std to
    # the power `growth`: the std follows it (a power of 2 is learned and
    # used), and a linear growth keeps the posterior's own scale.
    rng = np.random.RandomState(0)
    n_blocks, per_block = 30, 60
    block = np.repeat(np.arange(n_blocks), per_block)
    posterior_of_block = np.exp(rng.uniform(np.log(0.5), np.log(4.0), n_blocks))
    posterior = posterior_of_block[block][:, None]
    residuals = posterior**growth * rng.normal(size=(len(block), 1))
    distance = np.full(len(block), 10.0)
    calibration = fit_calibration(residuals, posterior, distance, near=1.0, block=block)
    assert calibration.std_power[0] == pytest.approx(growth, abs=0.15)
    std = calibration.std(posterior, distance)[:, 0]
    rms = np.sqrt(np.bincount(block, residuals[:, 0] ** 2) / per_block)
    # The std of each block against its RMS residual, over blocks: flat.
    ratio = std[::per_block] / rms
    assert np.ptp(np.log(ratio)) < np.log(2.0)
    # Near the data the posterior enters as it is.
    pair = posterior[[0, per_block]]
    near = calibration.std(pair, np.array([0.5, 0.5]))[:, 0]
    assert near[1] / near[0] == pytest.approx(pair[1, 0] / pair[0, 0])


def test_too_few_blocks_fit_no_power_of_the_posterior():
    residuals, posterior, distance, _ = synthetic_residuals()
    calibration = fit_calibration(
        residuals, posterior, distance, near=1.0, block=np.zeros(len(distance), int)
    )
    assert calibration.std_power is None and calibration.std_reference is None


def test_calibration_pickles_and_near_distance():
    residuals, posterior, distance, _ = synthetic_residuals(600)
    calibration = fit_calibration(residuals, posterior, distance, near=1.0)
    copy = pickle.loads(pickle.dumps(calibration))
    assert isinstance(copy, UncertaintyCalibration)
    np.testing.assert_array_equal(copy.ratios, calibration.ratios)
    assert near_distance(np.arange(101.0)) == pytest.approx(95.0)
    assert near_distance(np.zeros(0)) == 0.0


def test_local_scale_is_larger_where_the_residuals_are():
    X = grid_points(80)
    squared = np.where(X[:, 0] < 40, 1.0, 16.0)  # RMS 1 left, 4 right
    coverage = Coverage.of_points(X, np.array([[0.0, 79.0], [0.0, 79.0]]))
    sums, counts = residual_sums(X, squared, coverage)
    assert sums.sum() == pytest.approx(squared.sum()) and counts.sum() == len(X)
    field = local_scale_field(sums, counts)
    left = field_at(field, coverage, np.array([[10.0, 40.0]]), beyond=False)
    right = field_at(field, coverage, np.array([[70.0, 40.0]]), beyond=False)
    # RMS ratio 4 to the power LOCAL_EXPONENT, less the shrinkage.
    assert 1.3 < right[0] / left[0] <= 4.0**LOCAL_EXPONENT


def test_blocks_tile_the_box():
    box = np.array([[0.0, 8.0], [0.0, 8.0]])
    X = np.array([[0.5, 0.5], [7.9, 0.5], [8.0, 8.0]])
    assert block_of(box, X).tolist() == [0, 7 * 8, 63]


def test_hole_scaled_distance_is_farther_in_a_larger_hole():
    X = grid_points(80)
    small = np.all((X >= 10) & (X < 20), axis=1)
    large = np.all((X >= 40) & (X < 70), axis=1)
    box = np.array([[0.0, 79.0], [0.0, 79.0]])
    coverage = Coverage.of_points(X[~small & ~large], box)
    near = 1.0
    # At the same distance (3) from the data, farther in the larger hole;
    # near the data and at a hole's centre, the distance itself.
    points = np.array([[12.5, 14.5], [42.5, 54.5], [5.0, 5.0], [54.5, 54.5]])
    raw = row_distance(coverage, points)
    scaled = row_distance(coverage, points, near)
    assert raw[0] == pytest.approx(raw[1], rel=0.1)
    assert raw[0] <= scaled[0] < 0.7 * scaled[1] and raw[1] < scaled[1]
    np.testing.assert_allclose(scaled[2:], raw[2:], rtol=0.01)
    xs = ys = np.linspace(0.0, 79.0, 17)
    grid_points_ = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    np.testing.assert_allclose(
        grid_distance(coverage, xs, ys, near).ravel(),
        row_distance(coverage, grid_points_, near),
    )


def test_variogram_of_planes_is_half_the_lag_times_the_slope():
    # z = a x over isotropic lags h: (a h cos θ)² / 2 averages a² h² / 4.
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 100, size=(1500, 2))
    Y = np.column_stack([X[:, 0], 3.0 * X[:, 1]])
    weight = np.ones(len(X))
    lags, std = terrain_variogram(X, Y, weight)
    middle = (lags > 5) & (lags < 50)
    np.testing.assert_allclose(std[middle, 0], lags[middle] / 2, rtol=0.1)
    np.testing.assert_allclose(std[middle, 1], 3.0 * std[middle, 0], rtol=0.1)
    assert np.all(np.diff(std, axis=0) >= 0)
    # Rows of zero weight are not the terrain's.
    Y_spoiled = Y.copy()
    Y_spoiled[:100] = 1e6
    weight[:100] = 0.0
    _, spoiled = terrain_variogram(X, Y_spoiled, weight)
    assert spoiled.max() < 1e3
    assert terrain_variogram(X[:2], Y[:2], weight[:2]) is None
    # Equal targets over the shortest lags (quantised, flat ground) bound the
    # growth from there; constant targets have none.
    terraced = np.floor(X[:, :1] / 20.0)
    _, steps = terrain_variogram(X, terraced, np.ones(len(X)))
    assert steps[0, 0] >= 1e-3 * steps[-1, 0] > 0
    assert terrain_variogram(X, np.ones((len(X), 1)), np.ones(len(X))) is None
    # Its rows: all of few, else the same seeded share, numpy or dask alike.
    np.testing.assert_array_equal(variogram_rows(1500, 0), np.arange(1500))
    rows = variogram_rows(10_000, 3)
    assert rows.size == VARIOGRAM_ROWS == np.unique(rows).size
    np.testing.assert_array_equal(rows, variogram_rows(10_000, 3))


def test_far_std_follows_the_variogram_beyond_the_blocks():
    # Held-out errors growing as the distance, up to 50; the terrain varies
    # no more beyond 60: the std there levels off as the variogram does,
    # where a power law of the held-out table alone would go on growing.
    rng = np.random.RandomState(0)
    distance = rng.uniform(0.0, 50.0, 6000)
    residuals = rng.normal(size=(6000, 1)) * np.maximum(distance, 1.0)[:, None]
    variogram = (np.array([1.0, 10.0, 60.0, 100.0]), np.array([[0.5], [5], [30], [30]]))
    ones = np.ones((6000, 1))
    grown = fit_calibration(residuals, ones, distance, 5.0, variogram=variogram)
    plain = fit_calibration(residuals, ones, distance, 5.0)
    far = np.array([45.0, 200.0])
    grown_std = grown.std(np.ones((2, 1)), far)[:, 0]
    plain_std = plain.std(np.ones((2, 1)), far)[:, 0]
    assert grown_std[1] / grown_std[0] == pytest.approx(30.0 / 22.5, rel=0.15)
    assert plain_std[1] / plain_std[0] > 3.0
    # The lag, not the hole-scaled distance, is what the terrain varies over.
    np.testing.assert_allclose(
        grown.std(np.ones((1, 1)), [300.0], lag=[45.0]),
        grown.std(np.ones((1, 1)), [45.0]),
        rtol=0.05,
    )


def test_remainder_groups_and_the_rows_a_model_summed():
    from rmr_sklearn._stats import accumulate_stats

    X = grid_points(40)
    plan = calibration_plan(X, len(X), 2, seed=0)
    # The blocks never held out; random folds are each held out once.
    assert remainder_groups(plan) == [N_BLOCK_FOLDS]
    assert remainder_groups(calibration_plan(X, len(X), 3, seed=0)) == []
    rng = np.random.RandomState(0)
    Y = rng.normal(size=(len(X), 2)) + 100.0
    weight = rng.uniform(0.5, 2.0, len(X))

    def features(rows):
        return np.cos(rows @ np.ones((2, 3)))

    stats = accumulate_stats(
        X,
        Y,
        features,
        y_offset=Y.mean(axis=0),
        s_offset=np.zeros(3),
        sample_weight=weight,
    )
    assert sums_match(stats, Y[::-1], weight[::-1])
    assert not sums_match(stats, Y[1:], weight[1:])
    assert not sums_match(stats, Y, weight * 1.01)
    other = Y.copy()
    other[0, 1] += 1.0
    assert not sums_match(stats, other, weight)


def test_departure_from_the_fill_enters_the_far_std():
    # Far from the data the held-out errors are the predictions' departures
    # from the fill (features gone astray), plus a little: the far std follows
    # a new point's departure; near the data (no departure) it is as it was.
    rng = np.random.RandomState(0)
    n = 6000
    distance = rng.uniform(0.0, 50.0, n)
    far = distance > 5.0
    departure = np.where(far, rng.normal(0.0, 10.0, n), 0.0)[:, None]
    residuals = departure + rng.normal(size=(n, 1)) * np.where(far, 0.1, 1.0)[:, None]
    ones = np.ones((n, 1))
    with_departure = fit_calibration(
        residuals, ones, distance, 5.0, departure=departure
    )
    without = fit_calibration(residuals, ones, distance, 5.0)
    new = np.array([[30.0], [-5.0], [0.0]])
    std = with_departure.std(np.ones((3, 1)), [40.0] * 3, departure=new)[:, 0]
    np.testing.assert_allclose(std[:2], np.abs(new[:2, 0]), rtol=0.05)
    assert std[2] < 1.0  # what the departure leaves: the 0.1 noise
    # A std without the departure cannot tell these points apart.
    plain = without.std(np.ones((3, 1)), [40.0] * 3)[:, 0]
    assert np.ptp(plain) == 0
    near = [[2.0]]
    np.testing.assert_allclose(
        with_departure.std(np.ones((1, 1)), [2.0], departure=np.zeros((1, 1))),
        without.std(np.ones((1, 1)), near[0]),
        rtol=1e-9,
    )
