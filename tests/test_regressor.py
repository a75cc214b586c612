import pickle
import threading
import warnings

import numpy as np
import pytest
from scipy import linalg
from sklearn.base import clone
from sklearn.model_selection import (
    GridSearchCV,
    KFold,
    cross_val_score,
    train_test_split,
)
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_info

from rmr_sklearn import RandomMappingFeatures, RMRegressor
from rmr_sklearn._domain import Domain
from rmr_sklearn.datasets import make_terrain


def terrain(n=600, seed=0):
    rng = np.random.RandomState(seed)
    X = rng.uniform(-3, 3, size=(n, 2))
    y = np.sin(X[:, 0]) * np.cos(0.7 * X[:, 1]) + 0.1 * X[:, 1] + 100.0
    return X, y + 0.01 * rng.normal(size=n)


@pytest.fixture
def data():
    return terrain()


def small_model(**params):
    return RMRegressor(
        n_components=60, weight_scale=6.0, alpha=1e-3, random_state=0, **params
    )


def test_fits_a_smooth_surface(data):
    X, y = data
    X_train, X_test, y_train, y_test = train_test_split(X, y, random_state=0)
    model = small_model().fit(X_train, y_train)
    assert model.score(X_test, y_test) > 0.99
    assert model.coef_.shape == (60,) and isinstance(model.intercept_, float)
    assert model.n_iter_ == 1
    assert model.stats_.n_samples == len(y_train)


def test_mapping_matches_random_mapping_features(data):
    X, y = data
    model = small_model().fit(X, y)
    mapping = RandomMappingFeatures(60, weight_scale=6.0, random_state=0).fit(X)
    np.testing.assert_array_equal(model.mapping_.weights_, mapping.weights_)
    expected = mapping.transform(X) @ model.coef_ + model.intercept_
    np.testing.assert_allclose(model.predict(X), expected, rtol=1e-12)


def test_multi_output_equals_separate_fits(data):
    X, y = data
    Y = np.column_stack([y, -2 * y + X[:, 0], np.cos(X[:, 1])])
    model = small_model().fit(X, Y)
    assert model.coef_.shape == (3, 60) and model.intercept_.shape == (3,)
    assert model.predict(X).shape == (len(X), 3)
    for target in range(3):
        single = small_model().fit(X, Y[:, target])
        np.testing.assert_allclose(
            model.coef_[target], single.coef_, rtol=1e-7, atol=1e-9
        )
        np.testing.assert_allclose(model.intercept_[target], single.intercept_)
    column = small_model().fit(X, Y[:, :1])
    assert column.coef_.shape == (1, 60) and column.predict(X).shape == (len(X), 1)


