import pickle
import warnings

import numpy as np
import pytest

from rmr_sklearn import BaggedRMR, RMRegressor, RMRegressorCV, TiledRMR
from rmr_sklearn.datasets import make_terrain


@pytest.fixture(scope="module")
def holed():
    """A terrain with a square hole, its training rows and the hole's rows."""
    X, y = make_terrain(1500, extent=1000.0, random_state=0)
    hole = np.all((X >= 400) & (X < 600), axis=1)
    return X[~hole], y[~hole], X[hole], y[hole]


def small(**params):
    params = {"weight_scale": 6.0, "alpha": 1.0, **params}
    return RMRegressor(n_components=80, random_state=0, **params)


@pytest.fixture(scope="module")
def calibrated(holed):
    X, y, _, _ = holed
    return small().fit(X, y).calibrate(X, y)


def test_calibrated_std_sees_the_hole(holed, calibrated):
    _, _, X_hole, y_hole = holed
    pred, std = calibrated.predict(X_hole, return_std=True)
    rmse = np.sqrt(np.mean((y_hole - pred) ** 2))
    assert 0.5 <= np.mean(std) / rmse <= 2.0
    lower, upper = calibrated.predict_interval(X_hole, coverage=0.9)
    assert np.mean((y_hole >= lower) & (y_hole <= upper)) >= 0.8
    narrow = calibrated.predict_interval(X_hole, coverage=0.5)
    assert np.all(narrow[1] - narrow[0] < upper - lower)


def test_a_model_that_does_not_fill_is_measured_against_a_fill(holed, calibrated):
    # In the hole the std holds the predictions' departure from a fill of the
    # training rows: at least that, and no fill without a coverage raster.
    _, _, X_hole, _ = holed
    calibration = calibrated._uncertainty_calibration()
    assert calibration.reference_fill is not None
    pred, std = calibrated.predict(X_hole, return_std=True)
    departure = calibration.departure(X_hole, pred[:, None])[:, 0]
    assert np.all(std >= np.abs(departure) - 1e-9)
    assert np.mean(np.abs(departure)) > 0
    rng = np.random.RandomState(0)
    X3 = rng.uniform(size=(600, 3))
    model = small().fit(X3, X3.sum(axis=1)).calibrate(X3, X3.sum(axis=1))
    assert model._uncertainty_calibration().reference_fill is None


def test_predict_interval_needs_calibration_and_a_coverage(holed, calibrated):
    X, y, X_hole, _ = holed
    with pytest.raises(ValueError, match="calibrate"):
        small().fit(X, y).predict_interval(X_hole)
    for coverage in (0.0, 1.0, 90, "0.9"):
        with pytest.raises(ValueError, match="strictly between 0 and 1"):
            calibrated.predict_interval(X_hole, coverage=coverage)


def test_grid_std_is_the_rows_std(calibrated):
    xs, ys = np.linspace(0, 1000, 30), np.linspace(0, 1000, 20)
    grid, grid_std = calibrated.predict_grid(xs, ys, return_std=True)
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    _, std = calibrated.predict(points, return_std=True)
    np.testing.assert_allclose(grid_std.ravel(), std, rtol=1e-6)


def test_large_grid_std_interpolates_the_posterior(calibrated):
    xs = ys = np.linspace(0, 1000, 150)
    _, grid_std = calibrated.predict_grid(xs, ys, return_std=True)
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    _, std = calibrated.predict(points, return_std=True)
    assert np.median(np.abs(grid_std.ravel() / std - 1)) < 0.05


def test_a_grid_finer_than_the_raster_interpolates_the_calibrated_std(calibrated):
    # Past 512 points an axis, all but the departure from the fill is
    # evaluated on 512 and interpolated: it follows the raster's fields.
    xs, ys = np.linspace(-20, 1020, 700), np.linspace(0, 1000, 530)
    _, grid_std = calibrated.predict_grid(xs, ys, return_std=True)
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    _, std = calibrated.predict(points, return_std=True)
    error = np.abs(grid_std.ravel() / std - 1)
    assert np.median(error) < 0.005 and np.quantile(error, 0.99) < 0.05


def test_a_new_fit_forgets_compact_and_pickle_keep(holed, calibrated):
    X, y, X_hole, _ = holed
    model = pickle.loads(pickle.dumps(calibrated))
    np.testing.assert_array_equal(
        model.predict_interval(X_hole)[0], calibrated.predict_interval(X_hole)[0]
    )
    assert model.is_calibrated
    model.fit(X, y)
    assert not model.is_calibrated
    with pytest.raises(ValueError, match="not calibrated"):
        model.predict_interval(X_hole)
    # The calibrated std multiplies the posterior's, which compact drops: it
    # says so, and so does the interval it cannot give.
    with pytest.warns(UserWarning, match=r"call compact\(\) first, then calibrate"):
        model.calibrate(X, y).compact()
    assert model.is_calibrated
    with pytest.raises(ValueError, match=r"calibration made before compact\(\)"):
        model.predict_interval(X_hole)
    # Calibrated after compact(), on the distance alone, it gives intervals.
    model.fit(X, y).compact()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.calibrate(X, y).compact()
    lower, upper = model.predict_interval(X_hole)
    assert np.all(lower < upper)


