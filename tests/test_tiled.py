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


def test_each_tile_fits_its_points_weighted_by_its_blending_weight(survey, tiled):
    # A tile's model is the ridge of its support's points, each weighted by
    # the tile's blending weight there (its penalty the tile's own).
    X, y = survey
    for index, tile in zip(tiled.tiling_.indices(), tiled.tiles_, strict=True):
        blend = tiled.tiling_.weights_of(index, X)
        rows = blend > 0
        assert 0 < blend[rows].min() < 1 and blend[rows].max() == 1
        reference = RMRegressor(
            n_components=150, alpha=tile.alpha_, random_state=0
        ).fit_mapped(tile.mapping_, X=X[rows], y=y[rows], sample_weight=blend[rows])
        assert tile.stats_.sum_w == pytest.approx(blend.sum(), rel=1e-12)
        scale = np.abs(reference.coef_).max()
        np.testing.assert_allclose(tile.coef_, reference.coef_, atol=1e-8 * scale)
        assert tile.intercept_ == pytest.approx(reference.intercept_, abs=1e-8)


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


def test_rows_of_zero_weight_are_absent_rows(survey):
    # Tiles, their automatic choices, the domain and the calibration are
    # those of the data without them: the zero-weight third is a hole.
    X, y = survey
    weight = np.where(X[:, 0] < 4, 0.0, 1.0)
    kept = weight > 0
    tile = RMRegressor(n_components=150)
    weighted = TiledRMR(tile, random_state=0).fit(X, y, sample_weight=weight)
    absent = TiledRMR(tile, random_state=0).fit(X[kept], y[kept])
    assert weighted.tiling_.shape == absent.tiling_.shape
    for edges, expected in zip(
        weighted.tiling_.edges, absent.tiling_.edges, strict=True
    ):
        np.testing.assert_array_equal(edges, expected)
    np.testing.assert_array_equal(weighted.domain_, absent.domain_)
    weighted.calibrate(X, y, sample_weight=weight)
    absent.calibrate(X[kept], y[kept])
    at = np.array([[2.0, 6.0], [8.0, 6.0]])
    # The first point lies in the zero-weight third: outside both domains.
    with pytest.warns(UserWarning, match="1 of the 2 points to predict at lie outside"):
        predicted = weighted.predict(at, return_std=True)
    with pytest.warns(UserWarning, match="1 of the 2 points to predict at lie outside"):
        expected = absent.predict(at, return_std=True)
    for left, right in zip(predicted, expected, strict=True):
        np.testing.assert_allclose(left, right, rtol=1e-12)


@pytest.mark.parametrize("flat", ["line", "third column"])
def test_a_column_the_rows_do_not_vary_in_is_tiled_once(flat):
    # Its tiles' supports get the width of a unit-variance column, as one
    # model standardises it; the tiles' bounds would be empty else.
    rng = np.random.RandomState(0)
    if flat == "line":
        x = rng.uniform(0, 12, 3000)
        X, y = np.column_stack([x, np.full(3000, 42.0)]), np.sin(x)
    else:
        X = np.column_stack([rng.uniform(0, 12, (3000, 2)), np.zeros(3000)])
        y = _surface(X)
    tile = RMRegressor(n_components=150)
    model = TiledRMR(tile, tile_size=4.0, random_state=0).fit(X, y)
    assert model.tiling_.shape[-1] == 1 and model.n_tiles_ > 1
    np.testing.assert_array_equal(model.domain_[-1], X[0, -1])
    assert np.sqrt(np.mean((model.predict(X) - y) ** 2)) < 0.05


def test_float32_rows_give_float32_predictions_and_std(survey):
    X, y = survey
    X32 = X.astype(np.float32)
    tile = RMRegressor(n_components=100)
    model = TiledRMR(tile, tile_size=6.0, random_state=0).fit(X32, y)
    mean, std = model.predict(X32[:5], return_std=True)
    assert mean.dtype == std.dtype == np.float32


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


# -- partial_fit --------------------------------------------------------------

BOUNDS = [[0.0, 12.0], [0.0, 12.0]]


def _fixed_tile(**params):
    """A tile model whose choices do not depend on the rows: partial_fit
    over batches then equals fit on all of them."""
    return RMRegressor(
        n_components=100,
        weight_scale=5.0,
        alpha=1e-3,
        input_bounds=BOUNDS,
        random_state=0,
        **params,
    )


