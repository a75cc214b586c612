"""Tests of the penalty's choice (alpha="auto")."""

import numpy as np
import pytest
from sklearn.linear_model import Ridge

from rmr_sklearn._choosing.penalty import (
    CV_MAX_ROWS,
    RELATIVE_ALPHAS,
    SAMPLED_MAX_ROWS,
    block_penalty_weights,
    choose_alpha,
    distinct_rows,
    gcv_scores,
    loo_scores,
    loo_walk,
    penalty_rows,
)
from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of
from rmr_sklearn._stats import accumulate_stats


@pytest.fixture
def features():
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(120, 2))
    Y = np.column_stack([np.sin(3 * X[:, 0]), X[:, 1] ** 2]) + 10
    Y += 0.1 * rng.normal(size=Y.shape)
    mapping = RandomMappingFeatures(40, weight_scale=2.0, random_state=0).fit(X)
    featurize = feature_map_of(mapping)
    return X, Y, featurize(X), rng.uniform(0.5, 2.0, size=120), featurize


def _stats(X, Y, featurize, weights):
    return accumulate_stats(
        X,
        Y,
        featurize,
        sample_weight=weights,
        y_offset=Y.mean(axis=0),
        s_offset=np.zeros(40),
    )


def test_gcv_scores_equal_the_definition(features):
    X, Y, S, weights, featurize = features
    alphas, scores = gcv_scores(
        _stats(X, Y, featurize, weights), np.array([1e-3, 1e-1, 10.0]), True
    )
    root = np.sqrt(weights)[:, None]
    n = weights.sum()
    for alpha, score in zip(alphas, scores, strict=True):
        ridge = Ridge(alpha=alpha).fit(S, Y, sample_weight=weights)
        rss = np.sum(weights[:, None] * (Y - ridge.predict(S)) ** 2, axis=0)
        totals = np.sum(
            weights[:, None] * (Y - np.average(Y, axis=0, weights=weights)) ** 2,
            axis=0,
        )
        centred = (S - np.average(S, axis=0, weights=weights)) * root
        hat = centred @ np.linalg.solve(
            centred.T @ centred + alpha * np.eye(40), centred.T
        )
        df = np.trace(hat) + 1
        assert score == pytest.approx(np.mean(rss / totals) / (1 - df / n) ** 2)


def test_gcv_refuses_penalties_that_fit_as_many_degrees_of_freedom_as_rows():
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(30, 2))
    Y = rng.normal(size=(30, 1))
    featurize = feature_map_of(
        RandomMappingFeatures(200, weight_scale=8.0, random_state=0).fit(X)
    )
    stats = accumulate_stats(
        X, Y, featurize, y_offset=np.zeros(1), s_offset=np.zeros(200)
    )
    alphas, scores = gcv_scores(stats, RELATIVE_ALPHAS, True)
    # With 200 features on 30 rows the small penalties interpolate: refused.
    assert np.isinf(scores[0]) and np.isfinite(scores[-1])
    alpha, _ = choose_alpha(stats, True)
    assert alpha in alphas[np.isfinite(scores)]


@pytest.mark.parametrize("fit_intercept", [True, False])
# 40 rows of 40 features: the dual; 100 rows: the primal.
@pytest.mark.parametrize("n_rows", [40, 100])
def test_loo_scores_equal_sklearn_ridge_leaving_each_row_out(
    features, fit_intercept, n_rows
):
    X, Y, S, weights, _ = features
    X, Y, S, weights = X[:n_rows], Y[:n_rows], S[:n_rows], weights[:n_rows]
    alphas, scores = loo_scores(
        S, Y, weights, np.array([1e-3, 1e-1, 1.0]), fit_intercept
    )
    y_ref = np.average(Y, axis=0, weights=weights) if fit_intercept else 0.0
    totals = np.sum(weights[:, None] * (Y - y_ref) ** 2, axis=0)
    for alpha, score in zip(alphas, scores, strict=True):
        sse = np.zeros(2)
        for i in range(n_rows):
            train = np.arange(n_rows) != i
            ridge = Ridge(alpha=alpha, fit_intercept=fit_intercept).fit(
                S[train], Y[train], sample_weight=weights[train]
            )
            sse += weights[i] * (Y[i] - ridge.predict(S[i : i + 1])[0]) ** 2
        assert score == pytest.approx(np.mean(sse / totals), rel=1e-7)


