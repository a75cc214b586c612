import sys

import numpy as np
import pytest

pytest.importorskip("finufft")

from rmr_sklearn import _fourier, _fourier_eval  # noqa: E402
from rmr_sklearn._fourier import fourier_applies, fourier_stats  # noqa: E402
from rmr_sklearn._fourier_eval import fourier_predict  # noqa: E402
from rmr_sklearn._mapping import (  # noqa: E402
    FeatureMap,
    RandomMappingFeatures,
    feature_map_of,
)
from rmr_sklearn._stats import accumulate_group_stats, accumulate_stats  # noqa: E402

FIELDS = ("gram", "cross", "sum_s", "sum_y", "yy")


def mapping(X, n_components=30, activation="sin", **params):
    params = {"weight_scale": 4.0, "random_state": 0, **params}
    model = RandomMappingFeatures(n_components, activation=activation, **params)
    return feature_map_of(model.fit(X))


def problem(n_features, n_samples=400, seed=0):
    """Rows far from the origin (UTM-like), two targets far from zero, weights."""
    rng = np.random.default_rng(seed)
    X = 5e5 + rng.uniform(0, 1e3, size=(n_samples, n_features))
    Y = np.column_stack([np.sin(X[:, 0] / 100), X.sum(axis=1) / 1e3]) + 300.0
    return X, Y, rng.uniform(0.2, 3, n_samples)


def references(fmap, X, Y):
    """Non-zero references, as the estimators use: the targets' mean and the
    features at the inputs' mean."""
    return Y.mean(axis=0), fmap(X.mean(axis=0, keepdims=True))[0]


def assert_stats_close(got, expected, rtol=1e-11):
    assert got.n_samples == expected.n_samples
    np.testing.assert_allclose(got.sum_w, expected.sum_w, rtol=1e-13)
    for name in FIELDS:
        g, e = getattr(got, name), getattr(expected, name)
        assert np.abs(g - e).max() <= rtol * np.abs(e).max(), name
    np.testing.assert_array_equal(got.gram, got.gram.T)
    np.testing.assert_array_equal(got.y_offset, expected.y_offset)
    np.testing.assert_array_equal(got.s_offset, expected.s_offset)


@pytest.mark.parametrize("n_features", [1, 2, 3])
@pytest.mark.parametrize("activation", ["sin", "cos"])
@pytest.mark.parametrize("standardize", [True, False])
def test_stats_equal_the_direct_backend(n_features, activation, standardize):
    X, Y, weights = problem(n_features)
    if not standardize:  # raw coordinates of a small extent: a small grid
        X = (X - 5e5) / 500 - 1
    fmap = mapping(X, activation=activation, standardize=standardize)
    y_offset, s_offset = references(fmap, X, Y)
    expected = accumulate_stats(
        X, Y, fmap, y_offset=y_offset, s_offset=s_offset, sample_weight=weights
    )
    (got,) = fourier_stats(
        fmap, X, Y, weights, y_offset=y_offset, s_offset=s_offset, n_threads=2
    )
    assert_stats_close(got, expected)


def test_stats_without_weights_and_of_float32_rows():
    X, Y, _ = problem(2)
    fmap = mapping(X)
    zeros = {"y_offset": np.zeros(2), "s_offset": np.zeros(30)}
    X32 = X.astype(np.float32)
    # float32 rows are standardised in float64: the statistics of their
    # float64 values.
    expected = accumulate_stats(X32.astype(np.float64), Y, fmap, **zeros)
    (got,) = fourier_stats(fmap, X32, Y, None, **zeros)
    assert_stats_close(got, expected)


