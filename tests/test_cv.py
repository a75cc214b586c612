"""Tests of RMRegressorCV, the per-group statistics and the ridge path."""

import pickle
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.linalg import LinAlgWarning
from sklearn.exceptions import NotFittedError
from sklearn.model_selection import (
    GridSearchCV,
    KFold,
    LeaveOneGroupOut,
    ParameterGrid,
    RepeatedKFold,
    ShuffleSplit,
)

from rmr_sklearn import BlockKFold, RMRegressor, RMRegressorCV
from rmr_sklearn import _mapping as mapping_module
from rmr_sklearn.datasets import load_jacksboro_dem

# Raw coordinates in km (standardize=False); weight scales to suit them.
GRID = {"n_components": [20, 60, 120], "alphas": [1e-4, 1e-1, 10.0]}
RAW_SCALES = [0.15, 0.4]


def _dem(n_samples=600, seed=0):
    """A random subsample of the Jacksboro DEM, coordinates in km."""
    dem = load_jacksboro_dem()
    rows = np.random.RandomState(seed).choice(dem.target.size, n_samples, False)
    return dem.data[rows] / 1000.0, dem.target[rows]


def _planet(data, n_samples=2000):
    """A random subsample of the planet points."""
    rows = np.random.RandomState(0).choice(data.target.size, n_samples, False)
    return data.data[rows], data.target[rows]


def _grid_search(grid, weight_scales, cv, scoring, **params):
    """GridSearchCV over RMRegressor on the same grid."""
    param_grid = {
        "n_components": grid["n_components"],
        "alpha": grid["alphas"],
        "weight_scale": weight_scales,
    }
    return GridSearchCV(
        RMRegressor(random_state=0, **params), param_grid, cv=cv, scoring=scoring
    )


def _assert_same_scores(search, reference, rtol, kinds=("test",)):
    assert search.cv_results_["params"] == reference.cv_results_["params"]
    for kind in kinds:
        for k in range(search.n_splits_):
            key = f"split{k}_{kind}_score"
            assert_allclose(search.cv_results_[key], reference.cv_results_[key], rtol)


# -- exactness against GridSearchCV --------------------------------------------


@pytest.mark.parametrize(
    "dataset, weight_scales",
    [("dem", RAW_SCALES), ("planet", [1.0, 3.0])],
)
@pytest.mark.parametrize("scoring", ["neg_mean_squared_error", "r2"])
def test_scores_equal_grid_search_without_standardization(
    dataset, weight_scales, scoring, request
):
    if dataset == "dem":
        X, y = _dem()
    else:
        X, y = _planet(request.getfixturevalue("planet"))
    cv = KFold(5, shuffle=True, random_state=0)
    search = RMRegressorCV(
        **GRID,
        weight_scales=weight_scales,
        standardize=False,
        cv=cv,
        scoring=scoring,
        random_state=0,
    ).fit(X, y)
    reference = _grid_search(GRID, weight_scales, cv, scoring, standardize=False)
    reference.fit(X, y)
    _assert_same_scores(search, reference, rtol=1e-6)
    assert_array_equal(
        search.cv_results_["rank_test_score"], reference.cv_results_["rank_test_score"]
    )
    assert search.best_params_ == reference.best_params_
    assert search.best_score_ == pytest.approx(reference.best_score_, rel=1e-6)


def test_standardized_scores_within_two_percent_of_grid_search():
    # The search standardises once with all rows, GridSearchCV per training fold.
    # Per-fold standardisation moves high-frequency features by a fraction of
    # a radian on small folds, hence 1500 rows. (The paper's draw, whose
    # phases grow with the scale like the weights, as the bound was set for.)
    X, y = _dem(1500)
    X = X * 1000.0 + 5e5  # raw metres at UTM-like magnitudes
    cv = KFold(5, shuffle=True, random_state=0)
    scales = [2.0, 6.0]
    search = RMRegressorCV(
        **GRID,
        weight_scales=scales,
        bias_distribution="scaled",
        cv=cv,
        random_state=0,
    )
    reference = _grid_search(
        GRID, scales, cv, "neg_mean_squared_error", bias_distribution="scaled"
    )
    _assert_same_scores(search.fit(X, y), reference.fit(X, y), rtol=0.02)
    assert search.best_params_ == reference.best_params_


