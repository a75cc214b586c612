"""Tests of the engine: one protocol for the backends, and the choice."""

import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from rmr_sklearn._engine import (
    DIRECT,
    NUFFT,
    grid_backend,
    predict_backend,
    stats_backend,
    sufficient_stats,
)
from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of


def mapping(X, n_components=30, activation="sin", **params):
    params = {"weight_scale": 4.0, "random_state": 0, **params}
    model = RandomMappingFeatures(n_components, activation=activation, **params)
    return feature_map_of(model.fit(X))


def test_stats_entry_point_returns_one_per_group():
    rng = np.random.RandomState(0)
    X, Y = rng.normal(size=(100, 2)), rng.normal(size=(100, 1))
    featurize = mapping(X, n_components=8)
    common = {"y_offset": np.zeros(1), "s_offset": np.zeros(8)}
    (total,) = sufficient_stats(featurize, X, Y, None, **common)
    parts = sufficient_stats(
        featurize, X, Y, None, np.arange(100) % 3, n_groups=3, **common
    )
    assert len(parts) == 3
    assert_allclose((parts[0] + parts[1] + parts[2]).gram, total.gram, rtol=1e-12)


def test_the_backends_compute_the_same_things():
    pytest.importorskip("finufft")
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 10, size=(300, 2))
    Y = np.column_stack([np.sin(X[:, 0]), X[:, 1]])
    fmap = mapping(X)
    refs = {"y_offset": Y.mean(axis=0), "s_offset": fmap(X[:1])[0]}
    (direct,) = DIRECT.stats(fmap, X, Y, None, **refs)
    (nufft,) = NUFFT.stats(fmap, X, Y, None, **refs)
    assert_allclose(nufft.gram, direct.gram, atol=1e-11 * np.abs(direct.gram).max())
    coef, intercept = rng.normal(size=(30, 2)), np.array([1.0, 2.0])
    assert_allclose(
        NUFFT.predict(fmap, coef, intercept, X),
        DIRECT.predict(fmap, coef, intercept, X),
        atol=1e-11,
    )
    xs, ys = np.linspace(0, 10, 7), np.linspace(0, 10, 5)
    assert_allclose(
        NUFFT.grid(fmap, coef, intercept, xs, ys),
        DIRECT.grid(fmap, coef, intercept, xs, ys),
        atol=1e-11,
    )
    assert grid_backend(fmap) is NUFFT
    assert grid_backend(mapping(X, activation="tanh")) is DIRECT


def test_backend_choice():
    pytest.importorskip("finufft")
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1e4, (1_000_000, 2))
    fmap = mapping(X[:1000], n_components=1000, weight_scale=16.0)
    assert stats_backend("auto", fmap, X) is NUFFT
    assert stats_backend("auto", fmap, X[:50]) is DIRECT  # tiny n: the M² frequencies
    assert stats_backend("auto", mapping(X[:1000], activation="tanh"), X) is DIRECT

    assert predict_backend("auto", fmap, X) is NUFFT
    assert predict_backend("auto", fmap, X[:50]) is DIRECT
    assert stats_backend("direct", fmap, X) is DIRECT


def test_nufft_named_for_a_mapping_it_cannot_compute_is_refused():
    X = np.random.default_rng(0).uniform(size=(50, 2))
    with pytest.raises(ValueError, match="algorithm='nufft' computes sin and cos"):
        stats_backend("nufft", mapping(X, activation="tanh"), X)


def test_without_finufft_auto_takes_direct(monkeypatch):
    monkeypatch.setitem(sys.modules, "finufft", None)  # import finufft fails
    X = np.random.default_rng(0).uniform(0, 1e4, (1_000_000, 2))
    fmap = mapping(X[:1000], n_components=1000, weight_scale=16.0)
    assert stats_backend("auto", fmap, X) is DIRECT
    assert predict_backend("auto", fmap, X) is DIRECT