def test_group_stats_equal_the_groups_direct_stats_and_add_up():
    X, Y, weights = problem(2, n_samples=600)
    labels = np.random.default_rng(1).integers(0, 3, len(X))  # group 3 is empty
    fmap = mapping(X, activation="cos")
    y_offset, s_offset = references(fmap, X, Y)
    common = {"y_offset": y_offset, "s_offset": s_offset}
    expected = accumulate_group_stats(
        X, Y, fmap, labels, 4, sample_weight=weights, **common
    )
    got = fourier_stats(fmap, X, Y, weights, labels, n_groups=4, **common)
    assert len(got) == 4
    for g, e in zip(got[:3], expected[:3], strict=True):
        assert_stats_close(g, e)
    assert got[3].n_samples == 0 and got[3].sum_w == 0
    assert not np.any(got[3].gram) and not np.any(got[3].cross)
    total = got[0] + got[1] + got[2] + got[3]
    (whole,) = fourier_stats(fmap, X, Y, weights, **common)
    assert_stats_close(total, whole, rtol=1e-12)


def test_bands_and_batches_give_the_same_stats(monkeypatch):
    X, Y, weights = problem(2)
    labels = np.arange(len(X)) % 2
    fmap = mapping(X, n_components=40)
    y_offset, s_offset = references(fmap, X, Y)
    common = {"y_offset": y_offset, "s_offset": s_offset, "n_groups": 2}
    one_plan = fourier_stats(fmap, X, Y, weights, labels, **common)
    # Several bands of the Gram's rows, one strength vector per execute.
    monkeypatch.setattr(_fourier, "_MAX_FREQUENCIES", 300)
    monkeypatch.setattr(_fourier, "_STRENGTH_BYTES", 16 * len(X))
    assert len(_fourier._pair_bands(40, 300)) > 3
    banded = fourier_stats(fmap, X, Y, weights, labels, **common)
    for g, e in zip(banded, one_plan, strict=True):
        assert_stats_close(g, e, rtol=1e-13)


@pytest.fixture
def finufft_calls(monkeypatch):
    """Record finufft's plans, the points each setpts gives them (sources and
    targets) and the strengths each execute gets."""
    finufft = pytest.importorskip("finufft")
    calls = {"plans": [], "sources": [], "targets": [], "strengths": []}
    init, setpts, execute = (
        finufft.Plan.__init__,
        finufft.Plan.setpts,
        finufft.Plan.execute,
    )

    def spy_init(self, *args, **kwargs):
        calls["plans"].append(self)
        init(self, *args, **kwargs)

    def spy_setpts(self, x=None, y=None, z=None, s=None, t=None, u=None):
        calls["sources"].append(len(x))
        calls["targets"].append(len(s))
        return setpts(self, x, y, z, s, t, u)

    def spy_execute(self, data, out=None):
        calls["strengths"].append(np.shape(data)[-1])
        return execute(self, data, out)

    monkeypatch.setattr(finufft.Plan, "__init__", spy_init)
    monkeypatch.setattr(finufft.Plan, "setpts", spy_setpts)
    monkeypatch.setattr(finufft.Plan, "execute", spy_execute)
    return calls


def test_stats_stream_the_rows_in_chunks_through_one_plan_each(
    monkeypatch, finufft_calls
):
    # A fit's memory does not grow with n: no transform sees more than a
    # chunk of rows, and each plan (a band of the Gram's rows, the cross
    # terms) has its points set again for every chunk.
    X, Y, weights = problem(2, n_samples=600)
    labels = np.arange(len(X)) % 3
    fmap = mapping(X)
    y_offset, s_offset = references(fmap, X, Y)
    common = {"y_offset": y_offset, "s_offset": s_offset, "n_groups": 3}
    monkeypatch.setattr(_fourier, "_MAX_FREQUENCIES", 300)
    n_plans = len(_fourier._pair_bands(30, 300)) + 1
    whole = fourier_stats(fmap, X, Y, weights, labels, **common)
    assert finufft_calls["sources"] == [600] * n_plans
    for calls in finufft_calls.values():
        calls.clear()
    monkeypatch.setattr(_fourier, "_CHUNK_POINTS", 128, raising=False)
    monkeypatch.setattr(_fourier, "_CHUNK_POINTS_PER_FREQUENCY", 0, raising=False)
    chunked = fourier_stats(fmap, X, Y, weights, labels, **common)
    assert max(finufft_calls["sources"]) <= 128
    assert max(finufft_calls["strengths"]) <= 128
    assert sum(finufft_calls["sources"]) == n_plans * 600  # every row, once a plan
    assert len(finufft_calls["plans"]) == n_plans
    for g, e in zip(chunked, whole, strict=True):
        assert_stats_close(g, e, rtol=1e-13)
    # Predictions too: blocks of points, as targets.
    for calls in finufft_calls.values():
        calls.clear()
    monkeypatch.setattr(_fourier_eval, "_PREDICT_POINTS", 150)
    rng = np.random.default_rng(0)
    coef, intercept = rng.normal(size=(30, 2)), rng.normal(size=2)
    fourier_predict(fmap, coef, intercept, X)
    assert max(finufft_calls["targets"]) <= 150
    assert sum(finufft_calls["targets"]) == 600