@pytest.mark.parametrize(
    "cv",
    [
        ShuffleSplit(n_splits=3, train_size=0.5, test_size=0.3, random_state=0),
        RepeatedKFold(n_splits=3, n_repeats=2, random_state=0),
    ],
    ids=["ShuffleSplit", "RepeatedKFold"],
)
def test_non_partition_splits_equal_grid_search(cv, monkeypatch):
    X, y = _dem(400)

    def refuse(*args, **kwargs):
        raise AssertionError("these splits are not a partition of the rows")

    monkeypatch.setattr("rmr_sklearn._engine.accumulate_group_stats", refuse)
    search = RMRegressorCV(
        **GRID,
        weight_scales=RAW_SCALES[:1],
        standardize=False,
        cv=cv,
        return_train_score=True,
        random_state=0,
    ).fit(X, y)
    reference = _grid_search(
        GRID, RAW_SCALES[:1], cv, "neg_mean_squared_error", standardize=False
    )
    reference.set_params(return_train_score=True).fit(X, y)
    _assert_same_scores(search, reference, rtol=1e-6, kinds=("test", "train"))


def test_multioutput_no_intercept_and_train_scores_equal_grid_search():
    X, y = _dem(500)
    Y = np.column_stack([y, 0.01 * y**1.5])
    cv = KFold(4)
    grid = {"n_components": [30, 90], "alphas": [1e-3, 1.0]}
    search = RMRegressorCV(
        **grid,
        weight_scales=RAW_SCALES,
        standardize=False,
        fit_intercept=False,
        cv=cv,
        scoring="r2",
        return_train_score=True,
        random_state=0,
    ).fit(X, Y)
    reference = _grid_search(
        grid, RAW_SCALES, cv, "r2", standardize=False, fit_intercept=False
    )
    reference.set_params(return_train_score=True).fit(X, Y)
    _assert_same_scores(search, reference, rtol=1e-6, kinds=("test", "train"))
    assert search.predict(X).shape == Y.shape


def test_weighted_scores_equal_scores_of_repeated_rows():
    X, y = _dem(300)
    weights = np.random.RandomState(1).randint(0, 4, size=y.size)
    groups = np.arange(y.size) % 3
    params = dict(**GRID, weight_scales=RAW_SCALES, standardize=True, random_state=0)
    weighted = RMRegressorCV(cv=LeaveOneGroupOut(), **params)
    weighted.fit(X, y, sample_weight=weights, groups=groups)
    repeated = RMRegressorCV(cv=LeaveOneGroupOut(), **params).fit(
        X.repeat(weights, axis=0), y.repeat(weights), groups=groups.repeat(weights)
    )
    _assert_same_scores(weighted, repeated, rtol=1e-6)
    assert_allclose(weighted.predict(X), repeated.predict(X), rtol=1e-6)


# -- one pass, refit, results ------------------------------------------------


@pytest.fixture
def mapped_rows(monkeypatch):
    """The row counts of every call that maps rows, in a list."""
    mapped = []
    original = mapping_module.map_features

    def counting_map(X, *args):
        mapped.append(X.shape[0])
        return original(X, *args)

    monkeypatch.setattr(mapping_module, "map_features", counting_map)
    return mapped


def test_one_pass_over_the_data_per_weight_scale(mapped_rows):
    X, y = _dem(300)
    mapped = mapped_rows
    RMRegressorCV(**GRID, weight_scales=[0.1, 0.2, 0.4], cv=5, random_state=0).fit(X, y)
    # Every row mapped once per weight scale: folds, total and refit included.
    assert sum(mapped) == 3 * y.size