def _assert_same_tiles(left, right, rtol=1e-9):
    for a, b in zip(left.tiling_.edges, right.tiling_.edges, strict=True):
        np.testing.assert_array_equal(a, b)
    for a, b in zip(left.tiles_, right.tiles_, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            scale = np.abs(a.coef_).max()
            np.testing.assert_allclose(a.coef_, b.coef_, rtol=0, atol=rtol * scale)
            np.testing.assert_allclose(a.intercept_, b.intercept_, atol=rtol * scale)


@pytest.mark.parametrize("multi_output", [False, True])
@pytest.mark.parametrize("weighted", [False, True])
def test_partial_fit_batches_equal_one_fit(survey, multi_output, weighted):
    X, y = survey
    Y = np.column_stack([y, X[:, 0]]) if multi_output else y
    weights = np.random.RandomState(3).uniform(0.5, 2.0, len(y)) if weighted else None
    whole = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    whole.fit(X, Y, sample_weight=weights)
    stream = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    # Batches of ~1,000 rows bring each tile fewer rows than its 100
    # features need (300): tiles are built again from their kept rows until
    # full, then continue from their statistics.
    for rows in np.array_split(np.arange(len(y)), 6):
        stream.partial_fit(X[rows], Y[rows], None if weights is None else weights[rows])
    assert stream.n_tiles_ == whole.n_tiles_ == 9
    _assert_same_tiles(whole, stream)
    np.testing.assert_allclose(stream.predict(X), whole.predict(X), atol=1e-9)


def test_a_stream_in_strips_with_input_bounds_equals_one_fit(survey):
    # Batches in strips of x: the first covers a sixth of the box. The tiles
    # and the hole fill's raster are laid over input_bounds from the first
    # batch, so the blend, fill included, is one fit's (the fill's raster,
    # relaid over each merged box, moved predictions by 1e-2 of a range of 4).
    X, y = survey
    whole = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0).fit(X, y)
    stream = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    for rows in np.array_split(np.argsort(X[:, 0]), 6):
        stream.partial_fit(X[rows], y[rows])
    assert stream.hole_fill_ is not None
    np.testing.assert_array_equal(stream.hole_fill_.values, whole.hole_fill_.values)
    grid = np.linspace(0, 12, 40)
    np.testing.assert_allclose(
        stream.predict_grid(grid, grid), whole.predict_grid(grid, grid), atol=1e-9
    )


def test_partial_fit_after_fit_continues_it(survey):
    X, y = survey
    whole = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0).fit(X, y)
    continued = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    continued.fit(X[:3000], y[:3000]).partial_fit(X[3000:], y[3000:])
    _assert_same_tiles(whole, continued)


def test_partial_fit_on_threads_equals_one_thread(survey):
    X, y = survey
    models = []
    for n_jobs in (1, 2):
        model = TiledRMR(_fixed_tile(), tile_size=4.0, n_jobs=n_jobs, random_state=0)
        for rows in np.array_split(np.arange(len(y)), 3):
            model.partial_fit(X[rows], y[rows])
        models.append(model)
    _assert_same_tiles(*models, rtol=1e-11)


def test_partial_fit_with_auto_choices_is_close_to_fit(survey):
    X, y = survey
    tile = RMRegressor(n_components=150, random_state=0)
    whole = TiledRMR(tile, tile_size=4.0, random_state=0).fit(X, y)
    stream = TiledRMR(tile, tile_size=4.0, random_state=0)
    for rows in np.array_split(np.random.RandomState(1).permutation(len(y)), 3):
        stream.partial_fit(X[rows], y[rows])
    assert stream.tiling_.shape == whole.tiling_.shape
    # The first batch fills every tile (2,000 rows a tile's 450 need): the
    # weight scale is the one searched on it, fixed for the later batches.
    assert len({model.weight_scale_ for model in stream.tiles_}) == 1
    X_test = np.random.RandomState(2).uniform(0.5, 11.5, size=(2000, 2))
    y_test = _surface(X_test)
    error = np.sqrt(np.mean((stream.predict(X_test) - y_test) ** 2))
    fit_error = np.sqrt(np.mean((whole.predict(X_test) - y_test) ** 2))
    assert error < 1.3 * fit_error + 0.01


def test_tiles_empty_in_the_first_batch_get_their_model_later(survey):
    X, y = survey
    left = X[:, 0] < 4
    stream = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    stream.partial_fit(X[left], y[left])
    # input_bounds fixed the tiling over the whole survey; the tiles right of
    # x = 4 have no rows yet, and predict with the coarse model.
    assert stream.tiling_.shape == (3, 3)
    assert stream.coarse_ is not None and None in stream.tiles_
    stream.partial_fit(X[~left], y[~left])
    assert stream.coarse_ is None and stream.n_tiles_ == 9
    whole = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0).fit(X, y)
    _assert_same_tiles(whole, stream)


