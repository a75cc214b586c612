"""Tests of BaggedRMR: split, shared mapping, average and pooled combination."""

import pickle
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from sklearn import config_context
from sklearn.base import clone
from sklearn.exceptions import UnsetMetadataPassedError
from sklearn.linear_model import LinearRegression, Ridge
from sklearn.utils._param_validation import InvalidParameterError
from sklearn.utils.estimator_checks import check_estimator
from threadpoolctl import threadpool_info

from rmr_sklearn import BaggedRMR, RMRegressor
from rmr_sklearn import _bagging as bagging_module
from rmr_sklearn import _base as base_module

MEMBER_PARAMS = {"n_components": 40, "weight_scale": 1.5, "alpha": 1e-2}


def _member(**params):
    return RMRegressor(**{**MEMBER_PARAMS, **params})


def _blas_threads():
    return [m["num_threads"] for m in threadpool_info() if m["user_api"] == "blas"]


@pytest.fixture
def data():
    rng = np.random.RandomState(0)
    X = rng.uniform(-3, 3, size=(600, 2)) * [1.0, 40.0] + [5e5, 0.0]
    y = np.sin(X[:, 0] - 5e5) * np.cos(X[:, 1] / 40.0) + 0.05 * rng.randn(600)
    sample_weight = rng.uniform(0.5, 2.0, size=600)
    return X, y, sample_weight


@pytest.mark.parametrize("combine", ["average", "pooled"])
def test_one_member_equals_rmregressor(data, combine):
    X, y, sample_weight = data
    single = _member(random_state=3).fit(X, y, sample_weight=sample_weight)
    bagged = BaggedRMR(_member(), n_estimators=1, combine=combine, random_state=3)
    bagged.fit(X, y, sample_weight=sample_weight)
    assert_allclose(bagged.coef_, single.coef_, rtol=1e-10, atol=1e-12)
    assert_allclose(bagged.intercept_, single.intercept_, rtol=1e-10)
    assert_allclose(bagged.predict(X), single.predict(X), rtol=1e-10)
    assert_array_equal(bagged.mapping_.weights_, single.mapping_.weights_)


def test_members_share_one_mapping_learned_from_all_rows(data):
    """Each member's coefficients are a weighted ridge fit of its own rows on
    the features of the one shared mapping, standardised with all rows."""
    X, y, sample_weight = data
    bagged = BaggedRMR(_member(), n_estimators=3, random_state=0)
    bagged.fit(X, y, sample_weight=sample_weight)
    mapping = bagged.mapping_
    assert bagged.estimator_.mapping_ is mapping
    assert_allclose(mapping.mean_, np.average(X, axis=0, weights=sample_weight))
    assert_array_equal(
        mapping.weights_, _member(random_state=0).fit(X, y).mapping_.weights_
    )
    for k, rows in enumerate(bagged.estimators_samples_):
        ridge = Ridge(alpha=MEMBER_PARAMS["alpha"], solver="cholesky")
        ridge.fit(
            mapping.transform(X[rows]), y[rows], sample_weight=sample_weight[rows]
        )
        assert_allclose(bagged.estimators_coef_[k], ridge.coef_, rtol=1e-6, atol=1e-8)
        assert_allclose(bagged.estimators_intercept_[k], ridge.intercept_, rtol=1e-8)


def test_average_is_the_mean_of_members(data):
    X, y, _ = data
    bagged = BaggedRMR(_member(), n_estimators=4, random_state=0).fit(X, y)
    assert bagged.estimators_coef_.shape == (4, MEMBER_PARAMS["n_components"])
    assert_allclose(bagged.coef_, bagged.estimators_coef_.mean(axis=0))
    assert_allclose(bagged.intercept_, bagged.estimators_intercept_.mean())
    S = bagged.mapping_.transform(X)
    members = S @ bagged.estimators_coef_.T + bagged.estimators_intercept_
    assert_allclose(bagged.predict(X), members.mean(axis=1), rtol=1e-10)
    # The members really differ: they saw different rows.
    assert not np.allclose(bagged.estimators_coef_[0], bagged.estimators_coef_[1])