@pytest.mark.parametrize("random_state", [0, None, np.random.RandomState(3)])
def test_refit_is_the_best_rmregressor_fitted_on_all_rows(random_state):
    X, y = _dem(400)
    search = RMRegressorCV(
        **GRID, weight_scales=RAW_SCALES, standardize=False, random_state=random_state
    ).fit(X, y)
    best = search.best_estimator_
    assert isinstance(best.random_state, int)
    assert best.get_params()["n_components"] == search.n_components_
    assert (search.n_components_, search.alpha_, search.weight_scale_) == (
        search.best_params_["n_components"],
        search.best_params_["alpha"],
        search.best_params_["weight_scale"],
    )
    # The refit solved the search's statistics; a fresh fit of its parameters
    # (same seed, so the same nested mapping) gives the same model.
    fresh = RMRegressor(**best.get_params()).fit(X, y)
    assert_allclose(search.mapping_.weights_, fresh.mapping_.weights_)
    # The two sum their statistics in different orders (folds, threads): the
    # coefficients, up to 2.8e3 on raw coordinates, differ by rounding times
    # the system's condition (over 40 seeds at most 7.7e-10 of the largest; a
    # CI run's seed 6.6e-6 on one of 4.58, 1.4e-6 of its own).
    scale = np.abs(fresh.coef_).max()
    assert_allclose(search.coef_, fresh.coef_, rtol=1e-6, atol=1e-7 * scale)
    assert_allclose(search.predict(X), fresh.predict(X), rtol=1e-8)
    # best_params_ are RMRegressor parameters.
    if random_state == 0:
        reference = RMRegressor(
            **search.best_params_, standardize=False, random_state=0
        )
        assert_allclose(search.predict(X), reference.fit(X, y).predict(X), rtol=1e-8)


def test_cv_results_layout_matches_parameter_grid():
    X, y = _dem(300)
    search = RMRegressorCV(
        n_components=[60, 20], alphas=[1.0, 1e-3], weight_scales=[0.4, 0.1], cv=3
    ).fit(X, y)
    results = search.cv_results_
    expected = list(
        ParameterGrid(
            {"n_components": [60, 20], "alpha": [1.0, 1e-3], "weight_scale": [0.4, 0.1]}
        )
    )
    assert results["params"] == expected
    for name in ("alpha", "n_components", "weight_scale"):
        column = results[f"param_{name}"]
        assert isinstance(column, np.ma.MaskedArray)
        assert column.tolist() == [p[name] for p in expected]
    split_scores = np.array([results[f"split{k}_test_score"] for k in range(3)])
    assert_allclose(results["mean_test_score"], split_scores.mean(axis=0))
    assert_allclose(results["std_test_score"], split_scores.std(axis=0))
    best = np.flatnonzero(results["rank_test_score"] == 1)[0]
    assert results["mean_test_score"][best] == results["mean_test_score"].max()
    assert search.best_index_ == best
    assert search.best_score_ == results["mean_test_score"].max()
    assert "mean_train_score" not in results


def test_refit_false_keeps_only_the_search():
    X, y = _dem(200)
    search = RMRegressorCV(**GRID, weight_scales=RAW_SCALES, refit=False).fit(X, y)
    assert "best_params_" in vars(search) and "coef_" not in vars(search)
    with pytest.raises(NotFittedError, match="refit=False"):
        search.predict(X)
    # Refitting with refit=True after a refit=False fit, and the reverse, leaves
    # no stale model behind.
    search.set_params(refit=True).fit(X, y)
    search.set_params(refit=False).fit(X, y)
    assert "best_estimator_" not in vars(search)


def test_refit_false_after_refit_true_keeps_nothing_of_the_old_model():
    X, y = _dem(200)
    search = RMRegressorCV(**GRID, weight_scales=RAW_SCALES, random_state=0)
    search.fit(X, y)
    assert hasattr(search, "stats_") and hasattr(search, "domain_")
    search.set_params(refit=False).fit(X, y)
    for name in ("stats_", "domain_", "coef_", "mapping_"):
        assert not hasattr(search, name), name


@pytest.mark.parametrize(
    "call",
    [
        lambda search, X: search.predict(X),
        lambda search, X: search.predict(X, return_std=True),
        lambda search, X: search.predict_grid(X[:3, 0], X[:3, 1]),
        lambda search, X: search.compact(),
    ],
    ids=["predict", "return_std", "predict_grid", "compact"],
)
def test_refit_false_model_methods_say_why_there_is_no_model(call):
    X, y = _dem(200)
    search = RMRegressorCV(**GRID, weight_scales=RAW_SCALES, refit=False).fit(X, y)
    with pytest.raises(NotFittedError, match="refit=False"):
        call(search, X)