def test_skops_round_trip(tmp_path, calibrated, holed):
    pytest.importorskip("skops")
    from rmr_sklearn.io import load_model, save_model

    save_model(calibrated, tmp_path / "model.skops")
    loaded = load_model(tmp_path / "model.skops")
    X_hole = holed[2]
    np.testing.assert_array_equal(
        loaded.predict_interval(X_hole)[1], calibrated.predict_interval(X_hole)[1]
    )


@pytest.mark.parametrize("combine", ["pooled", "average"])
def test_bagged_calibrates(holed, combine):
    X, y, X_hole, y_hole = holed
    model = BaggedRMR(small(), n_estimators=2, combine=combine, random_state=0)
    model.fit(X, y).calibrate(X, y)
    pred, std = model.predict(X_hole, return_std=True)
    lower, upper = model.predict_interval(X_hole)
    assert np.all(lower <= pred) and np.all(pred <= upper)
    uses_posterior = model.estimator_._uncertainty_calibration().uses_posterior
    assert uses_posterior == (combine == "pooled")


def test_cv_calibrates_its_best_estimator(holed):
    X, y, X_hole, _ = holed
    search = RMRegressorCV(n_components=[40, 80], alphas=[1.0], weight_scales=[6.0])
    search.set_params(random_state=0).fit(X, y)
    assert not search.is_calibrated
    search.calibrate(X, y)
    assert search.is_calibrated and search.best_estimator_.is_calibrated
    lower, upper = search.predict_interval(X_hole)
    np.testing.assert_array_equal(
        (lower, upper), search.best_estimator_.predict_interval(X_hole)
    )


def _row_chunks(kind, n_rows):
    """Even chunks of 700 rows, or uneven ones with an empty chunk (as a
    boolean filter leaves them): the weights must be cut as the rows are."""
    return 700 if kind == "even" else (300, 0, 500, n_rows - 800)


@pytest.mark.parametrize("chunks", ["even", "uneven, one empty"])
def test_dask_gives_the_numpy_results(holed, calibrated, chunks):
    da = pytest.importorskip("dask.array")
    X, y, X_hole, _ = holed
    model = small().fit(X, y)
    rows = _row_chunks(chunks, len(X))
    model.calibrate(
        da.from_array(X, chunks=(rows, -1)), da.from_array(y, chunks=(rows,))
    )
    np.testing.assert_allclose(
        model._uncertainty_calibration().ratios,
        calibrated._uncertainty_calibration().ratios,
        rtol=1e-6,
    )
    lower, upper = model.predict_interval(da.from_array(X_hole, chunks=100))
    np.testing.assert_allclose(lower.compute(), calibrated.predict_interval(X_hole)[0])
    _, std = model.predict(da.from_array(X_hole, chunks=100), return_std=True)
    np.testing.assert_allclose(
        std.compute(), calibrated.predict(X_hole, return_std=True)[1], rtol=1e-6
    )


def test_blocks_never_held_out_come_from_the_kept_statistics(
    holed, calibrated, monkeypatch
):
    # Their rows are not mapped again (the kept statistics less the other
    # groups'): the same calibration as a full labelled pass.
    import rmr_sklearn._regressor as regressor_module

    X, y, X_hole, _ = holed
    monkeypatch.setattr(regressor_module, "sums_match", lambda *args: False)
    full_pass = small().fit(X, y).calibrate(X, y)
    np.testing.assert_allclose(
        full_pass.predict(X_hole, return_std=True)[1],
        calibrated.predict(X_hole, return_std=True)[1],
        rtol=1e-9,
    )
    np.testing.assert_allclose(
        full_pass.predict_interval(X_hole)[0],
        calibrated.predict_interval(X_hole)[0],
        rtol=1e-9,
    )