def test_subsets_are_a_random_disjoint_near_equal_split(data):
    X, y, _ = data
    n_samples = 103
    bagged = BaggedRMR(_member(), n_estimators=5, combine="pooled", random_state=1)
    subsets = bagged.fit(X[:n_samples], y[:n_samples]).estimators_samples_
    assert_array_equal(np.sort(np.concatenate(subsets)), np.arange(n_samples))
    assert {len(rows) for rows in subsets} == {20, 21}
    again = bagged.fit(X[:n_samples], y[:n_samples]).estimators_samples_
    for rows, rows_again in zip(subsets, again, strict=True):
        assert_array_equal(rows, rows_again)
    other = bagged.set_params(random_state=2).fit(X[:n_samples], y[:n_samples])
    assert not np.array_equal(subsets[0], other.estimators_samples_[0])
    assert not np.array_equal(subsets[0], np.arange(len(subsets[0])))


@pytest.mark.parametrize("n_estimators", [2, 7])
def test_pooled_equals_one_fit_on_all_rows(data, n_estimators):
    X, y, sample_weight = data
    Y = np.column_stack([y, X[:, 1] / 40.0])
    single = _member(random_state=0).fit(X, Y, sample_weight=sample_weight)
    bagged = BaggedRMR(
        _member(), n_estimators=n_estimators, combine="pooled", random_state=0
    ).fit(X, Y, sample_weight=sample_weight)
    assert bagged.coef_.shape == single.coef_.shape
    assert_allclose(bagged.predict(X), single.predict(X), rtol=1e-8, atol=1e-10)
    assert not hasattr(bagged, "estimators_coef_")


def test_pooled_model_continues_exactly_with_partial_fit(data):
    X, y, _ = data
    single = _member(random_state=0).fit(X[:400], y[:400])
    bagged = BaggedRMR(_member(), n_estimators=3, combine="pooled", random_state=0).fit(
        X[:400], y[:400]
    )
    single.partial_fit(X[400:], y[400:])
    bagged.estimator_.partial_fit(X[400:], y[400:])
    assert_allclose(bagged.estimator_.predict(X), single.predict(X), rtol=1e-8)


@pytest.mark.parametrize("combine", ["average", "pooled"])
def test_result_does_not_depend_on_n_jobs(data, combine):
    X, y, sample_weight = data
    fits = [
        BaggedRMR(
            _member(), n_estimators=4, combine=combine, n_jobs=n_jobs, random_state=0
        )
        .fit(X, y, sample_weight=sample_weight)
        .predict(X)
        for n_jobs in (1, 2)
    ]
    assert_allclose(fits[0], fits[1], rtol=1e-10)


def _record_member_passes(monkeypatch):
    """The (n_jobs, BLAS threads) of every statistics pass the members run,
    appended to the list returned as they happen."""
    records = []
    original = base_module.sufficient_stats

    def recording(*args, n_jobs, **kwargs):
        records.append((n_jobs, _blas_threads()))
        return original(*args, n_jobs=n_jobs, **kwargs)

    # Averaged members sum their rows through the base, pooled ones directly.
    monkeypatch.setattr(base_module, "sufficient_stats", recording)
    monkeypatch.setattr(bagging_module, "sufficient_stats", recording)
    return records


@pytest.mark.parametrize(
    "n_jobs, n_estimators, engine_threads, limited",
    [(2, 4, 1, True), (2, 1, 2, False), (1, 3, 1, False)],
)
def test_threads_in_all_stay_within_n_jobs(
    data, monkeypatch, n_jobs, n_estimators, engine_threads, limited
):
    X, y, _ = data
    records = _record_member_passes(monkeypatch)
    outside = _blas_threads()
    BaggedRMR(_member(), n_estimators=n_estimators, n_jobs=n_jobs, random_state=0).fit(
        X, y
    )
    assert len(records) == n_estimators
    for member_threads, blas in records:
        assert member_threads == engine_threads
        assert blas == ([1] * len(outside) if limited else outside)
    assert _blas_threads() == outside