def test_best_estimator_owns_the_model_and_the_search_delegates():
    X, y = _dem(300)
    search = RMRegressorCV(**GRID, weight_scales=RAW_SCALES, random_state=0)
    search.fit(X, y)
    best = search.best_estimator_
    assert search.mapping_ is best.mapping_
    assert_array_equal(search.coef_, best.coef_)
    assert_array_equal(search.domain_, best.domain_)
    grid = search.predict_grid(np.linspace(0, 5e3, 4), np.linspace(0, 5e3, 3))
    assert_array_equal(
        grid, best.predict_grid(np.linspace(0, 5e3, 4), np.linspace(0, 5e3, 3))
    )
    assert search.compact() is search and not hasattr(best, "stats_")


def test_float32_input_and_pickle_round_trip():
    X, y = _dem(300)
    search = RMRegressorCV(**GRID, weight_scales=RAW_SCALES, random_state=0)
    scores64 = search.fit(X, y).cv_results_["mean_test_score"]
    scores32 = search.fit(X.astype(np.float32), y).cv_results_["mean_test_score"]
    assert_allclose(scores32, scores64, rtol=1e-3)
    assert search.predict(X.astype(np.float32)).dtype == np.float32
    restored = pickle.loads(pickle.dumps(search))
    assert_array_equal(restored.predict(X), search.predict(X))


def test_singular_systems_fall_back_with_one_warning():
    # More features than training rows and no penalty: every system singular.
    X, y = _dem(60)
    search = RMRegressorCV(
        n_components=[80, 100], alphas=[0.0], weight_scales=[0.3], cv=3
    )
    with pytest.warns(LinAlgWarning) as record:
        search.fit(X, y)
    messages = [str(w.message) for w in record if w.category is LinAlgWarning]
    # One for the whole search (3 splits x 2 n_components), one for the refit.
    assert len(messages) == 2
    assert messages[0].startswith("6 of the 6 ridge systems of the search")
    assert "minimum-norm" in messages[1]
    assert np.isfinite(search.cv_results_["mean_test_score"]).all()


# -- bad input -------------------------------------------------------------------


@pytest.mark.parametrize(
    "params, match",
    [
        ({"n_components": []}, "n_components is empty"),
        ({"n_components": [10, 0]}, "n_components must hold integers > 0; got 0"),
        ({"n_components": [10, 2.5]}, "n_components must hold integers"),
        ({"alphas": [1.0, -1.0]}, "alphas must hold numbers >= 0; got -1.0"),
        ({"alphas": [np.nan]}, "alphas must hold numbers"),
        ({"weight_scales": [0.0]}, "weight_scales must hold numbers > 0"),
    ],
)
def test_bad_grids_are_named(params, match):
    X, y = _dem(100)
    with pytest.raises(ValueError, match=match):
        RMRegressorCV(**params).fit(X, y)


def test_bad_splits_and_weights_are_named():
    X, y = _dem(100)
    rows = np.arange(100)
    with pytest.raises(ValueError, match="Split 1 of cv has an empty test set"):
        RMRegressorCV(
            n_components=10, cv=[(rows[:50], rows[50:]), (rows, rows[:0])]
        ).fit(X, y)
    weights = np.ones(100)
    weights[:20] = 0.0
    with pytest.raises(ValueError, match="test rows of split 0 have zero total"):
        RMRegressorCV(n_components=10, cv=KFold(5)).fit(X, y, sample_weight=weights)


def test_too_large_n_components_is_refused_before_allocating():
    X, y = _dem(100)
    with pytest.raises(MemoryError, match="n_components=3000000.*fewer folds"):
        RMRegressorCV(n_components=[10, 3_000_000]).fit(X, y)


