"""Tests of the weight scale's choice (weight_scale="auto")."""

import numpy as np
import pytest

from rmr_sklearn import RMRegressor
from rmr_sklearn._choosing.weight_scale import (
    neighbour_score,
    plan_search,
    rule_scale,
    scale_ceiling,
    search_scale,
)


def test_rule_scale_grows_with_rows_and_is_capped_by_features():
    small = rule_scale(50, 2, 2000, "uniform")
    large = rule_scale(5000, 2, 2000, "uniform")
    assert small < large
    assert rule_scale(10**8, 2, 2000, "uniform") == pytest.approx(0.7 * np.sqrt(2000))
    assert rule_scale(5000, 10, 2000, "uniform") < large
    assert rule_scale(5000, 2, 2000, "normal") != large


@pytest.mark.parametrize("start", [0.1, 2.0, 64.0])
def test_search_scale_walks_to_the_minimum_on_a_sqrt2_grid(start):
    best, tried = search_scale(lambda s, _: (np.log2(s) - 3.0) ** 2 + 1.0, start)
    assert best == pytest.approx(8.0, rel=0.42)  # within a step of sqrt(2)
    # It only scores scales on its way, and a step beyond.
    low, high = min(best, start), max(best, start)
    assert min(tried) >= low / 1.42 and max(tried) <= high * 1.42


def test_search_scale_stops_on_a_plateau():
    best, tried = search_scale(lambda s, _: 1.0, 3.0)
    assert best == 3.0 and len(tried) == 3


def _plateau_then_detail(scale, _):
    """A score flat up to 20, where finer detail comes in, best near 32."""
    return 1.0 if scale < 20 else 0.1 + abs(np.log2(scale / 32.0))


def test_search_scale_looks_past_a_plateau_while_detail_is_missing():
    # Without the hint the walk stops on the plateau, where it started.
    best, tried = search_scale(_plateau_then_detail, 4.0)
    assert best == 4.0 and len(tried) == 3
    best, tried = search_scale(
        _plateau_then_detail, 4.0, missing_detail=lambda score: score > 0.5
    )
    assert best == pytest.approx(32.0, rel=0.42)
    # Not past the ceiling, and not once the detail is found.
    best, tried = search_scale(
        _plateau_then_detail, 4.0, 15.0, missing_detail=lambda score: score > 0.5
    )
    assert best == 4.0 and max(tried) <= 15.0
    best, tried = search_scale(
        lambda s, _: (np.log2(s) - 3.0) ** 2 + 1.0,
        8.0,
        missing_detail=lambda score: score > 0.5,
    )
    # Missing detail (every score > 0.5) sends it twice past 8, to 8 x 2.8
    # and 8 x 8, both worse: no more.
    assert best == 8.0 and max(tried) == pytest.approx(64.0)
    assert len(tried) == 3 + 2


def test_neighbour_score_is_the_nearest_rows_error_over_the_variance():
    rng = np.random.RandomState(0)
    X = rng.uniform(size=(4000, 2))
    signal, noise = np.sin(3 * X[:, 0]), 0.1
    Y = (signal + noise * rng.normal(size=4000))[:, None]
    weights = np.ones(4000)
    # The nearest row's error is about the noise twice (the signal varies
    # little over the spacing), over the targets' variance.
    expected = 2 * noise**2 / Y.var()
    assert neighbour_score(X, Y, weights) == pytest.approx(expected, rel=0.2)
    # An exact copy of every row is its nearest: no error at all.
    copies = neighbour_score(
        np.repeat(X, 2, axis=0), np.repeat(Y, 2, axis=0), np.ones(8000)
    )
    assert copies == 0.0
    # Rows of no weight are left out.
    weights[::2] = 0.0
    assert neighbour_score(X, Y, weights) == pytest.approx(expected, rel=0.2)


def test_search_scale_never_scores_above_its_ceiling():
    # A score that keeps falling with the scale, as past the ceiling of
    # uniform weights a flat model's score may, by noise.
    best, tried = search_scale(lambda s, _: 1.0 / s, 2.0, ceiling=5.0)
    assert max(tried) <= 5.0 and best == pytest.approx(4.0 * 2**0.25)