@pytest.mark.parametrize("blas_threads, limited", [(2, True), (1, False)])
def test_members_run_on_the_blas_threads_by_default(
    data, monkeypatch, blas_threads, limited
):
    # n_jobs=None ran one member at a time whatever the cores; it now takes
    # the threads BLAS has, as RMRegressor's passes do: members at once, BLAS
    # on one thread in each.
    X, y, _ = data
    monkeypatch.setattr("rmr_sklearn._parallel.blas_threads", lambda: blas_threads)
    records = _record_member_passes(monkeypatch)
    outside = _blas_threads()
    by_default = BaggedRMR(_member(), n_estimators=4, random_state=0).fit(X, y)
    assert [n_jobs for n_jobs, _ in records] == [1] * 4
    for _, blas in records:
        assert blas == ([1] * len(outside) if limited else outside)
    one_thread = BaggedRMR(_member(), n_estimators=4, n_jobs=1, random_state=0)
    assert_allclose(by_default.predict(X), one_thread.fit(X, y).predict(X), rtol=1e-10)


def test_sgd_members_average(data):
    X, y, _ = data
    sgd = _member(solver="sgd", eta0=0.01, max_iter=30, tol=None)
    bagged = BaggedRMR(sgd, n_estimators=2, random_state=0).fit(X, y)
    assert bagged.estimator_.n_iter_ == 30
    assert_allclose(bagged.coef_, bagged.estimators_coef_.mean(axis=0))
    baseline = LinearRegression().fit(X, y).score(X, y)
    assert bagged.score(X, y) > baseline + 0.3


def test_float32_input_predicts_float32(data):
    X, y, _ = data
    X32 = (X - X.mean(axis=0)).astype(np.float32)
    bagged = BaggedRMR(_member(), n_estimators=2, random_state=0)
    pred32 = bagged.fit(X32, y).predict(X32)
    pred64 = bagged.fit(X32.astype(np.float64), y).predict(X32.astype(np.float64))
    assert pred32.dtype == np.float32
    assert_allclose(pred32, pred64, rtol=1e-3, atol=1e-3)


def test_combined_model_is_a_fitted_rmregressor(data):
    X, y, _ = data
    bagged = BaggedRMR(_member(), n_estimators=3, random_state=0).fit(X, y)
    assert isinstance(bagged.estimator_, RMRegressor)
    assert_allclose(bagged.estimator_.predict(X), bagged.predict(X))
    restored = pickle.loads(pickle.dumps(bagged))
    assert_allclose(restored.predict(X), bagged.predict(X))


def test_more_members_than_rows_is_refused(data):
    X, y, _ = data
    bagged = BaggedRMR(_member(), n_estimators=11, combine="pooled")
    with pytest.raises(
        ValueError, match="n_estimators=11 members cannot .* 10 training"
    ):
        bagged.fit(X[:10], y[:10])


def test_average_members_need_enough_rows_for_a_solve(data):
    X, y, _ = data
    with pytest.raises(ValueError, match="at least 2 rows.*at most n_estimators=4"):
        BaggedRMR(_member(), n_estimators=5).fit(X[:9], y[:9])
    # Pooled members only add up their rows: one row each is enough.
    pooled = BaggedRMR(_member(), n_estimators=9, combine="pooled").fit(X[:9], y[:9])
    assert pooled.coef_.shape == (MEMBER_PARAMS["n_components"],)


def test_members_are_dealt_distinct_rows_of_positive_weight(data):
    X, y, _ = data
    sample_weight = np.zeros(20)
    sample_weight[0] = 1.0
    with pytest.raises(
        ValueError,
        match="subsets of 1 training rows: the split deals out distinct training "
        "rows of positive weight .* at most n_estimators=1",
    ):
        BaggedRMR(_member(), n_estimators=2).fit(
            X[:20], y[:20], sample_weight=sample_weight
        )
    # Ten copies of three rows are three rows, too few for two solving members.
    copies = np.tile(np.arange(3), 10)
    with pytest.raises(ValueError, match="at least 2 rows, but 3 distinct"):
        BaggedRMR(_member(), n_estimators=2).fit(X[copies], y[copies])
    pooled = BaggedRMR(_member(), n_estimators=3, combine="pooled", random_state=0)
    subsets = pooled.fit(X[copies], y[copies]).estimators_samples_
    assert sorted(sorted(set(copies[rows].tolist())) for rows in subsets) == [
        [0],
        [1],
        [2],
    ]


def test_non_rmr_estimator_is_refused(data):
    X, y, _ = data
    with pytest.raises(TypeError, match="estimator must be an RMRegressor; got Ridge"):
        BaggedRMR(Ridge()).fit(X, y)


def test_pooled_sgd_is_refused(data):
    X, y, _ = data
    with pytest.raises(ValueError, match="combine='pooled' .* solver='sgd'"):
        BaggedRMR(_member(solver="sgd"), combine="pooled").fit(X, y)


