import numpy as np
import pytest
from numpy.testing import assert_array_equal
from sklearn.base import clone
from sklearn.linear_model import Ridge

from rmr_sklearn import RandomMappingFeatures
from rmr_sklearn._mapping import draw_mapping


@pytest.fixture
def coordinates():
    rng = np.random.RandomState(0)
    return rng.uniform(-1, 1, size=(300, 2))


@pytest.mark.parametrize("distribution", ["uniform", "normal", "student_t"])
@pytest.mark.parametrize("bias", ["phase", "scaled"])
def test_nested_draws(coordinates, distribution, bias):
    params = dict(
        weight_scale=2.0,
        weight_distribution=distribution,
        bias_distribution=bias,
        random_state=3,
    )
    big = RandomMappingFeatures(200, **params).fit(coordinates)
    small = RandomMappingFeatures(37, **params).fit(coordinates)
    assert np.array_equal(small.weights_, big.weights_[:37])
    assert np.array_equal(small.bias_, big.bias_[:37])
    assert np.array_equal(
        small.transform(coordinates), big.transform(coordinates)[:, :37]
    )


def test_draws_have_their_distributions():
    weights, bias = draw_mapping(4000, 2, 3.0, "uniform", "scaled", 0)
    assert weights.shape == (4000, 2) and bias.shape == (4000,)
    assert np.abs(weights).max() <= 3.0 and np.abs(bias).max() <= 3.0
    assert np.abs(weights).max() > 2.9 and np.abs(bias).max() > 2.9
    _, phases = draw_mapping(4000, 2, 3.0, "uniform", "phase", 0)
    assert phases.min() >= 0 and phases.max() < 2 * np.pi
    assert phases.mean() == pytest.approx(np.pi, rel=0.05)
    weights, bias = draw_mapping(4000, 2, 3.0, "normal", "scaled", 0)
    assert weights.std() == pytest.approx(3.0, rel=0.05)
    assert bias.std() == pytest.approx(3.0, rel=0.05)
    # Student-t with 5 degrees of freedom: variance 5/3 of the scale's square,
    # and heavier tails than the normal's.
    t_weights, _ = draw_mapping(20000, 2, 3.0, "student_t", "phase", 0)
    assert t_weights.var() == pytest.approx(9.0 * 5 / 3, rel=0.1)
    kurtosis = np.mean(t_weights**4) / np.mean(t_weights**2) ** 2
    assert kurtosis > 4


@pytest.mark.parametrize("distribution", ["uniform", "normal", "student_t"])
def test_every_scale_has_the_same_directions(distribution):
    unit, phases = draw_mapping(50, 3, 1.0, distribution, "phase", 7)
    scaled, same_phases = draw_mapping(50, 3, 4.5, distribution, "phase", 7)
    np.testing.assert_allclose(scaled, 4.5 * unit, rtol=1e-15)
    np.testing.assert_array_equal(same_phases, phases)


@pytest.mark.parametrize("distribution", ["uniform", "normal", "student_t"])
def test_halton_draws_are_nested_and_have_the_distribution(distribution):
    weights, bias = draw_mapping(4000, 2, 3.0, distribution, "phase", 0, "halton")
    first, first_bias = draw_mapping(300, 2, 3.0, distribution, "phase", 0, "halton")
    np.testing.assert_array_equal(weights[:300], first)
    np.testing.assert_array_equal(bias[:300], first_bias)
    scaled, _ = draw_mapping(300, 2, 6.0, distribution, "phase", 0, "halton")
    np.testing.assert_allclose(scaled, 2 * first, rtol=1e-15)
    assert np.all(np.isfinite(weights)) and 0 <= bias.min() < bias.max() < 2 * np.pi
    random, _ = draw_mapping(4000, 2, 3.0, distribution, "phase", 0)
    np.testing.assert_allclose(weights.std(axis=0), random.std(axis=0), rtol=0.1)
    other, _ = draw_mapping(300, 2, 3.0, distribution, "phase", 1, "halton")
    assert not np.allclose(other, first)  # the scramble follows the seed