def test_dataframe_names_and_boolean_mask_splits():
    pd = pytest.importorskip("pandas")
    X, y = _dem(200)
    frame = pd.DataFrame(X, columns=["east", "north"])
    folds = list(KFold(4).split(X))
    masks = [
        (np.isin(np.arange(200), tr), np.isin(np.arange(200), te)) for tr, te in folds
    ]
    params = dict(**GRID, weight_scales=RAW_SCALES, random_state=0)
    search = RMRegressorCV(cv=folds, **params).fit(frame, y)
    assert_array_equal(search.feature_names_in_, ["east", "north"])
    assert_array_equal(search.best_estimator_.feature_names_in_, ["east", "north"])
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        predicted = search.predict(frame)
    with_masks = RMRegressorCV(cv=masks, **params).fit(frame, y)
    assert with_masks.cv_results_["params"] == search.cv_results_["params"]
    for k in range(4):
        key = f"split{k}_test_score"
        assert_array_equal(with_masks.cv_results_[key], search.cv_results_[key])
    assert_array_equal(with_masks.predict(frame), predicted)


def test_memory_does_not_grow_with_the_number_of_weight_scales():
    # Only the best scale's total statistics are kept for the refit.
    tracemalloc = pytest.importorskip("tracemalloc")
    X, y = _dem(300)
    peaks = []
    for scales in ([0.1], [0.1, 0.2, 0.3, 0.4]):
        search = RMRegressorCV(n_components=[400], alphas=[1.0], weight_scales=scales)
        tracemalloc.start()
        try:
            search.fit(X, y)
            peaks.append(tracemalloc.get_traced_memory()[1])
        finally:
            tracemalloc.stop()
    gram = 400**2 * 8
    assert peaks[1] < peaks[0] + 1.5 * gram


# -- multi-scale mappings -------------------------------------------------

BLOCKS = (30, 90)
BLOCK_SCALES = [(0.05, 0.3), (0.1, 0.6)]
BLOCK_PENALTIES = [(1.0, 1.0), (1.0, 1e3)]


def test_multi_scale_scores_equal_grid_search():
    X, y = _dem(400)
    cv = KFold(4, shuffle=True, random_state=0)
    search = RMRegressorCV(
        n_components=[BLOCKS],
        alphas=[1e-3, 1.0],
        weight_scales=BLOCK_SCALES,
        block_penalties=BLOCK_PENALTIES,
        standardize=False,
        cv=cv,
        random_state=0,
    ).fit(X, y)
    reference = GridSearchCV(
        RMRegressor(standardize=False, random_state=0),
        {
            "n_components": [BLOCKS],
            "alpha": [1e-3, 1.0],
            "weight_scale": BLOCK_SCALES,
            "block_penalty": BLOCK_PENALTIES,
        },
        cv=cv,
        scoring="neg_mean_squared_error",
    ).fit(X, y)
    _assert_same_scores(search, reference, rtol=1e-6)
    assert search.best_params_ == reference.best_params_
    assert search.block_penalty_ == search.best_params_["block_penalty"]
    assert search.cv_results_["param_block_penalty"].dtype == object
    # The refit is RMRegressor(**best_params_) on all rows.
    fresh = RMRegressor(**search.best_params_, standardize=False, random_state=0)
    assert_allclose(search.predict(X), fresh.fit(X, y).predict(X), rtol=1e-8)
    assert_allclose(
        search.predict(X[:5], return_std=True)[1],
        fresh.predict(X[:5], return_std=True)[1],
        rtol=1e-8,
    )


def test_multi_scale_default_grid_is_one_pass_per_scale(mapped_rows):
    X, y = _dem(300)
    mapped = mapped_rows
    search = RMRegressorCV(n_components=[BLOCKS], cv=3, random_state=0).fit(X, y)
    n_scales = len(set(search.cv_results_["param_weight_scale"]))
    n_penalties = len(set(search.cv_results_["param_block_penalty"]))
    assert (n_scales, n_penalties) == (6, 5)
    assert sum(mapped) == n_scales * y.size
    # Coarse blocks below fine ones; later blocks penalised more.
    coarse, fine = search.weight_scale_
    assert coarse < fine
    assert all(b[0] <= b[1] for b in search.cv_results_["param_block_penalty"])