def test_estimator_parameters_are_validated(data):
    X, y, _ = data
    with pytest.raises(InvalidParameterError, match="'alpha' parameter of RMRegressor"):
        BaggedRMR(_member(alpha=-1.0)).fit(X, y)


def test_metadata_routing_of_sample_weight(data):
    X, y, sample_weight = data
    unrouted = BaggedRMR(_member(), n_estimators=3, random_state=0)
    weighted = unrouted.fit(X, y, sample_weight=sample_weight).predict(X)
    unweighted = unrouted.fit(X, y).predict(X)
    with config_context(enable_metadata_routing=True):
        requested = BaggedRMR(
            _member().set_fit_request(sample_weight=True),
            n_estimators=3,
            random_state=0,
        )
        assert requested.get_metadata_routing().consumes("fit", ["sample_weight"]) == {
            "sample_weight"
        }
        routed = requested.fit(X, y, sample_weight=sample_weight).predict(X)
        declined = BaggedRMR(
            _member().set_fit_request(sample_weight=False), n_estimators=3
        )
        with pytest.raises(TypeError, match="sample_weight.*not routed to any"):
            declined.fit(X, y, sample_weight=sample_weight)
        with pytest.raises(UnsetMetadataPassedError, match="sample_weight"):
            BaggedRMR(_member(), n_estimators=3).fit(X, y, sample_weight=sample_weight)
    assert_allclose(routed, weighted, rtol=1e-10)
    assert not np.allclose(weighted, unweighted)


def test_estimators_samples_are_those_of_the_fit(data):
    X, y, _ = data
    bagged = BaggedRMR(_member(), n_estimators=3, random_state=0).fit(X, y)
    subsets = bagged.estimators_samples_
    # Changing the parameter without refitting does not change the fitted split.
    bagged.set_params(n_estimators=5)
    assert len(bagged.estimators_samples_) == 3
    for rows, again in zip(subsets, bagged.estimators_samples_, strict=True):
        assert_array_equal(rows, again)
    # A fit refused for bad input leaves the fitted split as it was.
    with pytest.raises(ValueError, match="n_estimators=5 members cannot"):
        bagged.fit(X[:4], y[:4])
    assert len(bagged.estimators_samples_) == 3
    assert_array_equal(bagged.estimators_samples_[0], subsets[0])


def test_averaged_model_says_why_partial_fit_cannot_continue_it(data):
    X, y, _ = data
    bagged = BaggedRMR(_member(), n_estimators=2, random_state=0).fit(X, y)
    with pytest.raises(ValueError, match="average of BaggedRMR members.*pooled"):
        bagged.estimator_.partial_fit(X, y)


def test_pooled_multi_scale_members_are_the_single_fit():
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(600, 2))
    y = np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1]) + 0.05 * rng.normal(size=600)
    member = RMRegressor(
        (30, 90), weight_scale=(1.0, 4.0), block_penalty=(1.0, 1e3), alpha=0.1
    )
    bagged = BaggedRMR(member, n_estimators=3, combine="pooled", random_state=0)
    bagged.fit(X, y)
    single = clone(member).set_params(random_state=bagged.estimator_.random_state)
    single.fit(X, y)
    assert_allclose(bagged.coef_, single.coef_, rtol=1e-8, atol=1e-12)
    assert_allclose(
        bagged.predict(X[:4], return_std=True)[1],
        single.predict(X[:4], return_std=True)[1],
        rtol=1e-8,
    )
    averaged = BaggedRMR(member, n_estimators=3, random_state=0).fit(X, y)
    assert averaged.score(X, y) > 0.9