def test_other_inputs_and_solvers():
    rng = np.random.RandomState(0)
    X = rng.uniform(-2, 2, size=(800, 3))
    y = np.column_stack([np.sin(X).sum(axis=1), np.cos(X[:, 0])])
    model = small().fit(X, y).calibrate(X, y)
    lower, upper = model.predict_interval(X[:10])
    assert lower.shape == upper.shape == (10, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sgd = small(solver="sgd", max_iter=2).fit(X, y)
    with pytest.raises(ValueError, match="solver='sgd'"):
        sgd.calibrate(X, y)


def test_an_estimator_without_the_hooks_says_so():
    from rmr_sklearn._uncertainty import CalibratesPredictions

    class Plain(CalibratesPredictions):
        pass

    assert Plain()._uncertainty_calibration() is None
    with pytest.raises(TypeError, match="Plain does not support calibrate"):
        Plain()._set_uncertainty_calibration(object())


# -- the tiled model ---------------------------------------------------------


def tiled_small(**params):
    tile = small().set_params(n_components=60)
    return TiledRMR(tile, tile_size=500.0, random_state=0, **params)


@pytest.fixture(scope="module")
def tiled_calibrated(holed):
    X, y, _, _ = holed
    return tiled_small().fit(X, y).calibrate(X, y)


def test_tiled_calibrated_std_sees_the_hole(holed, tiled_calibrated):
    X, y, X_hole, y_hole = holed
    assert tiled_calibrated.n_tiles_ == 4
    uncalibrated = tiled_small().fit(X, y)
    pred, std = tiled_calibrated.predict(X_hole, return_std=True)
    _, posterior_std = uncalibrated.predict(X_hole, return_std=True)
    rmse = np.sqrt(np.mean((y_hole - pred) ** 2))
    assert 0.5 <= np.mean(std) / rmse <= 2.0
    # The hole stands out of the std map more than out of the posterior's
    # (whose std there is 1.14 times its std at the training rows).
    _, std_at_data = tiled_calibrated.predict(X, return_std=True)
    _, posterior_at_data = uncalibrated.predict(X, return_std=True)
    contrast = np.mean(std) / np.mean(std_at_data)
    assert contrast > 1.3 * np.mean(posterior_std) / np.mean(posterior_at_data)
    lower, upper = tiled_calibrated.predict_interval(X_hole, coverage=0.9)
    assert np.all(lower <= pred) and np.all(pred <= upper)
    assert np.mean((y_hole >= lower) & (y_hole <= upper)) >= 0.8


def test_only_a_model_that_fills_its_holes_grows_with_the_variogram(
    holed, tiled_calibrated, calibrated
):
    X, y, _, _ = holed
    assert tiled_calibrated._uncertainty_calibration().variogram_std is not None
    assert calibrated._uncertainty_calibration().variogram_std is None
    unfilled = tiled_small(hole_fill=None).fit(X, y).calibrate(X, y)
    assert unfilled._uncertainty_calibration().variogram_std is None


@pytest.mark.parametrize("chunks", ["even", "uneven, one empty"])
def test_tiled_dask_calibration_is_the_numpy_one(holed, tiled_calibrated, chunks):
    da = pytest.importorskip("dask.array")
    X, y, X_hole, _ = holed
    rows = _row_chunks(chunks, len(X))
    X_dask = da.from_array(X, chunks=(rows, -1))
    y_dask = da.from_array(y, chunks=(rows,))
    # Its fit too: the hole fill's cell sums of an empty chunk.
    np.testing.assert_allclose(
        tiled_small().fit(X_dask, y_dask).predict(X_hole),
        tiled_small().fit(X, y).predict(X_hole),
        rtol=1e-9,
    )
    model = tiled_small().fit(X, y)
    model.calibrate(X_dask, y_dask)
    np.testing.assert_allclose(
        model._uncertainty_calibration().variogram_std,
        tiled_calibrated._uncertainty_calibration().variogram_std,
    )
    np.testing.assert_allclose(
        model.predict(X_hole, return_std=True)[1],
        tiled_calibrated.predict(X_hole, return_std=True)[1],
        rtol=1e-6,
    )


def test_tiled_grid_std_is_the_rows_std(tiled_calibrated):
    xs, ys = np.linspace(0, 1000, 30), np.linspace(0, 1000, 20)
    _, grid_std = tiled_calibrated.predict_grid(xs, ys, return_std=True)
    points = np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])
    _, std = tiled_calibrated.predict(points, return_std=True)
    np.testing.assert_allclose(grid_std.ravel(), std, rtol=1e-6)
    lower, upper = tiled_calibrated.predict_grid_interval(xs, ys)
    row_lower, _ = tiled_calibrated.predict_interval(points)
    np.testing.assert_allclose(lower.ravel(), row_lower, rtol=1e-6, atol=1e-6)


def test_tiled_pickle_keeps_and_a_new_fit_forgets(holed, tiled_calibrated):
    X, y, X_hole, _ = holed
    model = pickle.loads(pickle.dumps(tiled_calibrated))
    np.testing.assert_array_equal(
        model.predict_interval(X_hole)[0],
        tiled_calibrated.predict_interval(X_hole)[0],
    )
    model.fit(X, y)
    with pytest.raises(ValueError, match="not calibrated"):
        model.predict_interval(X_hole)
    _, std = model.predict(X_hole, return_std=True)
    _, posterior_std = tiled_small().fit(X, y).predict(X_hole, return_std=True)
    np.testing.assert_array_equal(std, posterior_std)
    with pytest.warns(UserWarning, match=r"TiledRMR's calibration .* compact\(\)"):
        model.calibrate(X, y).compact()