@pytest.mark.parametrize("solver", ["cholesky", "svd", "pinv"])
def test_integer_weights_equal_repeated_rows(data, solver):
    X, y = data
    weights = np.random.RandomState(1).randint(0, 4, size=len(y))
    weighted = small_model(solver=solver).fit(X, y, sample_weight=weights)
    repeated = small_model(solver=solver).fit(
        np.repeat(X, weights, axis=0), np.repeat(y, weights)
    )
    np.testing.assert_allclose(weighted.coef_, repeated.coef_, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(weighted.intercept_, repeated.intercept_, rtol=1e-10)


def test_statistics_too_large_for_memory_are_refused_before_the_search(
    data, monkeypatch
):
    # Before the weight-scale search, which on 600 rows of 20,000 features
    # would run long before the statistics failed to allocate.
    from rmr_sklearn import _base, _stats

    X, y = data
    monkeypatch.setattr(_stats, "available_memory", lambda: 2**30)

    def no_search(*args, **kwargs):
        raise AssertionError("the search ran")

    monkeypatch.setattr(_base, "search_scale", no_search)
    model = RMRegressor(n_components=20_000)
    for fit in (model.fit, model.partial_fit):
        with pytest.raises(MemoryError, match="n_components=20000 needs about"):
            fit(X, y)
    # SGD keeps no statistics.
    RMRegressor(n_components=20_000, solver="sgd", max_iter=1).fit(X[:50], y[:50])


def test_rows_of_zero_weight_are_absent_rows():
    # scikit-learn's convention, for the automatic choices (whose searches
    # subsample rows), the domain, the masks and the calibration too: the
    # rows of zero weight cover half the box, which is then a hole.
    X, y = terrain(n=3000)
    weight = np.where(X[:, 0] < 0, 0.0, 1.0)
    kept = weight > 0
    params = {"n_components": 300, "random_state": 0}
    weighted = RMRegressor(**params).fit(X, y, sample_weight=weight)
    absent = RMRegressor(**params).fit(X[kept], y[kept])
    assert weighted.weight_scale_ == absent.weight_scale_
    assert weighted.alpha_ == absent.alpha_
    np.testing.assert_array_equal(weighted.coef_, absent.coef_)
    np.testing.assert_array_equal(weighted.domain_, absent.domain_)
    assert weighted.domain_[0, 0] >= 0
    xs, ys = np.array([-2.0, 2.0]), np.array([0.0])
    np.testing.assert_array_equal(
        weighted.predict_grid(xs, ys, mask_distance=0.3),
        absent.predict_grid(xs, ys, mask_distance=0.3),
    )
    assert np.isnan(weighted.predict_grid(xs, ys, mask_distance=0.3)[0, 0])
    weighted.calibrate(X, y, sample_weight=weight)
    absent.calibrate(X[kept], y[kept])
    at = np.array([[1.0, 0.0], [2.5, 1.0]])
    np.testing.assert_allclose(
        weighted.predict(at, return_std=True)[1],
        absent.predict(at, return_std=True)[1],
        rtol=1e-12,
    )


def test_closed_form_solvers_agree_and_sgd_comes_close(data):
    X, y = data
    predictions = {
        solver: small_model(solver=solver).fit(X, y).predict(X)
        for solver in ["auto", "cholesky", "svd", "pinv"]
    }
    for prediction in predictions.values():
        np.testing.assert_allclose(prediction, predictions["svd"], rtol=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # max_iter may be reached
        sgd = small_model(solver="sgd", max_iter=40).fit(X, y)
    assert sgd.n_iter_ >= 1
    assert sgd.score(X, y) > 0.9


def test_partial_fit_stream_equals_fit_without_standardisation(data):
    X, y = data
    stream = small_model(standardize=False)
    for rows in np.array_split(np.arange(len(y)), 10):
        stream.partial_fit(X[rows], y[rows])
    whole = small_model(standardize=False).fit(X, y)
    np.testing.assert_allclose(stream.coef_, whole.coef_, rtol=1e-8)
    np.testing.assert_allclose(stream.intercept_, whole.intercept_, rtol=1e-8)
    assert stream.stats_.n_samples == len(y)


def test_partial_fit_stream_equals_fit_with_auto_alpha_on_many_rows():
    # As the docstring says: without standardisation and with a numeric
    # weight scale, an "auto" alpha is GCV's on the running statistics, which
    # a fit of more than 4000 rows also uses.
    X, y = terrain(n=4200)
    params = {"standardize": False, "weight_scale": 6.0, "n_components": 60}
    stream = RMRegressor(**params, random_state=0)
    for rows in np.array_split(np.arange(len(y)), 10):
        stream.partial_fit(X[rows], y[rows])
    whole = RMRegressor(**params, random_state=0).fit(X, y)
    assert stream.alpha_ == pytest.approx(whole.alpha_, rel=1e-10)
    np.testing.assert_allclose(stream.coef_, whole.coef_, rtol=1e-7, atol=1e-9)


def test_partial_fit_stream_keeps_first_batch_standardisation(data):
    X, y = data
    batches = np.array_split(np.arange(len(y)), 10)
    stream = small_model()
    for rows in batches:
        stream.partial_fit(X[rows], y[rows])
    two_calls = small_model()
    two_calls.partial_fit(X[batches[0]], y[batches[0]])
    rest = np.concatenate(batches[1:])
    two_calls.partial_fit(X[rest], y[rest])
    np.testing.assert_allclose(stream.coef_, two_calls.coef_, rtol=1e-8)
    np.testing.assert_allclose(stream.mapping_.mean_, X[batches[0]].mean(axis=0))


def test_partial_fit_continues_a_fit_exactly(data):
    X, y = data
    model = small_model(standardize=False).fit(X[:300], y[:300])
    model.partial_fit(X[300:], y[300:])
    whole = small_model(standardize=False).fit(X, y)
    np.testing.assert_allclose(model.coef_, whole.coef_, rtol=1e-8)


def test_partial_fit_after_compact_is_a_clear_error(data):
    X, y = data
    model = small_model().fit(X, y)
    assert model.compact() is model and not hasattr(model, "stats_")
    coef = model.coef_.copy()
    with pytest.raises(ValueError, match="compact.*refit it"):
        model.partial_fit(X, y)
    np.testing.assert_array_equal(model.coef_, coef)
    np.testing.assert_array_equal(model.predict(X), small_model().fit(X, y).predict(X))
    with pytest.raises(ValueError, match="fitted with a closed-form solver"):
        model.set_params(solver="sgd").partial_fit(X, y)


def test_partial_fit_of_a_compact_sgd_model_says_it_was_compacted(data):
    X, y = data
    sgd = small_model(solver="sgd", max_iter=3, tol=None).fit(X, y).compact()
    with pytest.raises(ValueError, match="was made compact"):
        sgd.partial_fit(X, y)


def test_fit_mapped_from_statistics_is_the_fit(data):
    X, y = data
    fitted = small_model().fit(X, y)
    hooked = small_model().fit_mapped(
        fitted.mapping_,
        fitted.stats_,
        domain=Domain.of_points(X),
        single_target=True,
    )
    np.testing.assert_allclose(hooked.coef_, fitted.coef_, rtol=1e-12)
    np.testing.assert_allclose(hooked.predict(X), fitted.predict(X), rtol=1e-12)
    assert hooked.mapping_ is fitted.mapping_ and hooked.n_features_in_ == 2
    from_rows = small_model().fit_mapped(fitted.mapping_, X=X, y=y)
    np.testing.assert_allclose(from_rows.coef_, fitted.coef_, rtol=1e-10)
    with pytest.raises(ValueError, match="needs the training rows"):
        small_model().fit_mapped(fitted.mapping_, fitted.stats_)


@pytest.mark.parametrize("keep_stats", [True, False])
def test_keep_stats_is_deprecated(data, keep_stats):
    X, y = data
    with pytest.warns(FutureWarning, match="keep_stats is deprecated"):
        model = small_model(keep_stats=keep_stats).fit(X, y)
    assert hasattr(model, "stats_") == keep_stats


def test_sgd_partial_fit_continues_a_fit(data):
    X, y = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = small_model(solver="sgd", max_iter=3, tol=None).fit(X, y)
    before = np.mean((model.predict(X) - y) ** 2)
    for _ in range(5):
        model.partial_fit(X, y)
    assert model.n_iter_ == 8
    assert np.mean((model.predict(X) - y) ** 2) < before


def test_partial_fit_target_shape_must_not_change(data):
    X, y = data
    model = small_model().partial_fit(X[:100], y[:100])
    with pytest.raises(ValueError, match="fitted with 1-d y but partial_fit got y"):
        model.partial_fit(X[100:], np.column_stack([y[100:], y[100:]]))


@pytest.mark.parametrize("batch_size", [7, 128, 10_000])
@pytest.mark.parametrize("n_jobs", [1, 2])
def test_batch_size_and_n_jobs_do_not_change_the_model(data, batch_size, n_jobs):
    X, y = data
    reference = small_model().fit(X, y)
    model = small_model(batch_size=batch_size, n_jobs=n_jobs).fit(X, y)
    # Rounding differs with the summation order; relative to the largest
    # coefficient it stays at the 1e-10 level.
    scale = np.abs(reference.coef_).max()
    np.testing.assert_allclose(
        model.coef_, reference.coef_, rtol=1e-10, atol=1e-10 * scale
    )
    np.testing.assert_allclose(model.predict(X), reference.predict(X), rtol=1e-10)


def test_float32_is_computed_in_float32(data):
    X, y = data
    model64 = small_model().fit(X, y)
    model32 = small_model().fit(X.astype(np.float32), y)
    prediction = model32.predict(X.astype(np.float32))
    assert prediction.dtype == np.float32
    assert model32.coef_.dtype == np.float64
    np.testing.assert_allclose(prediction, model64.predict(X), rtol=1e-5)


def test_pipeline_and_grid_search(data):
    X, y = data
    pipeline = make_pipeline(StandardScaler(), small_model())
    grid = GridSearchCV(
        pipeline,
        {
            "rmregressor__n_components": [10, 60],
            "rmregressor__activation": ["sin", "tanh", "linear"],
        },
        cv=KFold(3, shuffle=True, random_state=0),
    ).fit(X, y)
    assert grid.best_params_["rmregressor__n_components"] == 60
    assert grid.best_params_["rmregressor__activation"] != "linear"
    assert grid.best_score_ > 0.99


@pytest.mark.slow
def test_pickle_round_trip_and_compact_size(data):
    X, y = data
    model = RMRegressor(n_components=850, random_state=0).fit(X, y)
    restored = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(restored.predict(X), model.predict(X))
    assert len(pickle.dumps(model)) > 850 * 850 * 8
    # W (850 x 2), b, coef_: 4 x 850 float64 = 27 KB; nothing M x M is kept.
    assert len(pickle.dumps(model.compact())) < 40_000
    np.testing.assert_array_equal(model.predict(X), restored.predict(X))


def test_bad_inputs_give_clear_errors_and_keep_the_fit(data):
    X, y = data
    model = small_model().fit(X, y)
    prediction = model.predict(X)
    bad = X.copy()
    bad[5, 0] = np.nan
    with pytest.raises(ValueError, match="Input X contains NaN"):
        model.fit(bad, y)
    with pytest.raises(ValueError, match="Input X contains infinity"):
        model.fit(np.where(bad != bad, np.inf, bad), y)
    with pytest.raises(ValueError, match="Input y contains NaN"):
        model.fit(X, np.where(np.arange(len(y)) == 3, np.nan, y))
    with pytest.raises(
        ValueError, match="X has 3 features, but RMRegressor is expecting 2"
    ):
        model.predict(np.ones((4, 3)))
    with pytest.raises(ValueError, match="0 sample"):
        model.fit(X[:0], y[:0])
    with pytest.raises(ValueError, match="1 sample"):
        model.fit(X[:1], y[:1])
    with pytest.raises(ValueError, match="n_components"):
        clone(model).set_params(n_components=0).fit(X, y)
    with pytest.raises(
        ValueError, match="Negative values in data passed to `sample_weight`"
    ):
        model.fit(X, y, sample_weight=-np.ones(len(y)))
    with pytest.raises(ValueError, match="non-zero|weights are zero"):
        model.fit(X, y, sample_weight=np.zeros(len(y)))
    with pytest.raises(MemoryError, match=r"n_components=1000000 needs about .* GiB"):
        clone(model).set_params(n_components=1_000_000).fit(X, y)
    np.testing.assert_array_equal(model.predict(X), prediction)

    streaming = small_model().partial_fit(X[:100], y[:100])
    stats_before = streaming.stats_.gram.copy()
    with pytest.raises(
        ValueError, match="X has 1 features, but RMRegressor is expecting 2"
    ):
        streaming.partial_fit(X[100:, :1], y[100:])
    with pytest.raises(ValueError, match="Input X contains NaN"):
        streaming.partial_fit(bad, y)
    np.testing.assert_array_equal(streaming.stats_.gram, stats_before)


def test_singular_system_with_zero_alpha_warns_and_still_fits(data):
    X, y = data
    # More features than rows makes the Gram singular.
    model = RMRegressor(n_components=80, alpha=0.0, weight_scale=2.0, random_state=0)
    with pytest.warns(linalg.LinAlgWarning, match="minimum-norm"):
        model.fit(X[:40], y[:40])
    np.testing.assert_allclose(model.predict(X[:40]), y[:40], atol=1e-6)


def split_planet(planet):
    return train_test_split(planet.data, planet.target, test_size=0.3, random_state=0)


def test_paper_planet_figures(planet):
    X_train, X_test, y_train, y_test = split_planet(planet)
    # The paper's setting: sin, M=850, W ~ U[-4, 4] on raw coordinates.
    model = RMRegressor(
        n_components=850, weight_scale=4.0, standardize=False, random_state=0, n_jobs=-1
    ).fit(X_train, y_train)
    mse = np.mean((model.predict(X_test) - y_test) ** 2)
    assert mse <= 0.0095
    assert model.score(X_test, y_test) >= 0.94
    assert len(pickle.dumps(model.compact())) < 40_000


def test_defaults_give_a_good_planet_model(planet):
    X_train, X_test, y_train, y_test = split_planet(planet)
    model = RMRegressor(random_state=0, n_jobs=-1).fit(X_train, y_train)
    assert np.mean((model.predict(X_test) - y_test) ** 2) <= 0.009


def test_fit_memory_does_not_grow_with_the_number_of_points():
    tracemalloc = pytest.importorskip("tracemalloc")
    X, y = terrain(200_000)
    model = RMRegressor(n_components=100, batch_size=2000, random_state=0)
    tracemalloc.start()
    try:
        model.fit(X, y)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # The materialised features would take 200_000 x 100 x 8 = 160 MB; the
    # fit holds a few blocks (2000 x 100) and M x M sums, plus validated X.
    assert peak < 20e6


def test_unbounded_features_of_raw_utm_coordinates_are_centred_exactly():
    # Linear features of eastings near 5e5 m: summing them about their value at
    # the inputs' mean keeps the centring from cancelling (it lost 6 digits).
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 2000, size=(3000, 2)) + [5e5, 4e6]
    y = 0.3 * (X[:, 0] - 5e5) - 0.2 * (X[:, 1] - 4e6) + 100
    params = dict(n_components=20, activation="linear", weight_scale=1.0, alpha=1e-8)
    errors = {}
    for standardize in (True, False):
        model = RMRegressor(standardize=standardize, random_state=0, **params)
        errors[standardize] = np.abs(model.fit(X, y).predict(X) - y).max()
    assert errors[False] < 1e-8
    assert errors[False] < 10 * errors[True] + 1e-9


def test_sgd_without_intercept_has_none(data):
    X, y = data  # y is about 100 + a smooth surface
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = small_model(solver="sgd", fit_intercept=False, max_iter=5).fit(X, y)
    assert model.intercept_ == 0.0
    with_intercept = small_model(solver="sgd", max_iter=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert with_intercept.fit(X, y).intercept_ == pytest.approx(100, abs=1)


def test_sgd_on_float32_gives_float64_coefficients(data):
    X, y = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = small_model(solver="sgd", max_iter=3).fit(X.astype(np.float32), y)
    assert model.coef_.dtype == np.float64
    assert small_model().fit(X.astype(np.float32), y).coef_.dtype == np.float64


def _blas_threads():
    return [m["num_threads"] for m in threadpool_info() if m["user_api"] == "blas"]


def test_overlapping_threaded_fits_restore_the_blas_threads(data):
    """Two RMRegressor(n_jobs=2).fit calls overlapping in two threads: the
    first to finish must not restore BLAS under the second, nor the second
    restore the first's limit after it (BLAS stuck at one thread)."""
    X, y = data
    X = np.tile(X, (4, 1))
    y = np.tile(y, 4)
    outside = _blas_threads()
    second_inside, first_done = threading.Event(), threading.Event()

    def first_activation(z):
        assert second_inside.wait(10)
        return np.sin(z, out=z)

    def second_activation(z):
        second_inside.set()
        assert first_done.wait(10)
        return np.sin(z, out=z)

    def fit(activation, done=None):
        small_model(activation=activation, n_jobs=2, batch_size=600).fit(X, y)
        if done is not None:
            done.set()

    threads = [
        threading.Thread(target=fit, args=(first_activation, first_done)),
        threading.Thread(target=fit, args=(second_activation,)),
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(30)
    assert first_done.is_set()
    assert _blas_threads() == outside


@pytest.mark.slow
def test_fit_memory_does_not_grow_with_n_jobs():
    # 2,000 rows at M=1500 are one block of features: one thread, one M x M
    # accumulator, however many threads are allowed.
    tracemalloc = pytest.importorskip("tracemalloc")
    X, y = terrain(2000)
    peaks = []
    for n_jobs in (1, 16):
        model = RMRegressor(n_components=1500, n_jobs=n_jobs, random_state=0)
        tracemalloc.start()
        try:
            model.fit(X, y)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    assert peaks[1] < 1.1 * peaks[0]


def test_partial_fit_in_spatial_order_warns_and_input_bounds_fix_it():
    X, y = terrain(3000)  # x and y in [-3, 3]
    strips = np.array_split(np.argsort(X[:, 1]), 10)
    model = small_model()
    model.partial_fit(X[strips[0]], y[strips[0]])
    with pytest.warns(UserWarning, match="standard deviations from the mean of"):
        model.partial_fit(X[strips[6]], y[strips[6]])
    bounds = [[-3, 3], [-3, 3]]
    streamed = small_model(input_bounds=bounds)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for rows in strips:
            streamed.partial_fit(X[rows], y[rows])
    np.testing.assert_allclose(streamed.mapping_.mean_, [0.0, 0.0])
    np.testing.assert_allclose(streamed.mapping_.scale_, [6 / np.sqrt(12)] * 2)
    # With the scaling fixed up front the stream is exactly one fit.
    whole = small_model(input_bounds=bounds).fit(X, y)
    np.testing.assert_allclose(streamed.coef_, whole.coef_, rtol=1e-8, atol=1e-10)


def test_a_first_batch_without_spread_warns():
    X, y = terrain(400)
    X[:100, 1] = 0.0  # a scan line
    with pytest.warns(UserWarning, match=r"column\(s\) \[1\] do not vary"):
        small_model().partial_fit(X[:100], y[:100])


@pytest.mark.parametrize(
    "bounds, match",
    [([[0, 1]], r"shape \(2, 2\)"), ([[0, 1], [2, 2]], "min < max")],
)
def test_bad_input_bounds_are_named(data, bounds, match):
    X, y = data
    with pytest.raises(ValueError, match=match):
        small_model(input_bounds=bounds).fit(X, y)


# -- defaults that adapt to the data ---------------------------------------------


def smooth_function(n=600, seed=0):
    """The smooth 2-d function on which the old defaults scored R² -332."""
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1, 1, size=(n, 2))
    return X, np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1]) + 0.1 * rng.normal(size=n)


