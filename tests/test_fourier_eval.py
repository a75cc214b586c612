"""Tests of the Fourier backend's evaluation: points and grids."""

import sys

import numpy as np
import pytest

pytest.importorskip("finufft")

from rmr_sklearn import _fourier_eval  # noqa: E402
from rmr_sklearn._fourier_eval import fourier_grid, fourier_predict  # noqa: E402
from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of  # noqa: E402


def mapping(X, n_components=30, activation="sin", **params):
    params = {"weight_scale": 4.0, "random_state": 0, **params}
    model = RandomMappingFeatures(n_components, activation=activation, **params)
    return feature_map_of(model.fit(X))


def problem(n_features, n_samples=400, seed=0):
    """Rows far from the origin (UTM-like)."""
    rng = np.random.default_rng(seed)
    return 5e5 + rng.uniform(0, 1e3, size=(n_samples, n_features))


def coefficients(n_components, n_targets, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n_components, n_targets)), rng.normal(size=n_targets)


@pytest.mark.parametrize("n_features", [1, 2, 3])
@pytest.mark.parametrize("activation", ["sin", "cos"])
def test_predict_equals_direct_evaluation(n_features, activation, monkeypatch):
    X = problem(n_features)
    fmap = mapping(X, activation=activation)
    coef, intercept = coefficients(30, 2)
    X_new = 5e5 + np.random.default_rng(3).uniform(-200, 1200, (500, n_features))
    expected = fmap(X_new) @ coef + intercept
    got = fourier_predict(fmap, coef, intercept, X_new, n_threads=2)
    scale = np.abs(coef).sum()
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)
    monkeypatch.setattr(_fourier_eval, "_PREDICT_POINTS", 150)  # blocks of rows
    blocked = fourier_predict(fmap, coef[:, 0], float(intercept[0]), X_new)
    np.testing.assert_allclose(blocked[:, 0], expected[:, 0], atol=1e-12 * scale)


@pytest.mark.parametrize("activation", ["sin", "cos"])
def test_grid_equals_direct_evaluation_in_raster_order(activation, monkeypatch):
    X = problem(2)
    fmap = mapping(X, n_components=25, activation=activation)
    coef, intercept = coefficients(25, 2)
    xs = 5e5 + np.linspace(-100, 1100, 13)
    ys = 5e5 + np.linspace(0, 1000, 7)
    gx, gy = np.meshgrid(xs, ys)
    flat = fmap(np.column_stack([gx.ravel(), gy.ravel()])) @ coef + intercept
    expected = flat.T.reshape(2, len(ys), len(xs))
    np.testing.assert_allclose(
        fourier_grid(fmap, coef, intercept, xs, ys), expected, atol=1e-12
    )
    monkeypatch.setattr(_fourier_eval, "_GRID_BLOCK_BYTES", 2000)  # blocks of both axes
    np.testing.assert_allclose(
        fourier_grid(fmap, coef[:, 0], intercept[0], xs, ys)[0],
        expected[0],
        atol=1e-12,
    )


def test_grid_needs_two_features():
    X = problem(3)
    with pytest.raises(ValueError, match="2 features"):
        fourier_grid(mapping(X), np.ones(30), 0.0, [0.0], [0.0])


def test_missing_finufft_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "finufft", None)  # import finufft fails
    X = problem(2)
    with pytest.raises(ImportError, match="needs finufft"):
        fourier_predict(mapping(X), np.ones(30), 0.0, X)