def test_halton_weights_fill_the_square_more_evenly_than_random_ones():
    # Empty cells of a 16 x 16 grid over [-1, 1]^2 with two points a cell
    # on average: Halton points leave almost none, independent draws many
    # (about 256 e**-2 = 35).
    def empty_cells(weights):
        cells = np.floor((weights + 1) / 2 * 16).clip(0, 15).astype(int)
        return 256 - len({tuple(c) for c in cells})

    halton, _ = draw_mapping(512, 2, 1.0, "uniform", "phase", 0, "halton")
    random, _ = draw_mapping(512, 2, 1.0, "uniform", "phase", 0)
    assert empty_cells(halton) <= 2 and empty_cells(random) > 20


@pytest.mark.parametrize("activation", ["sin", "cos", "tanh", "sigmoid", "linear"])
def test_activations_match_their_definition(coordinates, activation):
    mapping = RandomMappingFeatures(
        20, activation=activation, standardize=False, random_state=0
    ).fit(coordinates)
    Z = coordinates @ mapping.weights_.T + mapping.bias_
    expected = {
        "sin": np.sin,
        "cos": np.cos,
        "tanh": np.tanh,
        "sigmoid": lambda z: 1 / (1 + np.exp(-z)),
        "linear": lambda z: z,
    }[activation](Z)
    np.testing.assert_allclose(mapping.transform(coordinates), expected, rtol=1e-12)


def test_callable_activation(coordinates):
    mapping = RandomMappingFeatures(10, activation=np.square, random_state=0)
    sin_mapping = RandomMappingFeatures(10, activation="linear", random_state=0)
    np.testing.assert_allclose(
        mapping.fit_transform(coordinates), sin_mapping.fit_transform(coordinates) ** 2
    )


def test_standardize_learns_weighted_mean_and_scale(coordinates):
    weights = np.arange(1, 301, dtype=float)
    X = coordinates * [10.0, 0.5] + [5e5, -3.0]
    mapping = RandomMappingFeatures(5, random_state=0).fit(X, sample_weight=weights)
    np.testing.assert_allclose(mapping.mean_, np.average(X, axis=0, weights=weights))
    expected_std = np.sqrt(
        np.average((X - mapping.mean_) ** 2, axis=0, weights=weights)
    )
    np.testing.assert_allclose(mapping.scale_, expected_std)
    raw = RandomMappingFeatures(5, standardize=False, random_state=0).fit(X)
    assert raw.mean_ is None and raw.scale_ is None


def test_constant_column_is_centred_not_divided_by_zero():
    X = np.column_stack([np.linspace(0, 1, 10), np.full(10, 7.0)])
    mapping = RandomMappingFeatures(4, random_state=0).fit(X)
    assert mapping.scale_[1] == 1.0
    assert np.isfinite(mapping.transform(X)).all()


@pytest.mark.parametrize("activation", ["sin", "tanh", "sigmoid"])
def test_utm_offset_gives_same_accuracy_as_centred(activation):
    # Raw projected coordinates (eastings near 500 km) must work as well as
    # centred ones, also for activations that saturate.
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 2000, size=(3000, 2))
    y = np.sin(X[:, 0] / 300) + np.cos(X[:, 1] / 200)
    scores = []
    for offset in (0.0, 5e5):
        mapping = RandomMappingFeatures(
            300, activation=activation, weight_scale=4, random_state=0
        )
        S = mapping.fit_transform(X + offset)
        model = Ridge(alpha=1e-6).fit(S[:2000], y[:2000])
        scores.append(model.score(S[2000:], y[2000:]))
    assert scores[0] > 0.95
    assert scores[1] == pytest.approx(scores[0], abs=1e-6)


def test_float32_in_float32_out_and_close_to_float64(coordinates):
    X = coordinates * 1000 + 5e5
    mapping = RandomMappingFeatures(50, random_state=0).fit(X)
    S64 = mapping.transform(X)
    S32 = mapping.transform(X.astype(np.float32))
    assert S32.dtype == np.float32 and S64.dtype == np.float64
    # Centring happens in float32 before the product, so the features keep
    # float32 accuracy of the centred coordinates, not of the raw eastings.
    np.testing.assert_allclose(S32, S64, atol=5e-3)