def test_pair_bands_cover_the_upper_triangle_once():
    bands = _fourier._pair_bands(50, 97)
    assert bands[0][0] == 0 and bands[-1][1] == 50
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:], strict=False))


def test_applies_to_named_sin_and_cos_of_up_to_three_features():
    def feature_map(n_features, activation):
        return FeatureMap(np.ones((4, n_features)), np.zeros(4), None, None, activation)

    for n_features in (1, 2, 3):
        assert fourier_applies(feature_map(n_features, "sin"))
        assert fourier_applies(feature_map(n_features, "cos"))
    assert not fourier_applies(feature_map(4, "sin"))
    assert not fourier_applies(feature_map(2, "tanh"))
    assert not fourier_applies(feature_map(2, np.sin))
    X, Y, _ = problem(2)
    fmap = mapping(X, activation="tanh")
    with pytest.raises(ValueError, match="'sin' or 'cos'"):
        fourier_stats(fmap, X, Y, None, y_offset=np.zeros(2), s_offset=np.zeros(30))


def test_missing_finufft_says_how_to_install_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "finufft", None)  # import finufft fails
    X, Y, _ = problem(2)
    fmap = mapping(X)
    with pytest.raises(ImportError, match=r'pip install "rmr_sklearn\[fast\]"'):
        fourier_stats(fmap, X, Y, None, y_offset=np.zeros(2), s_offset=np.zeros(30))


def test_huge_space_bandwidth_product_means_direct_and_is_refused():
    # Raw UTM coordinates (a 10 km extent) with weight_scale 4: the grid would
    # have about 5e9 points.
    X = 5e5 + np.random.default_rng(0).uniform(0, 1e4, (1_000_000, 2))
    fmap = mapping(X[:1000], n_components=1000, standardize=False)
    assert (
        _fourier.grid_points(
            _fourier.point_halfwidth(fmap, X), _fourier._gram_halfwidth(fmap.weights)
        )
        > 1e9
    )
    assert _fourier.stats_seconds(fmap, X) is None  # auto takes direct
    with pytest.raises(MemoryError, match="algorithm='direct'"):
        fourier_stats(
            fmap,
            X[:100],
            np.zeros((100, 1)),
            None,
            y_offset=np.zeros(1),
            s_offset=np.zeros(1000),
        )


def test_a_tolerance_finufft_cannot_reach_gives_its_best_silently(capfd):
    # 1e-14 is below what a transform of this extent (points over 6, frequencies
    # over 3000 along each axis) can reach: finufft 2.6 refused it and printed
    # "check_sigma error: ..." on stderr.
    rng = np.random.default_rng(0)
    points = [np.ascontiguousarray(rng.uniform(-3, 3, 500)) for _ in range(2)]
    frequencies = [np.ascontiguousarray(rng.uniform(-1500, 1500, 50)) for _ in range(2)]
    strengths = rng.normal(size=500) + 0j
    import finufft

    plan = _fourier.plan_transform(finufft, points, frequencies, 1, 1e-14, 1)
    transformed = plan.execute(strengths)
    phases = np.outer(frequencies[0], points[0]) + np.outer(frequencies[1], points[1])
    direct = np.exp(1j * phases) @ strengths
    assert np.abs(transformed - direct).max() < 1e-9 * np.abs(strengths).sum()
    assert capfd.readouterr().err == ""