# Before the far batch, its rows lie outside the training domain.
@pytest.mark.filterwarnings("ignore:.*outside the training domain")
def test_rows_outside_the_first_batch_box_go_to_the_edge_tiles(survey):
    X, y = survey
    tile = RMRegressor(n_components=100, weight_scale=5.0, alpha=1e-3, random_state=0)
    first = X[:, 0] < 8
    stream = TiledRMR(tile, tile_size=4.0, random_state=0)
    stream.partial_fit(X[first], y[first])
    assert stream.tiling_.shape == (2, 3)
    far = ~first
    before = np.sqrt(np.mean((stream.predict(X[far]) - y[far]) ** 2))
    with pytest.warns(UserWarning, match="outside the tiles"):
        stream.partial_fit(X[far], y[far])
    # No row is lost: the edge tiles (which reach to infinity) fitted them.
    after = np.sqrt(np.mean((stream.predict(X[far]) - y[far]) ** 2))
    assert after < 0.5 * before
    np.testing.assert_array_equal(
        stream.domain_, [[X[:, 0].min(), X[:, 0].max()], [X[:, 1].min(), X[:, 1].max()]]
    )


def test_fit_with_input_bounds_tiles_them(survey):
    X, y = survey
    inner = (X > 1).all(axis=1) & (X < 11).all(axis=1)
    model = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    model.fit(X[inner], y[inner])
    assert [edges[[0, -1]].tolist() for edges in model.tiling_.edges] == BOUNDS


def test_partial_fit_errors(survey, tiled):
    X, y = survey
    compact = pickle.loads(pickle.dumps(tiled)).compact()
    with pytest.raises(ValueError, match="compacted.*partial_fit before compact"):
        compact.partial_fit(X[:100], y[:100])
    # The std's error names the tiled model, not its tiles' RMRegressor.
    with pytest.raises(ValueError, match="This TiledRMR was made compact"):
        compact.predict(X[:10], return_std=True)
    with pytest.raises(ValueError, match="This TiledRMR was made compact"):
        compact.predict_grid(np.arange(3.0), np.arange(2.0), return_std=True)
    model = pickle.loads(pickle.dumps(tiled))
    with pytest.raises(ValueError, match="1-d y but partial_fit got y of 2"):
        model.partial_fit(X[:100], np.column_stack([y[:100], y[:100]]))
    with pytest.raises(ValueError, match="features"):
        model.partial_fit(X[:100, :1], y[:100])
    # Nothing fitted was lost.
    np.testing.assert_array_equal(model.predict(X[:10]), tiled.predict(X[:10]))


def _gentle(X):
    return 0.3 * X[:, 0] + np.sin(X[:, 1] / 3.0)


@pytest.fixture(scope="module")
def holed_survey():
    rng = np.random.RandomState(5)
    X = rng.uniform(0, 12, size=(8000, 2))
    hole = np.all(np.abs(X - [6.0, 6.0]) < 1.5, axis=1)
    return X[~hole], _gentle(X[~hole]) + 0.01 * rng.normal(size=(~hole).sum()), X[hole]


def test_the_hole_fill_carries_the_surface_across_a_hole(holed_survey):
    X, y, inside = holed_survey
    tile = RMRegressor(n_components=150, random_state=0)
    filled = TiledRMR(tile, tile_size=6.0, random_state=0).fit(X, y)
    bare = TiledRMR(tile, tile_size=6.0, hole_fill=None, random_state=0).fit(X, y)
    assert bare.hole_fill_ is None and filled.hole_fill_ is not None

    def rmse(model, points):
        return np.sqrt(np.mean((model.predict(points) - _gentle(points)) ** 2))

    assert rmse(filled, inside) < 0.3 * rmse(bare, inside)
    # At the data the tiles alone predict.
    np.testing.assert_array_equal(filled.predict(X[:500]), bare.predict(X[:500]))
    # On a grid across the hole, as at its points.
    xs, ys = np.linspace(3, 9, 13), np.linspace(4, 8, 9)
    points = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    np.testing.assert_allclose(
        filled.predict_grid(xs, ys).ravel(), filled.predict(points), atol=1e-9
    )
    # A compact or pickled model keeps its fill.
    restored = pickle.loads(pickle.dumps(filled)).compact()
    np.testing.assert_array_equal(restored.predict(inside), filled.predict(inside))


def test_partial_fit_adds_to_the_hole_fill(holed_survey):
    # Batches over the same box (the first holds its corners) sum the same
    # cells: the fill equals fit's.
    X, y, inside = holed_survey
    corners = [f(X[:, k]) for k in (0, 1) for f in (np.argmin, np.argmax)]
    order = np.concatenate([corners, np.setdiff1d(np.arange(len(X)), corners)])
    whole = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0).fit(X, y)
    stream = TiledRMR(_fixed_tile(), tile_size=4.0, random_state=0)
    for rows in np.array_split(order, 4):
        stream.partial_fit(X[rows], y[rows])
    np.testing.assert_allclose(
        stream.hole_fill_.values, whole.hole_fill_.values, rtol=1e-6
    )
    np.testing.assert_allclose(stream.predict(inside), whole.predict(inside), atol=1e-9)