def test_feature_names_and_pandas_output(coordinates):
    pd = pytest.importorskip("pandas")
    frame = pd.DataFrame(coordinates, columns=["x", "y"])
    mapping = RandomMappingFeatures(3, random_state=0).set_output(transform="pandas")
    out = mapping.fit_transform(frame)
    assert list(out.columns) == [
        "randommappingfeatures0",
        "randommappingfeatures1",
        "randommappingfeatures2",
    ]
    assert list(mapping.feature_names_in_) == ["x", "y"]


def test_partial_fit_keeps_first_batch_standardisation(coordinates):
    mapping = RandomMappingFeatures(5, random_state=0)
    mapping.partial_fit(coordinates[:100])
    mean, scale = mapping.mean_.copy(), mapping.scale_.copy()
    mapping.partial_fit(coordinates[100:] * 10)
    np.testing.assert_array_equal(mapping.mean_, mean)
    np.testing.assert_array_equal(mapping.scale_, scale)
    with pytest.raises(ValueError, match="X has 3 features"):
        mapping.partial_fit(np.ones((4, 3)))


def test_bad_input_errors(coordinates):
    mapping = RandomMappingFeatures(5, random_state=0)
    with pytest.raises(ValueError, match="n_components"):
        clone(mapping).set_params(n_components=0).fit(coordinates)
    bad = coordinates.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="Input X contains NaN"):
        clone(mapping).fit(bad)
    with pytest.raises(ValueError, match="minimum of 2 is required"):
        clone(mapping).fit(coordinates[:1])
    mapping.fit(coordinates)
    weights = mapping.weights_.copy()
    with pytest.raises(ValueError, match="X has 3 features"):
        mapping.transform(np.ones((2, 3)))
    with pytest.raises(ValueError, match="Input X contains infinity"):
        mapping.fit(np.full((3, 2), np.inf))
    # A failed refit leaves the fitted mapping as it was.
    np.testing.assert_array_equal(mapping.weights_, weights)


# -- multi-scale mappings -------------------------------------------------


def test_one_block_is_the_single_scale_mapping():
    X = np.random.RandomState(0).normal(size=(50, 2))
    single = RandomMappingFeatures(40, weight_scale=3.0, random_state=1).fit(X)
    block = RandomMappingFeatures((40,), weight_scale=(3.0,), random_state=1).fit(X)
    assert_array_equal(single.transform(X), block.transform(X))
    assert single.weight_scale_ == 3.0
    assert block.weight_scale_ == (3.0,)


def test_blocks_are_stacked_and_nested_within_each_block():
    X = np.random.RandomState(0).normal(size=(50, 2))
    mapping = RandomMappingFeatures((10, 30), weight_scale=(1.0, 8.0), random_state=2)
    S = mapping.fit(X).transform(X)
    assert S.shape == (50, 40)
    assert mapping.weight_scale_ == (1.0, 8.0)
    # Block 0 is the one-block mapping of its size and scale.
    first = RandomMappingFeatures(10, weight_scale=1.0, random_state=2).fit(X)
    assert_array_equal(S[:, :10], first.transform(X))
    # A smaller second block is the leading part of the larger one.
    smaller = RandomMappingFeatures((10, 12), weight_scale=(1.0, 8.0), random_state=2)
    assert_array_equal(smaller.fit(X).transform(X), S[:, :22])
    # Its weights are 8 times a draw of their own, not block 0's directions.
    unit = mapping.weights_[10:20] / 8.0
    assert not np.allclose(unit, mapping.weights_[:10])
    assert np.abs(mapping.weights_[10:]).max() <= 8.0


@pytest.mark.parametrize(
    "n_components, weight_scale, match",
    [
        ((10, 20), "auto", "one weight scale per block"),
        ((10, 20), (1.0,), "one positive number per block"),
        ((10, 20), (1.0, -2.0), "one positive number per block"),
        (10, (1.0, 2.0), "one block size per scale"),
        ((10, 0), (1.0, 2.0), "positive int"),
        ((), (), "positive int"),
    ],
)
def test_bad_blocks_are_named(n_components, weight_scale, match):
    X = np.zeros((5, 2))
    X[:, 0] = np.arange(5)
    mapping = RandomMappingFeatures(n_components, weight_scale=weight_scale)
    with pytest.raises(ValueError, match=match):
        mapping.fit(X)
