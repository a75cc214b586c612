"""Tests of the tiled model."""

import pickle

import numpy as np
import pytest

from rmr_sklearn import RMRegressor, TiledRMR


def _surface(X):
    return np.sin(2.5 * X[:, 0]) * np.cos(2.0 * X[:, 1]) + 0.05 * X[:, 0]


@pytest.fixture(scope="module")
def survey():
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 12, size=(6000, 2))
    return X, _surface(X) + 0.01 * rng.normal(size=6000)


@pytest.fixture(scope="module")
def tiled(survey):
    X, y = survey
    tile = RMRegressor(n_components=150, random_state=0)
    return TiledRMR(tile, tile_size=4.0, random_state=0).fit(X, y)


def test_tiles_cover_the_box_and_each_has_its_model(tiled):
    assert tiled.tiling_.shape == (3, 3)
    assert tiled.n_tiles_ == 9 and tiled.coarse_ is None
    assert tiled.n_coefficients_ == 9 * 150
    # The tiles share the weight scale searched on the fullest ones.
    assert len({model.weight_scale_ for model in tiled.tiles_}) == 1


def test_tiled_model_beats_one_model_of_as_many_coefficients(survey, tiled):
    X, y = survey
    rng = np.random.RandomState(1)
    X_test = rng.uniform(0.5, 11.5, size=(3000, 2))
    y_test = _surface(X_test)
    single = RMRegressor(n_components=150, random_state=0).fit(X, y)
    tiled_error = np.sqrt(np.mean((tiled.predict(X_test) - y_test) ** 2))
    single_error = np.sqrt(np.mean((single.predict(X_test) - y_test) ** 2))
    assert tiled_error < 0.5 * single_error


def test_blend_has_no_seam_across_tile_edges(tiled):
    # Along a line across the cut at x = 4, the prediction changes as
    # smoothly as the surface does: no step where the tiles hand over.
    x = np.linspace(3.0, 5.0, 2001)
    line = np.column_stack([x, np.full_like(x, 6.1)])
    steps = np.abs(np.diff(tiled.predict(line)))
    truth_steps = np.abs(np.diff(_surface(line)))
    assert steps.max() < 3 * truth_steps.max()


def test_predict_grid_equals_predict_at_the_grid_points(tiled):
    xs, ys = np.linspace(0, 12, 37), np.linspace(0, 12, 23)
    grid = tiled.predict_grid(xs, ys)
    xx, yy = np.meshgrid(xs, ys)
    points = tiled.predict(np.column_stack([xx.ravel(), yy.ravel()]))
    np.testing.assert_allclose(grid, points.reshape(grid.shape), atol=1e-10)
    values, std = tiled.predict_grid(xs, ys, return_std=True)
    _, point_std = tiled.predict(
        np.column_stack([xx.ravel(), yy.ravel()]), return_std=True
    )
    np.testing.assert_allclose(std, point_std.reshape(std.shape), rtol=1e-8)


def test_sparse_tiles_use_the_coarse_model(survey):
    X, y = survey
    # Few rows on the right third: those tiles fall back to the coarse model.
    keep = (X[:, 0] < 8) | (np.arange(len(X)) % 200 == 0)
    tile = RMRegressor(n_components=150, random_state=0)
    model = TiledRMR(tile, tile_size=4.0, random_state=0).fit(X[keep], y[keep])
    assert model.coarse_ is not None and None in model.tiles_
    X_test = np.column_stack([np.full(50, 10.0), np.linspace(0.5, 11.5, 50)])
    prediction = model.predict(X_test)
    assert np.all(np.abs(prediction) < 3 * np.abs(y).max())


def test_auto_tiles_hold_one_coefficient_per_three_points(survey):
    X, y = survey
    model = TiledRMR(RMRegressor(n_components=200), random_state=0).fit(X, y)
    assert model.n_tiles_ > 1
    assert model.n_coefficients_ <= len(y) / 3


def test_multi_output_weights_and_compact(survey, tiled):
    X, y = survey
    Y = np.column_stack([y, 2 * y])
    tile = RMRegressor(n_components=100, random_state=0)
    both = TiledRMR(tile, tile_size=6.0, random_state=0).fit(X, Y)
    np.testing.assert_allclose(
        both.predict(X[:20])[:, 1], 2 * both.predict(X[:20])[:, 0], rtol=1e-6, atol=1e-6
    )
    # An integer weight is a repeated row.
    weights = np.ones(len(y))
    weights[:100] = 2
    weighted = TiledRMR(tile, tile_size=6.0, random_state=0).fit(X, y, weights)
    repeated = TiledRMR(tile, tile_size=6.0, random_state=0).fit(
        np.vstack([X, X[:100]]), np.concatenate([y, y[:100]])
    )
    np.testing.assert_allclose(
        weighted.predict(X[:50]), repeated.predict(X[:50]), rtol=1e-6, atol=1e-8
    )
    restored = pickle.loads(pickle.dumps(tiled))
    np.testing.assert_array_equal(restored.predict(X[:10]), tiled.predict(X[:10]))
    before = tiled.predict(X[:10])
    compacted = pickle.loads(pickle.dumps(tiled)).compact()
    assert not any(hasattr(model, "stats_") for model in compacted.tiles_)
    np.testing.assert_allclose(compacted.predict(X[:10]), before, rtol=1e-12)


def test_a_non_rmr_estimator_is_refused():
    from sklearn.linear_model import Ridge

    X = np.random.RandomState(0).uniform(size=(50, 2))
    with pytest.raises(TypeError, match="RMRegressor"):
        TiledRMR(Ridge()).fit(X, X[:, 0])


def test_a_tile_size_too_small_for_the_data_is_refused(survey):
    X, y = survey
    with pytest.raises(ValueError, match="larger tile_size"):
        TiledRMR(tile_size=0.01).fit(X, y)