def test_the_ceiling_of_uniform_weights_follows_features_and_spread():
    uniform_range = np.full(2, 2 * np.sqrt(3))
    ceiling = scale_ceiling(1000, "uniform", uniform_range)
    assert ceiling == pytest.approx(0.85 * np.sqrt(1000))
    assert scale_ceiling(4000, "uniform", uniform_range) == pytest.approx(2 * ceiling)
    # Inputs spread wider in standard deviations (clusters and outliers).
    assert scale_ceiling(1000, "uniform", 2 * uniform_range) == pytest.approx(
        ceiling / 2
    )
    assert scale_ceiling(1000, "normal", uniform_range) is None


def _plan(n_samples, n_components=2000, n_features=2):
    return plan_search(
        n_samples,
        n_components,
        n_features,
        "uniform",
        total_weight=float(n_samples),
        standardised_range=np.full(n_features, 2 * np.sqrt(3)),
        cv_max_rows=1000,
    )


def test_small_data_is_searched_with_as_many_features_as_rows():
    plan = _plan(499)
    # The features halve down to the rows' number (here 2000 -> 1000 -> 500).
    assert plan.n_samples == 499 and plan.n_components == 500
    assert plan.rescale == 1.0 and not plan.is_whole(499, 2000)
    assert _plan(100).n_samples == 100
    # Above the floor of 500 rows the share is at most the floor: 999 rows
    # are searched as 1000 are, not whole for want of a halving.
    for n_samples in (600, 999, 1000):
        plan = _plan(n_samples)
        assert (plan.n_samples, plan.n_components) == (500, 500)
        assert plan.rescale == pytest.approx((n_samples / 500) ** 0.5)
    # After a halving, as many features as rows, shrinking together in
    # quarter octaves (not to the floor at once: 1,999 rows searched on 500
    # lost 0.02 R² on friedman3), not fewer features alone: a DEM sample
    # searched on 999 rows of 500 features chose a scale past the cliff of
    # uniform weights for 1,999 rows of 2,000.
    plan = _plan(1999)
    assert 500 < plan.n_samples == plan.n_components < 999
    assert plan.rescale == pytest.approx((1999 / plan.n_samples) ** 0.5)


def test_in_1d_the_searched_scale_grows_as_the_square_root():
    # The best scales of smooth 1-d signals did not grow with the rows, a
    # random walk's as about their square root (bench_series.py).
    plan = _plan(5000, n_features=1)
    assert plan.rescale == pytest.approx(
        (2000 / min(plan.n_samples, plan.n_components)) ** 0.5
    )
    assert plan.rescale > 1


def test_auto_scale_finds_the_finer_sine_of_a_1d_series():
    # sin(x) + 0.3 sin(5x): the walk stopped on the plateau below the scale
    # that reaches the second sine (test RMSE 0.22 against 0.022 at the best
    # fixed scale, benchmarks/bench_series.py).
    rng = np.random.RandomState(0)
    x = rng.uniform(0, 100, 1000)
    y = np.sin(x) + 0.3 * np.sin(5 * x) + 0.05 * rng.normal(size=1000)
    x_test = np.linspace(0, 100, 3000)
    truth = np.sin(x_test) + 0.3 * np.sin(5 * x_test)
    model = RMRegressor(random_state=0).fit(x[:, None], y)
    rmse = np.sqrt(np.mean((model.predict(x_test[:, None]) - truth) ** 2))
    assert rmse < 0.06


def test_large_data_is_searched_on_a_share_scaled_back_up():
    plan = _plan(100_000)
    share = plan.n_samples / 100_000
    assert share < 1 and plan.n_components == round(share * 2000)
    assert plan.rescale == pytest.approx(share**-0.5)
    # The search starts at the rule's scale of the problem it scores, under
    # that problem's ceiling.
    assert plan.start == rule_scale(share * 100_000, 2, plan.n_components, "uniform")
    assert plan.start <= plan.ceiling < 0.9 * np.sqrt(plan.n_components)