@pytest.mark.parametrize("n_rows", [30, 120])
@pytest.mark.parametrize("fit_intercept", [True, False])
def test_loo_walk_stops_at_the_grids_best_near_its_start(
    features, fit_intercept, n_rows
):
    # 30 weighted rows of 40 features, two targets: the walk factorises the
    # rows' kernel; 120 rows: the features' Gram. From near the best penalty
    # of every penalty's eigendecomposition it finds that one, and from
    # anywhere a penalty whose neighbours on the grid score higher, with the
    # same score.
    _, Y, S, weights, _ = features
    Y, S, weights = Y[:n_rows], S[:n_rows], weights[:n_rows]
    alphas, scores = loo_scores(S, Y, weights, RELATIVE_ALPHAS, fit_intercept)
    best = int(np.argmin(scores))
    for near in alphas[max(best - 2, 0) : best + 3] * 1.05:
        alpha, score = loo_walk(S, Y, weights, RELATIVE_ALPHAS, fit_intercept, near)
        assert alpha == pytest.approx(alphas[best], rel=1e-10)
        assert score == pytest.approx(scores[best], rel=1e-10)
    for near in np.append(alphas, [alphas[0] / 1e9, alphas[-1] * 1e9]):
        alpha, score = loo_walk(S, Y, weights, RELATIVE_ALPHAS, fit_intercept, near)
        i = int(np.argmin(np.abs(np.log(alphas / alpha))))
        assert alpha == pytest.approx(alphas[i], rel=1e-10)
        assert score == pytest.approx(scores[i], rel=1e-10)
        assert np.all(scores[max(i - 1, 0) : i + 2] >= score * (1 - 1e-10))


def test_choose_alpha_from_a_nearby_penalty_equals_the_whole_grid(features):
    X, Y, S, weights, featurize = features
    stats = _stats(X, Y, featurize, weights)
    for rows in ((S[:30], Y[:30], weights[:30]), (S, Y, weights)):
        whole = choose_alpha(stats, True, rows=rows)
        for near in (whole[0] / 3, whole[0] * 3):
            walked = choose_alpha(stats, True, rows=rows, near=near)
            assert walked == pytest.approx(whole, rel=1e-10)


def test_distinct_rows_make_weights_and_repeats_the_same_problem():
    rng = np.random.RandomState(0)
    X, Y = rng.normal(size=(50, 2)), rng.normal(size=(50, 1))
    weights = rng.randint(0, 4, size=50).astype(float)
    repeated = np.repeat(np.arange(50), weights.astype(int))
    merged = distinct_rows(X, Y, weights)
    from_repeats = distinct_rows(X[repeated], Y[repeated], np.ones(repeated.size))
    for a, b in zip(merged, from_repeats, strict=True):
        np.testing.assert_array_equal(a, b)
    assert merged[0].shape[0] == np.count_nonzero(weights)  # zero weights left


def test_penalty_rows_are_all_few_rows_a_sample_of_more_and_none_of_many():
    assert penalty_rows(CV_MAX_ROWS, 2000, seed=0) == slice(None)
    sample = penalty_rows(4000, 2000, seed=0)
    assert sample.size == CV_MAX_ROWS and np.all(np.diff(sample) > 0)
    np.testing.assert_array_equal(sample, penalty_rows(4000, 2000, seed=0))
    assert not np.array_equal(sample, penalty_rows(4000, 2000, seed=1))
    # Far more rows than features: GCV of the statistics costs little; and
    # a share of many rows would choose too strong a penalty.
    assert penalty_rows(10**6, 2000, seed=0) is None
    assert penalty_rows(SAMPLED_MAX_ROWS + 1, 2000, seed=0) is None