def test_tiled_multi_output(holed):
    X, y, X_hole, _ = holed
    Y = np.column_stack([y, -2 * y])
    model = tiled_small().fit(X, Y).calibrate(X, Y)
    lower, upper = model.predict_interval(X_hole)
    assert lower.shape == upper.shape == (len(X_hole), 2)
    # The second target is the first scaled by -2: so are its widths.
    np.testing.assert_allclose(
        (upper - lower)[:, 1], 2 * (upper - lower)[:, 0], rtol=1e-6
    )


def _plan_keeping_the_box(X):
    """The calibration plan of X with the rows at the box's ends never held
    out, so that a refit without a held-out set cuts the same tiles."""
    from dataclasses import replace

    from rmr_sklearn._calibration import N_BLOCK_FOLDS, calibration_plan

    plan = calibration_plan(X, len(X), 2, seed=0)
    labels = plan.labels.copy()
    labels[np.concatenate([X.argmin(axis=0), X.argmax(axis=0)])] = N_BLOCK_FOLDS
    evaluated = tuple(
        rows[labels[rows] == group]
        for rows, (_, group) in zip(plan.evaluated, plan.held_out, strict=True)
    )
    return replace(plan, labels=labels, evaluated=evaluated)


def test_tiled_held_out_predictions_are_those_of_a_refit():
    # The statistics path is exact: each held-out set's blended prediction
    # and posterior std are those of a TiledRMR refitted without its groups
    # (fixed weight scale and penalty, so that the refit chooses alike; the
    # coarse model, for the sparse corner tile, standardised by fixed bounds).
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 12, size=(12000, 2))
    corner = np.all(X > 7.7, axis=1)
    X = X[~corner | (np.arange(len(X)) % 40 == 0)]
    y = np.sin(2.5 * X[:, 0]) * np.cos(2.0 * X[:, 1]) + 0.05 * rng.normal(size=len(X))
    tile = RMRegressor(
        n_components=80,
        weight_scale=3.0,
        alpha=1e-3,
        input_bounds=[[0.0, 12.0], [0.0, 12.0]],
        random_state=0,
    )
    model = TiledRMR(tile, tile_size=4.0, random_state=0).fit(X, y)
    assert model.coarse_ is not None and model.n_tiles_ == 8
    plan = _plan_keeping_the_box(X)
    data = model._validate_training(X, y, None, reset=False)
    rows = [X[evaluated] for evaluated in plan.evaluated]
    predictions, stds = model._held_out_predictions(data, plan, rows)
    for (left_out, _), X_set, prediction, std in zip(
        plan.held_out, rows, predictions, stds, strict=True
    ):
        kept = ~np.isin(plan.labels, left_out)
        refit = TiledRMR(tile, tile_size=4.0, random_state=0).fit(X[kept], y[kept])
        refit_prediction, refit_std = refit.predict(X_set, return_std=True)
        np.testing.assert_allclose(prediction[:, 0], refit_prediction, atol=1e-8)
        np.testing.assert_allclose(std[:, 0], refit_std, rtol=1e-8)


@pytest.mark.parametrize("model", [small(), TiledRMR(random_state=0)], ids=type)
def test_a_constant_target_gives_exact_intervals(model):
    # Zero residuals over a zero posterior std: no width, and no NaN or
    # overflow on the way.
    X = np.random.RandomState(0).uniform(0, 1000, size=(3000, 2))
    y = np.full(len(X), 7.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.fit(X, y).calibrate(X, y)
        lower, upper = model.predict_interval(X[:5])
    np.testing.assert_allclose(lower, 7.0)
    np.testing.assert_allclose(upper, 7.0)


def test_a_coverage_beyond_the_residuals_says_so():
    # Split-conformal ranks: 0.99 needs 99 residuals of a kind, which 300 rows
    # do not hold out near the data; the interval is that of the largest.
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 100, size=(300, 2))
    y = np.sin(X[:, 0] / 10) + 0.1 * rng.normal(size=300)
    model = small().fit(X, y).calibrate(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.predict_interval(X[:3], coverage=0.9)
    for interval in (model.predict_interval, model.predict_grid_interval):
        arguments = (
            (X[:3],) if interval == model.predict_interval else (X[:3, 0], X[:3, 1])
        )
        with pytest.warns(UserWarning, match="coverage=0.99 needs at least 99"):
            interval(*arguments, coverage=0.99)