@pytest.mark.parametrize("window", [0, 1])
def test_auto_scale_is_not_fooled_by_a_window_of_the_dem(window):
    # Two windows of the jacksboro DEM where the search, scoring a quarter
    # of the rows and features from the full problem's starting scale,
    # walked past the ceiling: 62.6 and 88.5, test RMSE 139 m and 90 m
    # against 7.8 m and 9.5 m at about 22.
    pytest.importorskip("matplotlib")
    from sklearn.model_selection import train_test_split

    from rmr_sklearn.datasets import load_jacksboro_dem

    dem = load_jacksboro_dem()
    X, _, y, _ = train_test_split(dem.data, dem.target, test_size=0.3, random_state=0)
    low, high, seed = [
        ((-1248, -1321), (6238, 6607), 0),
        ((3743, 25106), (11229, 33035), 36),
    ][window]
    inside = np.all((X >= low) & (X <= high), axis=1)
    model = RMRegressor(n_components=1000, random_state=seed)
    model.fit(X[inside], y[inside])
    assert model.weight_scale_ < 0.9 * np.sqrt(1000)
    assert model.alpha_ < 1e3


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 5])
def test_auto_scale_of_a_sparse_dem_sample_with_as_many_features_as_rows(seed):
    # 1,999 rows of the DEM with M = 2000: a search on 999 rows of 500
    # features chose 0.71 M**(1/2), past the cliff where rows are as many
    # as features (test R² 0.53 and 0.55 against 0.88 at 0.5 M**(1/2)).
    pytest.importorskip("matplotlib")
    from sklearn.model_selection import train_test_split

    from rmr_sklearn.datasets import load_jacksboro_dem

    dem = load_jacksboro_dem()
    rows = np.random.RandomState(seed).choice(len(dem.target), 2856, replace=False)
    X, X_test, y, y_test = train_test_split(
        dem.data[rows], dem.target[rows], test_size=0.3, random_state=0
    )
    auto = RMRegressor(n_components=2000, random_state=0).fit(X, y)
    auto = auto.score(X_test, y_test)
    fixed = [
        RMRegressor(n_components=2000, random_state=0, weight_scale=scale)
        .fit(X, y)
        .score(X_test, y_test)
        for scale in (16.0, 22.0)
    ]
    assert auto > max(fixed) - 0.03


def test_search_scale_tries_the_half_step_under_its_ceiling():
    # The best scale lies between the grid's last point and the ceiling.
    best, tried = search_scale(lambda s, _: abs(np.log(s / 4.6)), 2.0, ceiling=5.0)
    assert best == pytest.approx(2.0 * 2**1.25) and max(tried) <= 5.0
    # Not when the best is well below the ceiling.
    best, tried = search_scale(lambda s, _: abs(np.log(s / 1.5)), 2.0, ceiling=50.0)
    assert best == pytest.approx(np.sqrt(2.0)) and len(tried) == 4


@pytest.mark.parametrize(
    "score, start, ceiling",
    [
        (lambda s, _: (np.log2(s) - 3.0) ** 2 + 1.0, 0.1, None),
        (lambda s, _: (np.log2(s) - 3.0) ** 2 + 1.0, 64.0, None),
        (lambda s, _: 1.0, 3.0, None),
        (lambda s, _: 1.0 / s, 2.0, 5.0),
        (lambda s, _: abs(np.log(s / 4.6)), 2.0, 5.0),
    ],
)
@pytest.mark.parametrize("n_threads", [2, 3])
def test_search_scale_on_threads_walks_as_one_thread(score, start, ceiling, n_threads):
    one, tried_one = search_scale(score, start, ceiling)
    many, tried_many = search_scale(score, start, ceiling, n_threads=n_threads)
    assert many == one
    # It scores what one thread scores, and at most a few scales ahead.
    assert set(tried_one) <= set(tried_many)
    assert len(tried_many) <= len(tried_one) + 2 * (n_threads - 1)
    if ceiling is not None:
        assert max(tried_many) <= ceiling


def test_fit_chooses_the_same_on_one_and_two_threads():
    from threadpoolctl import threadpool_limits

    rng = np.random.RandomState(0)
    X = rng.uniform(-3, 3, size=(700, 2))
    y = np.sin(X[:, 0]) * np.cos(X[:, 1]) + 0.1 * rng.normal(size=700)
    with threadpool_limits(limits=2, user_api="blas"):
        two = RMRegressor(n_components=600, random_state=0).fit(X, y)
    with threadpool_limits(limits=1, user_api="blas"):
        one = RMRegressor(n_components=600, random_state=0).fit(X, y)
    assert two.weight_scale_ == one.weight_scale_
    assert two.alpha_ == pytest.approx(one.alpha_, rel=1e-9)
    np.testing.assert_allclose(two.coef_, one.coef_, rtol=1e-7, atol=1e-9)