def test_a_walked_penalty_is_scored_on_fewer_rows_where_all_cost_more_than_the_fit():
    # 1,000 rows of 1,000 features: a walk on all of them costs 2.2 fits.
    sample = penalty_rows(CV_MAX_ROWS, 1000, seed=0, walked=True)
    assert sample.size == 500 and np.all(np.diff(sample) > 0)
    assert penalty_rows(CV_MAX_ROWS, 1000, seed=0) == slice(None)
    # Twice as many features: most rows (their kernel costs little beside
    # the fit's Gram matrix); few rows: all of them.
    assert 500 < penalty_rows(CV_MAX_ROWS, 2000, seed=0, walked=True).size < 1000
    assert penalty_rows(400, 1000, seed=0, walked=True) == slice(None)


def test_the_walk_sees_the_largest_eigenvalue_of_a_centred_kernel():
    # A centred kernel maps a vector of ones, and here its diagonal, to
    # exactly zero: a Lanczos start there broke down (ARPACK error -9).
    from rmr_sklearn._choosing.penalty import _largest_eigenvalue

    rng = np.random.RandomState(0)
    rows = rng.randint(-3, 4, size=(50, 200)).astype(float)
    A = np.vstack([rows, -rows])  # centred, exactly
    kernel = A @ A.T
    assert not (kernel @ np.ones(100)).any() and not (kernel @ np.diag(kernel)).any()
    assert _largest_eigenvalue(kernel) == pytest.approx(np.linalg.eigvalsh(kernel)[-1])
    assert _largest_eigenvalue(np.zeros((100, 100))) == 0.0


@pytest.mark.parametrize("n_rows", [100, 2000])
def test_identical_rows_get_a_penalty_above_the_centrings_rounding(n_rows):
    # Their centred features are rounding: penalties relative to its largest
    # eigenvalue (1e-25) left no definite system, and the minimum-norm
    # fallback's posterior std was 9.9 for targets of std 1. By LOO (few
    # rows) and GCV (the statistics of many).
    import warnings

    from rmr_sklearn import RMRegressor

    X = np.tile([[3.0, 4.0]], (n_rows, 1))
    y = np.random.RandomState(0).normal(size=n_rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model = RMRegressor(n_components=500, random_state=0).fit(X, y)
        mean, std = model.predict(X[:1], return_std=True)
    assert mean[0] == pytest.approx(y.mean())
    assert std[0] == pytest.approx(y.std(), rel=0.02)


def test_a_penalty_chosen_on_a_sample_of_rows_predicts_as_well_as_gcv():
    from rmr_sklearn import RMRegressor

    rng = np.random.RandomState(0)
    X = rng.uniform(-3, 3, size=(3000, 2))
    y = np.sin(X[:, 0]) * np.cos(X[:, 1]) + 0.1 * rng.normal(size=3000)
    X_test = rng.uniform(-3, 3, size=(2000, 2))
    y_test = np.sin(X_test[:, 0]) * np.cos(X_test[:, 1])
    auto = RMRegressor(n_components=500, weight_scale=3.0, random_state=0).fit(X, y)
    mapping = feature_map_of(auto.mapping_)
    stats = accumulate_stats(
        X, y[:, None], mapping, y_offset=np.array([y.mean()]), s_offset=np.zeros(500)
    )
    gcv_alpha, _ = choose_alpha(stats, True)
    errors = {}
    for alpha in (auto.alpha_, gcv_alpha):
        model = RMRegressor(n_components=500, weight_scale=3.0, alpha=alpha)
        errors[alpha] = np.mean(
            (model.set_params(random_state=0).fit(X, y).predict(X_test) - y_test) ** 2
        )
    assert errors[auto.alpha_] <= 1.05 * errors[gcv_alpha]


def test_block_penalty_weights_repeat_each_block_factor():
    np.testing.assert_array_equal(
        block_penalty_weights((2, 3), (1.0, 10.0)), [1, 1, 10, 10, 10]
    )
    assert block_penalty_weights(5, None) is None
    with pytest.raises(ValueError, match="one positive factor per block"):
        block_penalty_weights((2, 3), (1.0,))