def test_members_without_penalty_average_without_warnings(data):
    X, y, _ = data
    member = RMRegressor(n_components=20, weight_scale=1.0, alpha=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bagged = BaggedRMR(member, n_estimators=3, random_state=0).fit(X, y)
    assert bagged.alpha_ == 0.0


@pytest.mark.slow
@pytest.mark.parametrize("combine", ["average", "pooled"])
def test_check_estimator_passes_without_expected_failures(combine):
    # What a user runs: no expected_failed_checks (about 20 s each).
    check_estimator(BaggedRMR(combine=combine))


@pytest.mark.parametrize("member", [_member(), RMRegressor()], ids=["fixed", "auto"])
def test_weights_are_repeated_rows(data, member):
    """A weight of k gives the members, and the model, of k copies of the row;
    with "auto" members the weight scale and the penalties too."""
    X, y, _ = data
    X, y = X[:300], y[:300]
    counts = np.random.RandomState(1).randint(0, 4, size=300)
    bagged = BaggedRMR(member, n_estimators=3, random_state=0)
    weighted = clone(bagged).fit(X, y, sample_weight=counts)
    repeated = clone(bagged).fit(np.repeat(X, counts, axis=0), np.repeat(y, counts))
    scale = np.abs(weighted.coef_).max()
    assert_allclose(weighted.coef_, repeated.coef_, rtol=0, atol=1e-9 * scale)
    assert_allclose(weighted.intercept_, repeated.intercept_, rtol=1e-9)
    assert_allclose(weighted.estimators_alpha_, repeated.estimators_alpha_, rtol=1e-9)
    assert weighted.weight_scale_ == pytest.approx(repeated.weight_scale_, rel=1e-9)
    # Member k of the repeated rows saw the copies of member k's weighted rows.
    origin = np.repeat(np.arange(300), counts)
    for rows, copies in zip(
        weighted.estimators_samples_, repeated.estimators_samples_, strict=True
    ):
        assert set(origin[copies]) == set(rows[counts[rows] > 0])


def test_zero_weight_is_removal(data):
    X, y, sample_weight = data
    removed = BaggedRMR(_member(), n_estimators=4, random_state=0)
    removed.fit(X[:400], y[:400], sample_weight=sample_weight[:400])
    zeros = np.concatenate([sample_weight[:400], np.zeros(200)])
    # The zero-weight rows come first: positions change, members do not.
    order = np.r_[400:600, 0:400]
    kept = clone(removed).fit(X[order], y[order], sample_weight=zeros[order])
    # Equal up to the rounding of sums taken in another order.
    atol = 1e-9 * np.abs(removed.estimators_coef_).max()
    assert_allclose(kept.coef_, removed.coef_, rtol=0, atol=atol)
    assert_allclose(kept.estimators_coef_, removed.estimators_coef_, rtol=0, atol=atol)
    for rows, removed_rows in zip(
        kept.estimators_samples_, removed.estimators_samples_, strict=True
    ):
        assert_array_equal(np.sort(order[rows[rows >= 200]]), removed_rows)


def test_identical_rows_share_a_member_wherever_they_are(data):
    X, y, _ = data
    X, y = X[:200].copy(), y[:200].copy()
    X[:10, 1] = 0.0
    Xc, yc = np.vstack([X, X[:50]]), np.r_[y, y[:50]]
    Xc[200:210, 1] = -0.0  # the same value as 0.0
    shuffled = np.random.RandomState(0).permutation(250)
    bagged = BaggedRMR(_member(), n_estimators=5, combine="pooled", random_state=0)
    labels = np.empty(250, dtype=int)
    for k, rows in enumerate(bagged.fit(Xc, yc).estimators_samples_):
        labels[rows] = k
    assert_array_equal(labels[200:], labels[:50])
    # The split follows the rows' values, not their positions.
    moved = np.empty(250, dtype=int)
    for k, rows in enumerate(
        clone(bagged).fit(Xc[shuffled], yc[shuffled]).estimators_samples_
    ):
        moved[shuffled[rows]] = k
    assert_array_equal(moved, labels)


def test_split_is_reproducible_and_seeded(data):
    X, y, sample_weight = data
    fits = [
        BaggedRMR(_member(), n_estimators=3, random_state=seed).fit(
            X, y, sample_weight=sample_weight
        )
        for seed in (0, 0, 1)
    ]
    assert_array_equal(fits[0].coef_, fits[1].coef_)
    for rows, again, other in zip(
        *(fit.estimators_samples_ for fit in fits), strict=True
    ):
        assert_array_equal(rows, again)
        assert not np.array_equal(rows, other)
    generator = np.random.RandomState(5)
    assert_array_equal(
        BaggedRMR(_member(), random_state=generator).fit(X, y).estimators_samples_[0],
        BaggedRMR(_member(), random_state=np.random.RandomState(5))
        .fit(X, y)
        .estimators_samples_[0],
    )