@pytest.mark.slow
def test_defaults_fit_a_smooth_function_of_600_points():
    X, y = smooth_function()
    scores = cross_val_score(RMRegressor(random_state=0), X, y, cv=3)
    assert scores.min() > 0.9


@pytest.mark.slow
def test_chosen_hyperparameters_are_recorded_and_reproduce_the_model():
    X, y = smooth_function(300)
    model = RMRegressor(n_components=300, random_state=0).fit(X, y)
    assert model.alpha_ > 0 and model.weight_scale_ > 0
    again = RMRegressor(
        n_components=300,
        weight_scale=model.weight_scale_,
        alpha=model.alpha_,
        random_state=0,
    ).fit(X, y)
    np.testing.assert_allclose(again.predict(X), model.predict(X), rtol=1e-10)
    # A numeric value is kept as given.
    fixed = small_model().fit(X, y)
    assert (fixed.alpha_, fixed.weight_scale_) == (1e-3, 6.0)


@pytest.mark.slow
def test_defaults_on_more_features_than_rows():
    # load_diabetes: 442 rows, 10 columns; 2000 features. The guarded choice
    # keeps the penalty from interpolating (GCV alone scored -11.9 here).
    from sklearn.datasets import load_diabetes
    from sklearn.linear_model import RidgeCV

    X, y = load_diabetes(return_X_y=True)
    cv = KFold(3, shuffle=True, random_state=0)
    default = cross_val_score(RMRegressor(random_state=0), X, y, cv=cv).mean()
    ridge = cross_val_score(RidgeCV(np.logspace(-6, 6, 25)), X, y, cv=cv).mean()
    assert default > ridge - 0.02


