import numpy as np
import pytest
from scipy import linalg
from sklearn.linear_model import Ridge

from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of
from rmr_sklearn._solve import residual_sum_of_squares, ridge_path, solve_ridge
from rmr_sklearn._stats import accumulate_stats


def _summed(X, Y, featurize, **kwargs):
    """Statistics about the first row's features and the targets' mean."""
    return accumulate_stats(
        X,
        Y,
        featurize,
        y_offset=Y.mean(axis=0),
        s_offset=featurize(X[:1])[0],
        **kwargs,
    )


def _features(n_samples=200, n_components=30, seed=0):
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1, 1, size=(n_samples, 2))
    Y = np.column_stack([np.sin(3 * X[:, 0]) + X[:, 1], X[:, 0] * X[:, 1]]) + 50.0
    mapping = RandomMappingFeatures(n_components, weight_scale=2.0, random_state=0)
    return X, Y, feature_map_of(mapping.fit(X)), rng.uniform(0, 2, size=n_samples)


@pytest.fixture
def features():
    rng = np.random.RandomState(0)
    X = rng.uniform(-2, 2, size=(400, 2))
    Y = np.column_stack([np.sin(2 * X[:, 0]) * X[:, 1], np.cos(X[:, 1])]) + 50.0
    Y += 0.01 * rng.normal(size=Y.shape)
    mapping = RandomMappingFeatures(30, weight_scale=2, random_state=0).fit(X)
    S = mapping.transform(X)
    return S, Y, _summed(X, Y, feature_map_of(mapping))