@pytest.mark.parametrize(
    "params, match",
    [
        ({"n_components": [BLOCKS, (10, 10)]}, "exactly one"),
        ({"n_components": [BLOCKS], "weight_scales": [(1.0,)]}, "one positive number"),
        (
            {"n_components": [BLOCKS], "block_penalties": [(1.0,)]},
            "one positive factor",
        ),
        ({"n_components": [BLOCKS], "block_penalties": [(1.0, -1.0)]}, "positive"),
        ({"n_components": [20, 40], "block_penalties": [(1.0, 2.0)]}, "one block"),
    ],
)
def test_bad_multi_scale_grids_are_named(params, match):
    X, y = _dem(100)
    with pytest.raises(ValueError, match=match):
        RMRegressorCV(**params, cv=3).fit(X, y)


# -- spatial folds with a gap tolerance -------------------------------------


def _block_folds():
    # A seed whose folds choose differently from the random folds on both
    # grids (seed 0's do not on GRID), so that a tolerance can move the choice.
    return BlockKFold(shape=6, random_state=1, test_blocks="interior")


@pytest.mark.slow
@pytest.mark.parametrize("grid", [GRID, {"n_components": [BLOCKS]}])
def test_gap_tolerance_chooses_best_on_blocks_among_good_at_gaps(grid, mapped_rows):
    X, y = _dem(500)
    params = {**grid, "random_state": 0}
    search = RMRegressorCV(**params, cv=_block_folds(), gap_tolerance=0.05).fit(X, y)
    # One pass per weight scale serves both partitions.
    scales = {str(s) for s in search.cv_results_["param_weight_scale"]}
    assert sum(mapped_rows) == len(scales) * y.size
    # The gap folds are the default cv's shuffled folds, scored from the cells.
    random = RMRegressorCV(**params).fit(X, y)
    gaps = search.cv_results_["mean_gap_rmse"]
    assert_allclose(gaps**2, -random.cv_results_["mean_test_score"], rtol=1e-8)
    # The block scores are those without the tolerance; only the choice moves.
    plain = RMRegressorCV(**params, cv=_block_folds(), gap_tolerance=None).fit(X, y)
    assert "mean_gap_rmse" not in plain.cv_results_
    assert_allclose(
        search.cv_results_["mean_test_score"], plain.cv_results_["mean_test_score"]
    )
    eligible = np.flatnonzero(gaps <= 1.05 * gaps.min())
    scores = search.cv_results_["mean_test_score"]
    assert search.best_index_ == eligible[np.argmax(scores[eligible])]
    assert search.best_score_ == scores[search.best_index_]
    # A tolerance of 0 keeps only the best at the gaps: the random search's
    # choice; and the refit is that candidate's RMRegressor on all rows.
    strict = RMRegressorCV(**params, cv=_block_folds(), gap_tolerance=0.0).fit(X, y)
    assert strict.best_params_ == random.best_params_
    assert strict.best_index_ != plain.best_index_  # the tolerance moved it
    fresh = RMRegressor(**strict.best_params_, random_state=0).fit(X, y)
    assert_allclose(strict.predict(X), fresh.predict(X), rtol=1e-8)


def test_gap_tolerance_auto_applies_to_block_folds_only():
    X, y = _dem(300)
    grid = {"n_components": [20, 60], "alphas": [1e-2, 1.0], "random_state": 0}
    blocks = RMRegressorCV(**grid, cv=_block_folds()).fit(X, y)
    assert blocks.gap_tolerance_ == 0.02 and "mean_gap_rmse" in blocks.cv_results_
    for cv in (None, 4, KFold(4, shuffle=True, random_state=1)):
        search = RMRegressorCV(**grid, cv=cv).fit(X, y)
        assert search.gap_tolerance_ is None
        assert "mean_gap_rmse" not in search.cv_results_


def test_gap_tolerance_needs_partitioning_folds():
    X, y = _dem(200)
    search = RMRegressorCV(
        n_components=[20],
        alphas=[1.0],
        cv=ShuffleSplit(3, random_state=0),
        gap_tolerance=0.02,
    )
    with pytest.raises(ValueError, match="partition the rows.*gap_tolerance=None"):
        search.fit(X, y)