def test_sgd_auto_penalty_is_the_per_sample_default_of_sgdregressor(data):
    X, y = data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = RMRegressor(n_components=50, solver="sgd", max_iter=2).fit(X, y)
        assert model.alpha_ == pytest.approx(1e-4 * len(y))
        assert model.weight_scale_ >= 1.0
        model.partial_fit(X, y)
    assert model.alpha_ == pytest.approx(1e-4 * 2 * len(y))


def test_partial_fit_chooses_the_penalty_again_from_the_running_statistics(data):
    X, y = data
    model = RMRegressor(n_components=60, weight_scale=6.0, random_state=0)
    alphas = [
        model.partial_fit(X[rows], y[rows]).alpha_
        for rows in np.array_split(np.arange(len(y)), 3)
    ]
    assert len(set(alphas)) > 1 and all(np.isfinite(alphas))


# -- uncertainty, grids and the domain ------------------------------------------


@pytest.fixture(scope="module")
def noisy_surface():
    rng = np.random.RandomState(1)
    X = rng.uniform(0, 1000, size=(4000, 2))
    y = 20 * np.sin(X[:, 0] / 150) + 10 * np.cos(X[:, 1] / 90)
    return X, y + rng.normal(0, 1.0, size=len(y))


def test_predictive_std_is_calibrated_and_grows_in_holes():
    # A terrain of 1 km with a 160 m square hole (benchmarks/bench_uncertainty.py
    # measures the targets at the default n_components; a smaller model here).
    X, y = make_terrain(6000, extent=1000.0, noise=0.5, random_state=0)
    hole = (np.abs(X[:, 0] - 500) < 80) & (np.abs(X[:, 1] - 500) < 80)
    train = ~hole & (np.random.RandomState(0).uniform(size=len(y)) < 0.7)
    gaps = ~hole & ~train
    model = RMRegressor(n_components=400, random_state=0).fit(X[train], y[train])
    mean, std = model.predict(X[gaps], return_std=True)
    inside = np.mean(np.abs(y[gaps] - mean) <= std)
    assert 0.6 <= inside <= 0.85
    _, std_hole = model.predict(X[hole], return_std=True)
    assert std_hole.mean() > 1.3 * std.mean()
    # Two targets: one std per target.
    two = RMRegressor(n_components=100, random_state=0)
    two.fit(X, np.column_stack([y, 2 * y]))
    _, std_two = two.predict(X[:5], return_std=True)
    assert std_two.shape == (5, 2)
    np.testing.assert_allclose(std_two[:, 1], 2 * std_two[:, 0], rtol=1e-6)


