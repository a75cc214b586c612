"""Dask: RMRegressor and BaggedRMR on dask arrays, and the joblib dask backend."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")

from joblib import parallel_config  # noqa: E402
from sklearn.base import clone  # noqa: E402
from sklearn.model_selection import ShuffleSplit  # noqa: E402

from rmr_sklearn import BaggedRMR, BlockKFold, RMRegressor, RMRegressorCV  # noqa: E402

MEMBER_PARAMS = {"n_components": 60, "weight_scale": 1.5, "alpha": 1e-2}


def _model(**params):
    return RMRegressor(**{**MEMBER_PARAMS, **params})


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=False,  # in-process workers: no network at all
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


@pytest.fixture
def data():
    rng = np.random.RandomState(0)
    X = rng.uniform(-3, 3, size=(2_000, 2)) * [1.0, 40.0] + [5e5, 0.0]
    y = np.sin(X[:, 0] - 5e5) * np.cos(X[:, 1] / 40.0) + 0.05 * rng.randn(2_000)
    Y = np.column_stack([y, X[:, 1] / 40.0])
    sample_weight = rng.uniform(0.5, 2.0, size=2_000)
    return X, Y, sample_weight


def _as_dask(*arrays, rows=450):
    return [da.from_array(a, chunks=(rows,) + a.shape[1:]) for a in arrays]


@pytest.fixture
def no_gather(monkeypatch):
    """Fail any attempt to turn a dask array into a numpy array on the client."""

    def refuse(self, *args, **kwargs):
        raise AssertionError("a dask array was gathered to the client")

    monkeypatch.setattr(da.Array, "__array__", refuse)


def test_rmregressor_on_dask_arrays_equals_numpy_fit(client, data, no_gather):
    X, Y, sample_weight = data
    numpy_fit = _model(random_state=0).fit(X, Y, sample_weight=sample_weight)
    dask_fit = _model(random_state=0).fit(*_as_dask(X, Y, sample_weight))
    assert dask_fit.n_features_in_ == 2
    assert_allclose(dask_fit.mapping_.mean_, numpy_fit.mapping_.mean_, rtol=1e-12)
    assert_allclose(dask_fit.mapping_.scale_, numpy_fit.mapping_.scale_, rtol=1e-10)
    assert_allclose(dask_fit.predict(X), numpy_fit.predict(X), rtol=1e-8, atol=1e-10)
    # Sums of many products of sines whose phases differ by rounding.
    gram = numpy_fit.stats_.gram
    assert_allclose(dask_fit.stats_.gram, gram, atol=1e-8 * np.abs(gram).max())


@pytest.mark.parametrize("algorithm", ["direct", "nufft"])
@pytest.mark.parametrize("weighted", [False, True])
def test_dask_fit_with_an_empty_row_chunk_equals_numpy_fit(
    client, data, algorithm, weighted
):
    # Boolean indexing can leave a chunk without rows: its statistics are
    # zero, and the fit is that of the remaining rows.
    if algorithm == "nufft":
        pytest.importorskip("finufft")
    X, Y, sample_weight = data
    # Near the origin: at UTM-like magnitudes the moments' summation orders
    # alone move the coefficients by about 1e-10.
    X = X - [5e5, 0.0]
    keep = np.arange(len(X)) >= 450  # all of the first chunk's rows go
    X_dask, y_dask, w_dask, keep_dask = _as_dask(X, Y[:, 0], sample_weight, keep)
    X_dask, y_dask, w_dask = (a[keep_dask] for a in (X_dask, y_dask, w_dask))
    for array in (X_dask, y_dask, w_dask):
        array.compute_chunk_sizes()
    assert X_dask.chunks[0][0] == 0 and all(X_dask.chunks[0][1:])
    params = {
        "n_components": 20,
        "weight_scale": 1.0,
        "alpha": 1.0,
        "algorithm": algorithm,
        "random_state": 0,
    }
    weights = {"sample_weight": sample_weight[keep]} if weighted else {}
    numpy_fit = RMRegressor(**params).fit(X[keep], Y[keep, 0], **weights)
    weights = {"sample_weight": w_dask} if weighted else {}
    dask_fit = RMRegressor(**params).fit(X_dask, y_dask, **weights)
    assert_allclose(dask_fit.coef_, numpy_fit.coef_, rtol=0, atol=1e-10)
    assert_allclose(dask_fit.intercept_, numpy_fit.intercept_, rtol=0, atol=1e-10)
    # ... and its predictions are none.
    mean, std = dask_fit.predict(X_dask, return_std=True)
    assert mean.chunks == std.chunks == (X_dask.chunks[0],)
    expected_mean, expected_std = numpy_fit.predict(X[keep], return_std=True)
    assert_allclose(mean.compute(), expected_mean, rtol=0, atol=1e-9)
    assert_allclose(std.compute(), expected_std, rtol=1e-8)


def test_dask_domain_leaves_out_rows_of_zero_weight(client, data):
    # As the numpy fit, which leaves those rows out: the box and coverage of
    # a fit and of a later batch (computed on the workers) are those of the
    # rows of positive weight.
    X, Y, sample_weight = data
    sample_weight = np.where(X[:, 1] < 0, 0.0, sample_weight)
    numpy_fit = _model().fit(X, Y, sample_weight=sample_weight)
    dask_fit = _model().fit(*_as_dask(X, Y, sample_weight))
    batches = [slice(0, 1000), slice(1000, None)]
    numpy_stream, dask_stream = _model(), _model()
    for rows in batches:
        numpy_stream.partial_fit(X[rows], Y[rows], sample_weight=sample_weight[rows])
        dask_stream.partial_fit(*_as_dask(X[rows], Y[rows], sample_weight[rows]))
    xs = np.linspace(5e5 - 3, 5e5 + 3, 7)
    ys = np.linspace(-120, 120, 9)
    for dask_model, numpy_model in ((dask_fit, numpy_fit), (dask_stream, numpy_stream)):
        assert_array_equal(dask_model.domain_, numpy_model.domain_)
        assert dask_model.domain_[1, 0] >= 0
        masked = np.isnan(dask_model.predict_grid(xs, ys, mask_distance=10.0))
        assert_array_equal(
            masked, np.isnan(numpy_model.predict_grid(xs, ys, mask_distance=10.0))
        )
        # (targets, y, x): the rows of negative y had no weight.
        assert masked[:, ys < -20].all() and not masked[:, ys > 20].any()


def test_nufft_stats_of_a_dask_chunk_stream_its_rows(client, data, monkeypatch):
    # Each chunk's statistics come from the numpy backend, which takes the
    # rows of a chunk larger than its own chunks in several transforms.
    finufft = pytest.importorskip("finufft")
    from rmr_sklearn import _fourier

    points, setpts = [], finufft.Plan.setpts

    def spy(self, x=None, *args, **kwargs):
        points.append(len(x))
        return setpts(self, x, *args, **kwargs)

    monkeypatch.setattr(finufft.Plan, "setpts", spy)
    monkeypatch.setattr(_fourier, "_CHUNK_POINTS", 128, raising=False)
    monkeypatch.setattr(_fourier, "_CHUNK_POINTS_PER_FREQUENCY", 0, raising=False)
    X, Y, sample_weight = data
    X = X - [5e5, 0.0]  # see test_dask_fit_with_an_empty_row_chunk_...
    params = {"weight_scale": 1.0, "alpha": 1.0, "algorithm": "nufft"}
    model = _model(**params, n_components=20, random_state=0)
    numpy_fit = clone(model).fit(X, Y, sample_weight=sample_weight)
    dask_fit = clone(model).fit(*_as_dask(X, Y, sample_weight))  # 450-row chunks
    assert points and max(points) <= 128
    assert_allclose(dask_fit.coef_, numpy_fit.coef_, rtol=0, atol=1e-10)


def test_dask_fit_with_numpy_targets_and_float32(client, data):
    X, Y, _ = data
    X32 = (X - X.mean(axis=0)).astype(np.float32)
    numpy_fit = _model(random_state=0).fit(X32, Y[:, 0])
    (X32_dask,) = _as_dask(X32)
    dask_fit = _model(random_state=0).fit(X32_dask, Y[:, 0])
    assert np.ndim(dask_fit.intercept_) == 0
    assert_allclose(dask_fit.predict(X32), numpy_fit.predict(X32), rtol=1e-5, atol=1e-5)


def test_dask_fit_runs_on_the_workers(client, data):
    X, Y, _ = data
    with distributed.get_task_stream(client) as tasks:
        _model(random_state=0).fit(*_as_dask(X, Y))
    names = {str(task["key"]) for task in tasks.data}
    assert any("_chunk_stats" in name for name in names)
    assert any("_add_parts" in name for name in names)


@pytest.mark.parametrize("combine", ["average", "pooled"])
def test_bagged_on_dask_arrays_equals_numpy_fit(client, data, no_gather, combine):
    X, Y, sample_weight = data
    params = {"n_estimators": 3, "combine": combine, "random_state": 0}
    numpy_fit = BaggedRMR(_model(), **params).fit(X, Y, sample_weight=sample_weight)
    dask_fit = BaggedRMR(_model(), **params).fit(*_as_dask(X, Y, sample_weight))
    assert_allclose(dask_fit.predict(X), numpy_fit.predict(X), rtol=1e-8, atol=1e-10)
    if combine == "average":
        assert_allclose(
            dask_fit.estimators_coef_, numpy_fit.estimators_coef_, rtol=1e-6, atol=1e-8
        )
    for rows, numpy_rows in zip(
        dask_fit.estimators_samples_, numpy_fit.estimators_samples_, strict=True
    ):
        assert_allclose(rows, numpy_rows)


@pytest.mark.parametrize("n_estimators", [3, 5])
def test_bagged_dask_members_choose_the_numpy_auto_penalties(
    client, data, n_estimators
):
    # Each member's "auto" penalty is scored on the rows a numpy member
    # picks from its own (by GCV alone, on the statistics, they differed).
    X, Y, sample_weight = data
    model = BaggedRMR(
        RMRegressor(n_components=60), n_estimators=n_estimators, random_state=0
    )
    numpy_fit = clone(model).fit(X, Y, sample_weight=sample_weight)
    dask_fit = clone(model).fit(*_as_dask(X, Y, sample_weight))
    assert_allclose(dask_fit.estimators_alpha_, numpy_fit.estimators_alpha_, rtol=1e-9)
    assert_allclose(dask_fit.coef_, numpy_fit.coef_, rtol=1e-7, atol=1e-9)


def test_bagged_dask_split_is_the_numpy_split_of_the_rows_values(
    client, data, no_gather
):
    """The hashes are summed chunk by chunk on the workers, float32 rows and
    chunks of copies and of zero weight included."""
    X, Y, sample_weight = data
    copies = np.r_[np.arange(2000), np.arange(300)]
    X, Y = X[copies].astype(np.float32), Y[copies]
    sample_weight = np.r_[sample_weight, np.zeros(300)]
    params = {"n_estimators": 4, "random_state": 0}
    numpy_fit = BaggedRMR(_model(), **params).fit(X, Y, sample_weight=sample_weight)
    dask_fit = BaggedRMR(_model(), **params).fit(
        *_as_dask(X, Y, sample_weight, rows=300)
    )
    for rows, numpy_rows in zip(
        dask_fit.estimators_samples_, numpy_fit.estimators_samples_, strict=True
    ):
        assert_array_equal(rows, numpy_rows)
    # A copy goes with its row.
    labels = np.empty(len(copies), dtype=int)
    for k, rows in enumerate(dask_fit.estimators_samples_):
        labels[rows] = k
    assert_array_equal(labels[2000:], labels[:300])
    assert_allclose(
        dask_fit.estimators_coef_, numpy_fit.estimators_coef_, rtol=1e-4, atol=1e-5
    )


def test_bagged_under_the_joblib_dask_backend(client, data):
    X, Y, _ = data
    bagged = BaggedRMR(_model(), n_estimators=4, n_jobs=2, random_state=0)
    local = bagged.fit(X, Y).predict(X)
    with distributed.get_task_stream(client) as tasks, parallel_config(backend="dask"):
        distributed_fit = bagged.fit(X, Y).predict(X)
    member_tasks = [task for task in tasks.data if "fit_member" in str(task["key"])]
    assert len(member_tasks) == 4
    assert_allclose(distributed_fit, local, rtol=1e-10)


def _error(func):
    with pytest.raises(ValueError) as info:
        func()
    return str(info.value)


@pytest.mark.parametrize(
    "case",
    [
        "nan_X",
        "inf_X",
        "nan_y",
        "nan_weight",
        "inf_weight",
        "negative_weight",
        "zero_weights",
        "one_row",
    ],
)
def test_dask_input_errors_are_the_numpy_errors_word_for_word(client, data, case):
    X, Y, sample_weight = data
    X, Y, sample_weight = X.copy(), Y.copy(), sample_weight.copy()
    if case == "nan_X":
        X[1234, 1] = np.nan
    elif case == "inf_X":
        X[3, 0] = np.inf
    elif case == "nan_y":
        Y[1500, 0] = np.nan
    elif case == "nan_weight":
        sample_weight[700] = np.nan
    elif case == "inf_weight":
        sample_weight[10] = np.inf
    elif case == "negative_weight":
        sample_weight[5] = -1.0
    elif case == "zero_weights":
        sample_weight[:] = 0.0
    else:
        X, Y, sample_weight = X[:1], Y[:1], sample_weight[:1]
    expected = _error(lambda: _model().fit(X, Y, sample_weight=sample_weight))
    assert _error(lambda: _model().fit(*_as_dask(X, Y, sample_weight))) == expected
    model = _model().fit(*data[:2])
    if case != "one_row":
        assert _error(
            lambda: model.partial_fit(*_as_dask(X, Y, sample_weight))
        ) == _error(lambda: model.partial_fit(X, Y, sample_weight=sample_weight))


def test_dask_shape_errors(client, data):
    X, Y, _ = data
    with pytest.raises(ValueError, match="y has 1999 rows but X has 2000"):
        _model().fit(*_as_dask(X, Y[:-1]))
    with pytest.raises(ValueError, match="solver='sgd' .* does not support dask"):
        _model(solver="sgd").fit(*_as_dask(X, Y))
    (X_dask,) = _as_dask(X)
    with pytest.raises(ValueError, match=r"X.compute_chunk_sizes\(\)"):
        _model().fit(X_dask[X_dask[:, 0] > 5e5], Y[:1000])
    with pytest.raises(ValueError, match="at least 2 rows"):
        BaggedRMR(_model(), n_estimators=1500).fit(*_as_dask(X, Y))
    model = _model().fit(X, Y)
    (wide,) = _as_dask(np.ones((10, 3)))
    assert _error(lambda: model.predict(wide)) == _error(
        lambda: model.predict(np.ones((10, 3)))
    )


def test_partial_fit_on_dask_batches_sums_on_the_workers(client, data, no_gather):
    X, Y, sample_weight = data
    streamed = _model(standardize=False, random_state=0)
    for rows in np.array_split(np.arange(2000), 3):
        streamed.partial_fit(*_as_dask(X[rows], Y[rows], sample_weight[rows]))
    whole = _model(standardize=False, random_state=0)
    whole.fit(X, Y, sample_weight=sample_weight)
    assert_allclose(streamed.predict(X), whole.predict(X), rtol=1e-8, atol=1e-10)


def test_predict_on_dask_arrays_is_lazy_and_chunked(client, data, no_gather):
    X, Y, _ = data
    (X_dask,) = _as_dask(X)
    for estimator, target in [(_model(random_state=0), Y), (BaggedRMR(_model()), Y)]:
        estimator.fit(X, target)
        predicted = estimator.predict(X_dask)
        assert isinstance(predicted, da.Array)
        assert predicted.chunks[0] == X_dask.chunks[0]
        assert_allclose(
            predicted.compute(), estimator.predict(X), rtol=1e-12, atol=1e-12
        )
    single = _model(random_state=0).fit(X, Y[:, 0]).predict(X_dask)
    assert single.shape == (2000,)


def test_rmregressorcv_on_dask_arrays_equals_numpy(client, data, no_gather):
    X, Y, sample_weight = data
    params = {
        "n_components": [20, 60],
        "alphas": [1e-3, 1.0],
        "weight_scales": [1.0, 2.0],
        "cv": 3,
        "random_state": 0,
    }
    numpy_fit = RMRegressorCV(**params).fit(X, Y, sample_weight=sample_weight)
    dask_fit = RMRegressorCV(**params).fit(*_as_dask(X, Y, sample_weight))
    assert_allclose(
        dask_fit.cv_results_["mean_test_score"],
        numpy_fit.cv_results_["mean_test_score"],
        rtol=1e-8,
    )
    assert dask_fit.best_params_ == numpy_fit.best_params_
    assert_allclose(dask_fit.predict(X), numpy_fit.predict(X), rtol=1e-8, atol=1e-10)
    with pytest.raises(ValueError, match="cv must partition the rows"):
        RMRegressorCV(**{**params, "cv": ShuffleSplit(2, random_state=0)}).fit(
            *_as_dask(X, Y)
        )


@pytest.mark.slow
def test_processes_cluster(data):
    """Tasks and the mapping travel between processes (pickled) too."""
    X, Y, _ = data
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
            # The scheduler's HTTP endpoints: loopback, any free port.
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        ) as cluster,
        distributed.Client(cluster),
    ):
        dask_fit = BaggedRMR(_model(), n_estimators=2, combine="pooled", random_state=0)
        dask_fit.fit(*_as_dask(X, Y))
    numpy_fit = _model(random_state=0).fit(X, Y)
    assert_allclose(dask_fit.predict(X), numpy_fit.predict(X), rtol=1e-8, atol=1e-10)


def test_rmregressorcv_block_folds_with_gap_tolerance_on_dask_arrays(client, data):
    X, Y, _ = data
    params = {
        "n_components": [20, 60],
        "alphas": [1e-3, 1.0],
        "weight_scales": [1.0, 2.0],
        "cv": BlockKFold(shape=6, random_state=0, test_blocks="interior"),
        "random_state": 0,
    }
    # A single target: dask keeps it 1-d.
    numpy_fit = RMRegressorCV(**params).fit(X, Y[:, 0])
    dask_fit = RMRegressorCV(**params).fit(*_as_dask(X, Y[:, 0]))
    assert numpy_fit.gap_tolerance_ == dask_fit.gap_tolerance_ == 0.02
    for key in ("mean_test_score", "mean_gap_rmse"):
        assert_allclose(
            dask_fit.cv_results_[key], numpy_fit.cv_results_[key], rtol=1e-8
        )
    assert dask_fit.best_params_ == numpy_fit.best_params_


def test_predict_far_outside_the_domain_warns_for_dask_as_for_numpy(data):
    X, Y, _ = data
    model = _model().fit(X, Y[:, 0])
    far = X + 10 * np.ptp(X, axis=0)
    with pytest.warns(
        UserWarning, match="outside the training domain"
    ) as numpy_warning:
        model.predict(far)
    with pytest.warns(UserWarning, match="outside the training domain") as dask_warning:
        model.predict(da.from_array(far, chunks=(450, 2)))
    assert str(dask_warning[0].message) == str(numpy_warning[0].message)


def _tiled(**params):
    from rmr_sklearn import TiledRMR

    # 2 x 2 tiles of 40 features: a tile's sample (320 rows) is smaller than
    # its rows (about 500), so the tiles' statistics are summed chunk by chunk.
    tile = RMRegressor(n_components=40, random_state=0, **params)
    return TiledRMR(tile, tile_size=[3.0, 120.0], random_state=0)


def _assert_same_tiled(left, right, *, same_raster=True):
    assert left.tiling_.shape == right.tiling_.shape
    if same_raster:  # the hole fill, from the cells' sums of the chunks
        assert_allclose(left.hole_fill_.values, right.hole_fill_.values, rtol=1e-6)
    for a, b in zip(left.tiles_, right.tiles_, strict=True):
        assert a.weight_scale_ == b.weight_scale_
        assert_allclose(a.alpha_, b.alpha_, rtol=1e-9)
        scale = np.abs(a.coef_).max()
        assert_allclose(a.coef_, b.coef_, rtol=0, atol=1e-9 * scale)
        assert_allclose(a.intercept_, b.intercept_, atol=1e-9 * scale)


@pytest.mark.parametrize("weighted", [False, True])
def test_tiled_on_dask_arrays_equals_numpy_fit(client, data, no_gather, weighted):
    X, Y, sample_weight = data
    weights = sample_weight.copy() if weighted else None
    if weighted:
        weights[:100] = 0.0
    numpy_fit = _tiled().fit(X, Y, sample_weight=weights)
    arrays = _as_dask(X, Y) + ([] if weights is None else _as_dask(weights))
    dask_fit = _tiled().fit(*arrays)
    assert numpy_fit.tiling_.shape == (2, 2) and numpy_fit.coarse_ is None
    _assert_same_tiled(numpy_fit, dask_fit)
    assert_allclose(dask_fit.domain_, numpy_fit.domain_)


def test_tiled_dask_tiles_are_summed_on_the_workers(client, data):
    X, Y, _ = data
    with distributed.get_task_stream(client) as tasks:
        _tiled().fit(*_as_dask(X, Y[:, 0]))
    names = {str(task["key"]) for task in tasks.data}
    assert any("_chunk_stats" in name for name in names)
    assert any("add_tile_stats" in name for name in names)


@pytest.mark.filterwarnings("error:This partial_fit batch has rows outside")
def test_tiled_partial_fit_on_dask_batches_equals_numpy(client, data, no_gather):
    X, Y, sample_weight = data
    bounds = [[X[:, 0].min(), X[:, 0].max()], [X[:, 1].min(), X[:, 1].max()]]
    fixed = {"weight_scale": 2.0, "alpha": 1e-3, "input_bounds": bounds}
    numpy_stream, dask_stream = _tiled(**fixed), _tiled(**fixed)
    for rows in np.array_split(np.arange(2000), 3):
        numpy_stream.partial_fit(X[rows], Y[rows], sample_weight[rows])
        dask_stream.partial_fit(*_as_dask(X[rows], Y[rows], sample_weight[rows]))
    _assert_same_tiled(numpy_stream, dask_stream)
    # A later dask batch's box is its columns' (min, max), as numpy's.
    assert_allclose(dask_stream.domain_, numpy_stream.domain_)
    whole = _tiled(**fixed).fit(X, Y, sample_weight=sample_weight)
    # The stream's coverage raster grew with its batches' boxes.
    _assert_same_tiled(whole, dask_stream, same_raster=False)