@pytest.mark.parametrize("solver", ["auto", "cholesky", "svd", "pinv"])
@pytest.mark.parametrize("fit_intercept", [True, False])
def test_solvers_match_sklearn_ridge(features, solver, fit_intercept):
    S, Y, stats = features
    coef, intercept = solve_ridge(
        stats, 0.1, solver=solver, fit_intercept=fit_intercept
    )
    ridge = Ridge(alpha=0.1, fit_intercept=fit_intercept, solver="svd").fit(S, Y)
    np.testing.assert_allclose(coef, ridge.coef_.T, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(
        intercept, np.broadcast_to(ridge.intercept_, (2,)), rtol=1e-9, atol=1e-9
    )


def test_pinv_with_zero_alpha_is_least_squares(features):
    S, Y, stats = features
    coef, intercept = solve_ridge(stats, 0.0, solver="pinv")
    augmented = np.column_stack([S, np.ones(len(S))])
    expected = linalg.lstsq(augmented, Y)[0]
    np.testing.assert_allclose(coef, expected[:-1], rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(intercept, expected[-1], rtol=1e-8)


def test_singular_system_falls_back_to_minimum_norm_with_warning():
    # Two identical features make the Gram singular: with alpha=0 Cholesky
    # cannot solve it; the minimum-norm solution splits the weight evenly.
    rng = np.random.RandomState(0)
    X = rng.normal(size=(50, 1))
    y = 3 * X[:, 0]
    stats = _summed(X, y[:, None], lambda block: np.repeat(block, 2, axis=1))
    with pytest.warns(linalg.LinAlgWarning, match="minimum-norm"):
        coef, _ = solve_ridge(stats, 0.0, solver="cholesky")
    np.testing.assert_allclose(coef[:, 0], [1.5, 1.5], rtol=1e-8)
    # svd and pinv agree on it silently.
    for solver in ("svd", "pinv"):
        np.testing.assert_allclose(
            solve_ridge(stats, 0.0, solver=solver)[0][:, 0], [1.5, 1.5], rtol=1e-8
        )


def test_no_weight_in_the_null_space():
    rng = np.random.RandomState(1)
    X = rng.normal(size=(60, 1))
    y = 2 * X[:, 0] + 1
    stats = _summed(X, y[:, None], lambda b: np.repeat(b, 2, axis=1))
    # The centred Gram of duplicated columns has one null direction (1, -1);
    # neither solver puts weight there, with or without a penalty.
    for alpha in (0.0, 1.0):
        svd_coef = solve_ridge(stats, alpha, solver="svd")[0][:, 0]
        pinv_coef = solve_ridge(stats, alpha, solver="pinv")[0][:, 0]
        # Along (1, 1) the eigenvalue is 2v (v the centred sum of squares)
        # and the ridge shrinks the least-squares weight by 2v / (2v + alpha).
        v = np.sum((X - X.mean()) ** 2)
        np.testing.assert_allclose(svd_coef, 2 * v / (2 * v + alpha), rtol=1e-10)
        np.testing.assert_allclose(pinv_coef, svd_coef, rtol=1e-10)


@pytest.mark.parametrize("fit_intercept", [True, False])
def test_ridge_path_equals_solve_ridge_for_every_m_and_alpha(fit_intercept):
    X, Y, featurize, weights = _features()
    stats = _summed(X, Y, featurize, sample_weight=weights)
    alphas, ms = [10.0, 1e-3, 0.1], [5, 30, 17]
    seen = []
    for m, alpha, coef, intercept in ridge_path(
        stats, alphas, ms, fit_intercept=fit_intercept
    ):
        expected = solve_ridge(stats.leading(m), alpha, fit_intercept=fit_intercept)
        np.testing.assert_allclose(coef, expected[0], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(intercept, expected[1], rtol=1e-9)
        seen.append((m, alpha))
    assert seen == [(m, a) for a in alphas for m in sorted(ms)]


def test_ridge_path_falls_back_only_where_the_leading_block_is_singular():
    X, Y, featurize, _ = _features(n_samples=40, n_components=60)
    stats = _summed(X, Y, featurize)
    # 40 rows: up to ~39 centred features are independent, 50 and 60 are not.
    with pytest.warns(linalg.LinAlgWarning, match="2 of the 3 ridge systems"):
        path = list(ridge_path(stats, [0.0], [10, 50, 60]))
    for m, alpha, coef, _ in path:
        with pytest.warns(linalg.LinAlgWarning) if m > 40 else np.errstate():
            expected = solve_ridge(stats.leading(m), alpha)
        np.testing.assert_allclose(coef, expected[0], rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("fit_intercept", [True, False])
def test_posterior_is_the_bayesian_reading_of_ridge(features, fit_intercept):
    from rmr_sklearn._solve import RidgePosterior

    S, Y, stats = features
    alpha = 0.5
    coef, intercept = solve_ridge(stats, alpha, fit_intercept=fit_intercept)
    posterior = RidgePosterior(stats, coef, intercept, alpha, fit_intercept)
    mean = S.mean(axis=0) if fit_intercept else np.zeros(S.shape[1])
    centred = S - mean
    precision = centred.T @ centred + alpha * np.eye(S.shape[1])
    covariance = np.linalg.inv(precision)
    dof = np.trace(centred.T @ centred @ covariance) + fit_intercept
    residual = Y - (S @ coef + intercept)
    noise = np.sum(residual**2, axis=0) / (len(S) - dof)
    np.testing.assert_allclose(posterior.noise_variance, noise, rtol=1e-8)
    new = S[:7] + 0.1
    leverage = np.einsum("ij,jk,ik->i", new - mean, covariance, new - mean)
    expected = (1 + leverage + (1 / len(S) if fit_intercept else 0))[:, None] * noise
    np.testing.assert_allclose(posterior.variance(new), expected, rtol=1e-8)


def test_posterior_of_a_singular_system(features):
    from rmr_sklearn._solve import RidgePosterior

    # 10 rows of 30 features without a penalty: a singular system, whose
    # null directions get no variance (as the minimum-norm solve gives them
    # no weight).
    S, Y, _ = features
    stats = _summed(S[:10], Y[:10], lambda block: block)
    with pytest.warns(linalg.LinAlgWarning):
        coef, intercept = solve_ridge(stats, 0.0)
    posterior = RidgePosterior(stats, coef, intercept, 0.0, True)
    assert np.isfinite(posterior.variance(S[:3])).all()


@pytest.mark.parametrize("fit_intercept", [True, False])
@pytest.mark.parametrize("weighted", [False, True])
def test_solved_posterior_is_the_solve_and_its_posterior(
    features, fit_intercept, weighted
):
    from rmr_sklearn._solve import RidgePosterior

    S, _, stats = features
    weights = np.linspace(0.5, 20.0, S.shape[1]) if weighted else None
    coef, intercept, posterior = RidgePosterior.solved(
        stats, 0.3, fit_intercept, weights
    )
    expected = solve_ridge(
        stats, 0.3, fit_intercept=fit_intercept, penalty_weights=weights
    )
    np.testing.assert_allclose(coef, expected[0], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(intercept, expected[1], rtol=1e-10)
    separate = RidgePosterior(stats, *expected, 0.3, fit_intercept, weights)
    np.testing.assert_allclose(posterior.noise_variance, separate.noise_variance)
    np.testing.assert_allclose(posterior.variance(S[:9]), separate.variance(S[:9]))
    # A singular system: the minimum-norm solution, as solve_ridge's fallback.
    few = _summed(S[:10], S[:10, :2], lambda block: block)
    coef, intercept, _ = RidgePosterior.solved(few, 0.0, True)
    with pytest.warns(linalg.LinAlgWarning):
        expected = solve_ridge(few, 0.0)
    np.testing.assert_allclose(coef, expected[0], rtol=1e-6, atol=1e-8)


def test_per_feature_penalties_are_the_weighted_ridge(features):
    S, Y, stats = features
    weights = np.linspace(0.5, 20.0, S.shape[1])
    coef, intercept = solve_ridge(stats, 0.3, penalty_weights=weights)
    centred = S - S.mean(axis=0)
    expected = np.linalg.solve(
        centred.T @ centred + 0.3 * np.diag(weights), centred.T @ (Y - Y.mean(axis=0))
    )
    np.testing.assert_allclose(coef, expected, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(intercept, Y.mean(axis=0) - S.mean(axis=0) @ expected)
    for solver in ("svd", "pinv"):
        np.testing.assert_allclose(
            solve_ridge(stats, 0.3, solver=solver, penalty_weights=weights)[0],
            expected,
            rtol=1e-7,
            atol=1e-9,
        )
    for m, alpha, path_coef, _ in ridge_path(
        stats, [0.3], [10, 30], penalty_weights=weights
    ):
        reference = solve_ridge(stats.leading(m), alpha, penalty_weights=weights[:m])
        np.testing.assert_allclose(path_coef, reference[0], rtol=1e-8, atol=1e-10)


def test_residual_sum_of_squares_equals_the_materialised_error():
    X, Y, featurize, weights = _features()
    stats = accumulate_stats(
        X,
        Y,
        featurize,
        sample_weight=weights,
        y_offset=np.array([49.0, 51.0]),
        s_offset=featurize(X[:1])[0],
    )
    rng = np.random.RandomState(2)
    coef, intercept = rng.normal(size=(12, 2)), np.array([50.5, 49.5])
    residual = Y - (featurize(X)[:, :12] @ coef + intercept)
    expected = weights @ residual**2
    np.testing.assert_allclose(
        residual_sum_of_squares(stats, coef, intercept), expected
    )
    # Several models at once, stacked along the middle axis.
    stacked = np.stack([coef, 2 * coef], axis=1)
    both = residual_sum_of_squares(stats, stacked, np.stack([intercept, intercept]))
    np.testing.assert_allclose(both[0], expected)