def test_std_needs_the_statistics(data):
    X, y = data
    model = small_model().fit(X, y).compact()
    with pytest.raises(ValueError, match="compact.*return_std=True"):
        model.predict(X, return_std=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sgd = small_model(solver="sgd", max_iter=2).fit(X, y)
    with pytest.raises(ValueError, match="solver='sgd'"):
        sgd.predict(X, return_std=True)


@pytest.mark.parametrize("activation", ["sin", "tanh"])
def test_predict_grid_is_predict_on_the_grid_points(noisy_surface, activation):
    X, y = noisy_surface
    model = RMRegressor(n_components=150, activation=activation, random_state=0).fit(
        X, y
    )
    xs, ys = np.linspace(0, 1000, 17), np.linspace(1000, 0, 11)
    grid, grid_std = model.predict_grid(xs, ys, return_std=True)
    assert grid.shape == grid_std.shape == (11, 17)
    points = np.column_stack([np.tile(xs, 11), np.repeat(ys, 17)])
    mean, std = model.predict(points, return_std=True)
    np.testing.assert_allclose(grid.ravel(), mean, rtol=1e-9, atol=1e-9 * np.ptp(y))
    np.testing.assert_allclose(grid_std.ravel(), std, rtol=1e-9)
    assert grid[0, 0] == pytest.approx(model.predict([[0.0, 1000.0]])[0], rel=1e-9)


def test_predict_grid_of_several_targets_and_bad_input(noisy_surface):
    X, y = noisy_surface
    model = RMRegressor(n_components=50, random_state=0).fit(
        X, np.column_stack([y, -y])
    )
    grid = model.predict_grid(np.linspace(0, 1000, 4), np.linspace(0, 1000, 3))
    assert grid.shape == (2, 3, 4)
    np.testing.assert_allclose(grid[1], -grid[0], rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="xs must hold at least one finite"):
        model.predict_grid([], [1.0])
    xx, yy = np.meshgrid(np.linspace(0, 1000, 4), np.linspace(0, 1000, 3))
    with pytest.raises(ValueError, match=r"xs must be .* 1-d; got shape \(3, 4\)"):
        model.predict_grid(xx, yy)
    with pytest.raises(ValueError, match="mask_distance must be a positive"):
        model.predict_grid([1.0], [1.0], mask_distance=0)
    three = RMRegressor(n_components=20).fit(np.c_[X, X[:, :1]], y)
    with pytest.raises(ValueError, match="2 input columns"):
        three.predict_grid([1.0], [1.0])


def test_grids_are_masked_far_from_the_data(noisy_surface):
    X, y = noisy_surface
    keep = X[:, 0] < 500  # the data cover the western half only
    model = RMRegressor(n_components=100, random_state=0).fit(X[keep], y[keep])
    xs, ys = np.linspace(0, 1000, 21), np.linspace(0, 1000, 21)
    with pytest.warns(UserWarning, match="outside the training domain"):
        model.predict_grid(xs, ys)
    masked = model.predict_grid(xs, ys, mask_distance=60)
    columns = np.isnan(masked).all(axis=0)
    assert not columns[xs <= 500].any() and columns[xs >= 600].all()
    np.testing.assert_allclose(model.domain_[0], [X[keep, 0].min(), X[keep, 0].max()])


def test_prediction_outside_the_domain_warns_and_partial_fit_grows_it(data):
    X, y = data
    model = small_model().fit(X, y)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.predict(X)  # inside: silent
    with pytest.warns(UserWarning, match="1 of the 2 points .* outside the training"):
        model.predict([[0.0, 0.0], [100.0, 0.0]])
    stream = small_model(input_bounds=[[-3, 3], [-3, 12]])
    stream.partial_fit(X, y)
    stream.partial_fit(X + [0, 9], y)
    np.testing.assert_allclose(stream.domain_[1], [X[:, 1].min(), X[:, 1].max() + 9])


# -- multi-scale mappings and per-block penalties ------------------------------


def _two_blocks(**params):
    # Standardised by the known extent, so that partial_fit continues exactly.
    return RMRegressor(
        (20, 40),
        weight_scale=(0.5, 4.0),
        input_bounds=[[0, 1000], [0, 1000]],
        random_state=0,
        **params,
    )


def test_block_penalty_solves_the_weighted_ridge_problem(noisy_surface):
    X, y = noisy_surface
    model = _two_blocks(alpha=0.5, block_penalty=(1.0, 100.0)).fit(X, y)
    S = model.mapping_.transform(X)
    S_c, y_c = S - S.mean(axis=0), y - y.mean()
    weights = np.repeat([1.0, 100.0], [20, 40])
    coef = linalg.solve(S_c.T @ S_c + 0.5 * np.diag(weights), S_c.T @ y_c)
    np.testing.assert_allclose(model.coef_, coef, rtol=1e-7, atol=1e-10)
    assert model.weight_scale_ == (0.5, 4.0)


@pytest.mark.parametrize("alpha", [0.3, "auto"])
def test_equal_block_penalties_are_a_scalar_penalty(noisy_surface, alpha):
    X, y = noisy_surface
    plain = _two_blocks(alpha=alpha).fit(X, y)
    scaled_alpha = alpha if alpha == "auto" else alpha / 7.0
    scaled = _two_blocks(alpha=scaled_alpha, block_penalty=(7.0, 7.0)).fit(X, y)
    np.testing.assert_allclose(scaled.alpha_ * 7.0, plain.alpha_, rtol=1e-10)
    np.testing.assert_allclose(scaled.predict(X), plain.predict(X), rtol=1e-9)
    np.testing.assert_allclose(
        scaled.predict(X[:5], return_std=True)[1],
        plain.predict(X[:5], return_std=True)[1],
        rtol=1e-9,
    )


def test_block_penalties_continue_exactly_with_partial_fit(noisy_surface):
    X, y = noisy_surface
    params = dict(alpha=0.5, block_penalty=(1.0, 1e4))
    whole = _two_blocks(**params).fit(X, y)
    stream = _two_blocks(**params)
    for rows in np.array_split(np.arange(len(y)), 3):
        stream.partial_fit(X[rows], y[rows])
    np.testing.assert_allclose(stream.coef_, whole.coef_, rtol=1e-8, atol=1e-12)


def test_bad_block_penalties_are_named_before_anything_is_fitted(noisy_surface):
    X, y = noisy_surface
    model = _two_blocks(alpha=0.5).fit(X, y)
    coef = model.coef_.copy()
    for params, match in [
        ({"block_penalty": (1.0,)}, "one positive factor per block"),
        ({"block_penalty": (1.0, 0.0)}, "one positive factor per block"),
        ({"block_penalty": (1.0, 2.0), "solver": "sgd"}, "closed-form solver"),
    ]:
        with pytest.raises(ValueError, match=match):
            model.set_params(**params).fit(X, y)
        np.testing.assert_array_equal(model.coef_, coef)


# -- the Fourier backend ---------------------------------------------------------


finufft = pytest.importorskip("finufft")


@pytest.mark.slow
@pytest.mark.parametrize("activation", ["sin", "cos"])
def test_nufft_backend_gives_the_direct_model(noisy_surface, activation):
    X, y = noisy_surface
    params = dict(n_components=300, activation=activation, random_state=0)
    direct = RMRegressor(algorithm="direct", **params).fit(X, y)
    nufft = RMRegressor(algorithm="nufft", **params).fit(X, y)
    assert nufft.alpha_ == pytest.approx(direct.alpha_, rel=1e-12)
    assert nufft.weight_scale_ == direct.weight_scale_
    scale = np.abs(direct.coef_).max()
    np.testing.assert_allclose(nufft.coef_, direct.coef_, rtol=1e-8, atol=1e-8 * scale)
    np.testing.assert_allclose(
        nufft.predict(X), direct.predict(X), atol=1e-9 * np.ptp(y)
    )
    # Predictions by nufft too, at many points.
    many = np.tile(X, (10, 1))
    np.testing.assert_allclose(
        nufft.predict(many), direct.predict(many), atol=1e-9 * np.ptp(y)
    )


def test_nufft_backend_gives_the_direct_multi_scale_model(noisy_surface):
    X, y = noisy_surface
    params = dict(
        n_components=(50, 150),
        weight_scale=(1.0, 6.0),
        block_penalty=(1.0, 1e3),
        random_state=0,
    )
    direct = RMRegressor(algorithm="direct", **params).fit(X, y)
    nufft = RMRegressor(algorithm="nufft", **params).fit(X, y)
    assert nufft.alpha_ == pytest.approx(direct.alpha_, rel=1e-10)
    np.testing.assert_allclose(
        nufft.predict(X), direct.predict(X), atol=1e-9 * np.ptp(y)
    )


def test_nufft_serves_partial_fit_cv_folds_and_bagging(noisy_surface):
    from rmr_sklearn import BaggedRMR, RMRegressorCV

    X, y = noisy_surface
    fixed = dict(n_components=120, weight_scale=8.0, alpha=1.0, random_state=0)
    for algorithm in ("direct", "nufft"):
        stream = RMRegressor(algorithm=algorithm, standardize=False, **fixed)
        for rows in np.array_split(np.arange(len(y)), 3):
            stream.partial_fit(X[rows] / 1000, y[rows])
        if algorithm == "direct":
            reference_stream = stream.predict(X / 1000)
        else:
            np.testing.assert_allclose(
                stream.predict(X / 1000), reference_stream, rtol=1e-9
            )
    search = dict(
        n_components=[40, 120],
        alphas=[0.1, 10.0],
        weight_scales=[4.0, 8.0],
        cv=3,
        random_state=0,
    )
    direct_cv = RMRegressorCV(algorithm="direct", **search).fit(X, y)
    nufft_cv = RMRegressorCV(algorithm="nufft", **search).fit(X, y)
    np.testing.assert_allclose(
        nufft_cv.cv_results_["mean_test_score"],
        direct_cv.cv_results_["mean_test_score"],
        rtol=1e-9,
    )
    bagged = [
        BaggedRMR(
            RMRegressor(algorithm=algorithm, **fixed), n_estimators=3, random_state=0
        )
        .fit(X, y)
        .predict(X)
        for algorithm in ("direct", "nufft")
    ]
    # Relative to the largest prediction: one near zero differs by 2e-12.
    np.testing.assert_allclose(
        bagged[1], bagged[0], rtol=0, atol=1e-9 * np.abs(bagged[0]).max()
    )


def test_nufft_needs_a_sin_or_cos_mapping_and_finufft(data, monkeypatch):
    X, y = data
    with pytest.raises(ValueError, match="algorithm='nufft' computes sin and cos"):
        small_model(activation="tanh", algorithm="nufft").fit(X, y)
    import builtins

    real_import = builtins.__import__

    def without_finufft(name, *args, **kwargs):
        if name == "finufft":
            raise ImportError("No module named 'finufft'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", without_finufft)
    with pytest.raises(ImportError, match=r'pip install "rmr_sklearn\[fast\]"'):
        small_model(algorithm="nufft").fit(X, y)
    # auto falls back to direct.
    small_model(algorithm="auto").fit(np.tile(X, (50, 1)), np.tile(y, 50))


def test_a_model_saved_by_version_0_2_loads_and_predicts(data):
    # rmr_sklearn 0.2 kept the fitted model in attributes of the estimator.
    X, y = data
    model = small_model().fit(X, y)
    state = {
        name: value for name, value in model.__getstate__().items() if name != "_fitted"
    }
    state.update(
        mapping_=model.mapping_,
        coef_=model.coef_.copy(),
        intercept_=model.intercept_,
        alpha_=model.alpha_,
        weight_scale_=model.weight_scale_,
        n_iter_=1,
        domain_=model.domain_,
        stats_=model.stats_,
        _coverage=Domain.of_points(X).coverage,
        _single_target=True,
        _fit_intercept=True,
        _fitted_penalty_weights=None,
    )
    old = RMRegressor.__new__(RMRegressor)
    old.__setstate__(state)
    np.testing.assert_array_equal(old.predict(X), model.predict(X))
    np.testing.assert_array_equal(
        old.predict(X, return_std=True)[1], model.predict(X, return_std=True)[1]
    )
    old.partial_fit(X, y)
