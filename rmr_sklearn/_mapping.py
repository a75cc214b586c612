"""Random mapping ``s = g(W x + b)``: weight drawing, activations, transformer."""

import warnings
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from scipy.special import expit, ndtr, ndtri
from scipy.stats import qmc
from sklearn.base import (
    BaseEstimator,
    ClassNamePrefixFeaturesOutMixin,
    TransformerMixin,
)
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted, validate_data

from rmr_sklearn._choosing.weight_scale import rule_scale
from rmr_sklearn._compat import Interval, StrOptions, check_sample_weight, fit_context
from rmr_sklearn._sin import sin_inplace

__all__ = [
    "BOUNDED_ACTIVATIONS",
    "MAPPING_DEFAULTS",
    "FeatureMap",
    "RandomMappingFeatures",
    "block_sizes",
    "feature_map_of",
    "fitted_mapping",
    "mapping_blocks",
    "warn_if_scaling_does_not_suit",
]

# The defaults of every estimator's mapping parameters, in one place. They
# were chosen on the suite of benchmarks/bench_defaults.py: uniform weights
# with random phases lost at most 0.004 R² to the best of six families on nine
# data sets, and n_components=2000 reaches the terrain targets (DEM test RMSE
# 31 m against 41 m at 1000) with the penalty kept at 1e-5 lambda_max or more.
MAPPING_DEFAULTS = {
    "n_components": 2000,
    "activation": "sin",
    "weight_scale": "auto",
    "weight_distribution": "uniform",
    "bias_distribution": "phase",
    "sampling": "random",
    "standardize": True,
    "input_bounds": None,
}


def _sigmoid(z):
    return expit(z, out=z)


def _linear(z):
    return z


# In-place where numpy allows it: a block of features is the largest array a fit
# holds, and a second copy of it would double the fit's memory.
ACTIVATIONS = {
    "sin": sin_inplace,
    "cos": lambda z: np.cos(z, out=z),
    "tanh": lambda z: np.tanh(z, out=z),
    "sigmoid": _sigmoid,
    "linear": _linear,
}

# Activations whose values stay within [-1, 1] whatever the input.
BOUNDED_ACTIVATIONS = ("sin", "cos", "tanh", "sigmoid")

WEIGHT_DISTRIBUTIONS = ("uniform", "normal", "student_t")
BIAS_DISTRIBUTIONS = ("phase", "scaled")
SAMPLINGS = ("random", "halton")

# Degrees of freedom of the Student-t weights: the spectral density of the
# Matern-5/2 kernel, whose heavier tails than the Gaussian's mix scales.
STUDENT_T_DOF = 5


def draw_mapping(
    n_components,
    n_features,
    weight_scale,
    distribution,
    bias,
    random_state,
    sampling="random",
):
    """Draw the random weights ``W`` (M x N) and bias ``b`` (M) of a mapping.

    The draws are nested: row ``j`` of ``[W | b]`` comes from the stream after
    rows ``0..j-1`` (one array is drawn, row by row), so the first ``m`` rows
    do not depend on ``n_components``; and ``W`` is ``weight_scale`` times a
    unit draw, so with the same seed every scale has the same directions.
    This is what lets one pass over the data serve every mapping dimension.

    Parameters
    ----------
    n_components : int
        Mapping dimension M.
    n_features : int
        Input dimension N.
    weight_scale : float
        Spread of W: ``"uniform"`` U[-s, s]; ``"normal"`` N(0, s²);
        ``"student_t"`` s times a multivariate Student-t with
        ``STUDENT_T_DOF`` degrees of freedom (shared by a row's entries).
    distribution : {"uniform", "normal", "student_t"}
        Distribution of W.
    bias : {"phase", "scaled"}
        ``"phase"``: b ~ U[0, 2π), the random phases of random Fourier
        features; ``"scaled"``: b drawn as one more entry of W (the paper's
        U[-s, s] for uniform weights).
    random_state : int, RandomState instance or None
        Source of randomness.
    sampling : {"random", "halton"}, default="random"
        How the unit draws are made: independent uniforms, or the points of
        a scrambled Halton sequence (quasi-random: they fill the unit cube
        evenly, without the clusters and gaps of independent draws), mapped
        through the same quantile functions. Halton points are nested too.

    Returns
    -------
    weights : ndarray of shape (n_components, n_features)
    bias : ndarray of shape (n_components,)
    """
    rng = check_random_state(random_state)
    extra = STUDENT_T_DOF if distribution == "student_t" else 0
    if sampling == "halton":
        unit = qmc.Halton(d=n_features + 1 + extra, scramble=True, seed=rng).random(
            n_components
        )
    elif distribution == "uniform":
        unit = rng.uniform(size=(n_components, n_features + 1))
    else:
        unit = None
    if distribution == "uniform":
        entries = 2.0 * unit - 1.0
        phases = unit[:, -1]
    else:
        if unit is None:
            normal = rng.standard_normal(size=(n_components, n_features + 1 + extra))
        else:
            # Quantiles of points strictly inside the cube (Halton's first
            # point may be 0).
            normal = ndtri(np.clip(unit, 1e-12, 1 - 1e-12))
        entries = normal[:, : n_features + 1]
        if extra:
            chi2 = np.sum(normal[:, n_features + 1 :] ** 2, axis=1, keepdims=True)
            entries = entries / np.sqrt(chi2 / STUDENT_T_DOF)
        phases = ndtr(normal[:, n_features])
    weights = np.ascontiguousarray(weight_scale * entries[:, :-1])
    if bias == "phase":
        return weights, 2 * np.pi * phases
    return weights, weight_scale * entries[:, -1]


def block_sizes(n_components):
    """The block sizes of ``n_components``: ``[n]`` for an int, else its
    entries, each a positive int (or an error naming the fix)."""
    if isinstance(n_components, Integral):
        return [int(n_components)]
    sizes = np.asarray(n_components, dtype=object).ravel().tolist()
    if not sizes or not all(
        isinstance(m, Integral) and not isinstance(m, bool) and m >= 1 for m in sizes
    ):
        raise ValueError(
            "n_components must be a positive int, or a sequence of them (one per "
            f"block of a multi-scale mapping); got {n_components!r}."
        )
    return [int(m) for m in sizes]


def mapping_blocks(n_components, weight_scale):
    """The ``(n_components, weight_scale)`` blocks of a mapping's parameters.

    One int ``n_components`` is one block, with ``weight_scale`` a number or
    "auto"; a sequence of ints is one block each, and then ``weight_scale``
    holds one number per block (a multi-scale mapping: coarse features that
    carry the shape across holes beside fine ones for detail).

    Returns
    -------
    blocks : list of (int, float or "auto")
    """
    sizes = block_sizes(n_components)
    if isinstance(n_components, Integral):
        if not isinstance(weight_scale, (str, Real)):
            raise ValueError(
                f"weight_scale={weight_scale!r} gives several scales but "
                f"n_components={n_components} one block; give one block size per "
                "scale, e.g. n_components=(300, 1700), weight_scale=(1.0, 8.0)."
            )
        return [(sizes[0], weight_scale)]
    if isinstance(weight_scale, str):
        raise ValueError(
            f"weight_scale='auto' chooses one scale, but n_components={n_components!r} "
            "makes a mapping of several blocks: give one weight scale per block, "
            "e.g. weight_scale=(1.0, 8.0), or let RMRegressorCV search them "
            f"(RMRegressorCV(n_components=[{tuple(sizes)}], cv=BlockKFold(...)))."
        )
    scales = np.atleast_1d(np.asarray(weight_scale, dtype=np.float64)).ravel()
    if scales.size != len(sizes) or not np.all(np.isfinite(scales) & (scales > 0)):
        raise ValueError(
            f"weight_scale must hold one positive number per block of n_components="
            f"{n_components!r} ({len(sizes)}); got {weight_scale!r}."
        )
    return [(int(m), float(scale)) for m, scale in zip(sizes, scales, strict=True)]


def _block_random_state(random_state, block):
    """The draw of a block: block 0 uses ``random_state`` itself (a one-block
    mapping is the single-scale one); later blocks of an int seed get streams
    of their own, so each block's draws stay nested in its own size."""
    if block == 0 or not isinstance(random_state, (Integral, np.integer)):
        return random_state
    return int(np.random.SeedSequence([int(random_state), block]).generate_state(1)[0])


def draw_blocks(blocks, n_features, distribution, bias, random_state, sampling):
    """``W`` and ``b`` of a mapping of ``blocks`` (see :func:`mapping_blocks`
    with numeric scales), the blocks' rows stacked in order."""
    parts = [
        draw_mapping(
            n_block,
            n_features,
            scale,
            distribution,
            bias,
            _block_random_state(random_state, k),
            sampling,
        )
        for k, (n_block, scale) in enumerate(blocks)
    ]
    if len(parts) == 1:
        return parts[0]
    return (
        np.ascontiguousarray(np.vstack([weights for weights, _ in parts])),
        np.concatenate([bias for _, bias in parts]),
    )


def map_features(X, weights, bias, mean, scale, activation):
    """Compute ``g(W ((X - mean) / scale) + b)`` in the precision of ``X``.

    Centring happens before the product, in X's own dtype: folding ``-W mean``
    into the bias would subtract two large numbers in float32 and lose the
    coordinates' precision at UTM magnitudes.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32 or float64
        Already validated input rows.
    weights : ndarray of shape (n_components, n_features)
    bias : ndarray of shape (n_components,)
    mean, scale : ndarray of shape (n_features,) or None
        Standardisation; None skips it.
    activation : str or callable
        Key of ``ACTIVATIONS`` or a function of the projected array.

    Returns
    -------
    S : ndarray of shape (n_samples, n_components), dtype of X
    """
    dtype = X.dtype
    if mean is not None:
        X = (X - mean.astype(dtype, copy=False)) / scale.astype(dtype, copy=False)
    Z = X @ weights.T.astype(dtype, copy=False)
    Z += bias.astype(dtype, copy=False)
    if callable(activation):
        return np.asarray(activation(Z), dtype=dtype)
    return ACTIVATIONS[activation](Z)


@dataclass(frozen=True)
class FeatureMap:
    """What the engine needs of a fitted mapping: ``g(W (x - mean) / scale + b)``.

    A plain value (picklable when the activation is), so backends, threads and
    dask tasks take it instead of an estimator. Calling it maps rows.

    Attributes
    ----------
    weights : ndarray of shape (n_components, n_features)
    bias : ndarray of shape (n_components,)
    mean, scale : ndarray of shape (n_features,) or None
        Standardisation; None when the mapping is applied to X as given.
    activation : str or callable
    """

    weights: np.ndarray
    bias: np.ndarray
    mean: np.ndarray | None
    scale: np.ndarray | None
    activation: object

    @property
    def n_components(self):
        return self.weights.shape[0]

    @property
    def n_features(self):
        return self.weights.shape[1]

    def __call__(self, X):
        return map_features(
            X, self.weights, self.bias, self.mean, self.scale, self.activation
        )


def scale_from_variance(mean, variance):
    """Standard deviations, with 1 for columns of zero spread (as StandardScaler
    does), so a constant coordinate is centred and left alone instead of
    dividing by zero."""
    scale = np.sqrt(variance)
    scale[scale <= 10 * np.finfo(np.float64).eps * np.maximum(np.abs(mean), 1.0)] = 1.0
    return scale


def bounds_mean_and_scale(input_bounds, n_features):
    """Centre and standard deviation of points spread uniformly over a box
    ``[(min_1, max_1), ..., (min_N, max_N)]``: the standardisation to use when
    the inputs' extent is known before the data (a survey's bounds)."""
    bounds = np.asarray(input_bounds, dtype=np.float64)
    if bounds.shape != (n_features, 2) or not np.isfinite(bounds).all():
        raise ValueError(
            f"input_bounds must hold a finite (min, max) pair for each of the "
            f"{n_features} input columns, shape ({n_features}, 2); got shape "
            f"{bounds.shape}."
        )
    low, high = bounds[:, 0], bounds[:, 1]
    if np.any(high <= low):
        raise ValueError(
            f"input_bounds must have min < max in every column; got {bounds.tolist()}."
        )
    return (low + high) / 2, (high - low) / np.sqrt(12.0)


def weighted_mean_and_scale(X, sample_weight):
    """Sample-weighted mean and standard deviation of each column, in float64."""
    X64 = np.asarray(X, dtype=np.float64)
    mean = np.average(X64, axis=0, weights=sample_weight)
    variance = np.average((X64 - mean) ** 2, axis=0, weights=sample_weight)
    return mean, scale_from_variance(mean, variance)


MAPPING_PARAMETER_CONSTRAINTS = {
    "n_components": [Interval(Integral, 1, None, closed="left"), "array-like"],
    "activation": [StrOptions(set(ACTIVATIONS)), callable],
    "weight_scale": [
        Interval(Real, 0, None, closed="neither"),
        StrOptions({"auto"}),
        "array-like",
    ],
    "weight_distribution": [StrOptions(set(WEIGHT_DISTRIBUTIONS))],
    "bias_distribution": [StrOptions(set(BIAS_DISTRIBUTIONS))],
    "sampling": [StrOptions(set(SAMPLINGS))],
    "standardize": ["boolean"],
    "input_bounds": ["array-like", None],
    "random_state": ["random_state"],
}


class RandomMappingFeatures(
    ClassNamePrefixFeaturesOutMixin, TransformerMixin, BaseEstimator
):
    """Random mapping features ``s = g(W x + b)``.

    The input is (optionally) standardised, projected by a random matrix ``W``
    with a random bias ``b``, both drawn once, and passed through an elementwise
    activation ``g``. In the mapped space a terrain surface is close to linear,
    which is what :class:`RMRegressor` exploits.

    Read more in the :ref:`User Guide <mapping>`.

    Parameters
    ----------
    n_components : int or sequence of int, default=2000
        Mapping dimension M, the number of output features. A sequence makes
        a multi-scale mapping of one block per entry, each with its own weight
        scale (``weight_scale`` then gives one per block): its features are
        the blocks' side by side, and :class:`RMRegressor` can penalise each
        block on its own (``block_penalty``). See :ref:`holes`.
    activation : {"sin", "cos", "sigmoid", "tanh", "linear"} or callable, \
            default="sin"
        Elementwise activation g. A callable receives the projected float
        array of shape (n_samples, n_components) (it may modify it in place)
        and returns an array of the same shape. ``"linear"`` is the paper's
        negative control.
    weight_scale : float or "auto", default="auto"
        Spread of the random weights W: U[-weight_scale, weight_scale] for
        ``weight_distribution="uniform"``, N(0, weight_scale²) for
        ``"normal"``. With ``standardize=True`` it is relative to standardised
        coordinates (unit standard deviation), so the same value suits data in
        metres and data in degrees; with ``standardize=False`` it applies to X
        as given. The larger, the finer the detail the features resolve.
        ``"auto"`` takes it from the data's size by a rule fitted on the
        defaults suite (``weight_scale_`` records it); :class:`RMRegressor`
        searches from there with the targets. A multi-scale mapping takes a
        sequence, one scale per block of ``n_components``.
    weight_distribution : {"uniform", "normal", "student_t"}, default="uniform"
        Distribution of W: uniform (the paper's), normal (random Fourier
        features of a Gaussian kernel), or a multivariate Student-t with 5
        degrees of freedom (of a Matérn-5/2 kernel: heavier tails, a mixture
        of scales).
    bias_distribution : {"phase", "scaled"}, default="phase"
        ``"phase"``: b ~ U[0, 2π), the random phases of random Fourier
        features; ``"scaled"``: b has W's distribution and scale (the paper's
        U[-weight_scale, weight_scale] with uniform weights).
    sampling : {"random", "halton"}, default="random"
        How W and b are drawn from their distributions: independently
        (``"random"``), or as the points of a scrambled Halton sequence
        (``"halton"``), which spread the frequencies evenly, without the
        gaps of independent draws. On the tiles of a DEM (500 features each)
        Halton draws were 9% more accurate and allowed finer weight scales;
        for one model of 2000 features they were as accurate as random ones
        (see :ref:`tiles`).
    standardize : bool, default=True
        Learn the sample-weighted mean and standard deviation of X in ``fit``
        (from the first batch in ``partial_fit``) and centre and scale X before
        the projection, in X's precision. This makes raw projected coordinates
        (UTM eastings near 500,000 m) work as well as centred ones. With
        ``False`` the mapping does not depend on the data at all.
    input_bounds : array-like of shape (n_features, 2), default=None
        ``(min, max)`` of each input column, known before the data (a survey's
        extent): with ``standardize=True`` the standardisation is then that of
        points spread uniformly over these bounds (centre, and width / √12)
        instead of being learned from X. Use it to stream data with
        ``partial_fit`` in spatial order (tiles, scan lines), where the first
        batch is not representative of the rest.
    random_state : int, RandomState instance or None, default=None
        Seeds the draw of W and b. With the same seed and weight scale,
        ``n_components=m`` gives exactly the first m output columns of
        ``n_components=M > m``, and every weight scale the same directions.
        The first block of a multi-scale mapping is drawn as a one-block
        mapping would be; the others from streams of their own.

    Attributes
    ----------
    weights_ : ndarray of shape (n_components, n_features)
        The random projection W, as drawn.
    weight_scale_ : float or tuple of float
        The weight scale used (``weight_scale``, or the one "auto" chose); one
        per block for a multi-scale mapping.
    bias_ : ndarray of shape (n_components,)
        The random bias b.
    mean_ : ndarray of shape (n_features,) or None
        Sample-weighted mean of the training X; None when ``standardize=False``.
    scale_ : ndarray of shape (n_features,) or None
        Sample-weighted standard deviation of the training X (1 for constant
        columns); None when ``standardize=False``.
    n_features_in_ : int
        Number of features seen during ``fit``.
    feature_names_in_ : ndarray of shape (n_features,)
        Names of features seen during ``fit``, defined only when X has feature
        names that are all strings.

    See Also
    --------
    RMRegressor : Ridge regression on these features.
    sklearn.kernel_approximation.RBFSampler : Random Fourier features of an RBF
        kernel, ``cos(W x + b)`` with Gaussian W.

    Notes
    -----
    float32 input is mapped in float32 (numpy's float32 ``sin`` is several times
    faster than float64), float64 input in float64.

    References
    ----------
    .. [1] Liu, X., Li, D., He, Y. "Random Mapping Method for Large-Scale
       Terrain Modeling." AAAI Conference on Artificial Intelligence, 2022.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RandomMappingFeatures
    >>> X = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 1.0]])
    >>> mapping = RandomMappingFeatures(5, weight_scale=2.0, random_state=0).fit(X)
    >>> mapping.transform(X).shape
    (3, 5)
    >>> small = RandomMappingFeatures(2, weight_scale=2.0, random_state=0).fit(X)
    >>> bool(np.allclose(small.transform(X), mapping.transform(X)[:, :2]))
    True
    """

    _parameter_constraints: dict = dict(MAPPING_PARAMETER_CONSTRAINTS)

    def __init__(
        self,
        n_components=MAPPING_DEFAULTS["n_components"],
        *,
        activation=MAPPING_DEFAULTS["activation"],
        weight_scale=MAPPING_DEFAULTS["weight_scale"],
        weight_distribution=MAPPING_DEFAULTS["weight_distribution"],
        bias_distribution=MAPPING_DEFAULTS["bias_distribution"],
        sampling=MAPPING_DEFAULTS["sampling"],
        standardize=MAPPING_DEFAULTS["standardize"],
        input_bounds=MAPPING_DEFAULTS["input_bounds"],
        random_state=None,
    ):
        self.n_components = n_components
        self.activation = activation
        self.weight_scale = weight_scale
        self.weight_distribution = weight_distribution
        self.bias_distribution = bias_distribution
        self.sampling = sampling
        self.standardize = standardize
        self.input_bounds = input_bounds
        self.random_state = random_state

    def _validate_input(self, X, *, reset):
        return validate_data(
            self,
            X,
            reset=reset,
            dtype=[np.float64, np.float32],
            ensure_min_samples=(
                2 if reset and self.standardize and self.input_bounds is None else 1
            ),
        )

    def _draw(self, n_features, mean, scale, n_samples=None):
        """Draw W and b for ``n_features`` inputs and set the standardisation:
        ``mean`` and ``scale``, unless ``input_bounds`` sets it. An "auto"
        weight scale follows the rule for ``n_samples`` rows."""
        blocks = mapping_blocks(self.n_components, self.weight_scale)
        if self.standardize and self.input_bounds is not None:
            mean, scale = bounds_mean_and_scale(self.input_bounds, n_features)
        if blocks[0][1] == "auto":
            blocks = [
                (
                    blocks[0][0],
                    rule_scale(
                        n_samples, n_features, blocks[0][0], self.weight_distribution
                    ),
                )
            ]
        scales = tuple(float(block_scale) for _, block_scale in blocks)
        one_block = isinstance(self.n_components, Integral)
        self.weight_scale_ = scales[0] if one_block else scales
        self.weights_, self.bias_ = draw_blocks(
            blocks,
            n_features,
            self.weight_distribution,
            self.bias_distribution,
            self.random_state,
            self.sampling,
        )
        self.mean_, self.scale_ = (mean, scale) if self.standardize else (None, None)
        return self

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y=None, sample_weight=None):
        """Learn the standardisation of X and draw the random mapping.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training coordinates.
        y : None
            Ignored.
        sample_weight : array-like of shape (n_samples,), default=None
            Weights for the mean and standard deviation of X.

        Returns
        -------
        self : object
            Fitted transformer.
        """
        X = self._validate_input(X, reset=True)
        sample_weight = check_sample_weight(sample_weight, X)
        mean = scale = None
        if self.standardize and self.input_bounds is None:
            mean, scale = weighted_mean_and_scale(X, sample_weight)
        # The rule counts weights as repeated rows (scikit-learn's convention).
        return self._draw(X.shape[1], mean, scale, float(sample_weight.sum()))

    def partial_fit(self, X, y=None, sample_weight=None):
        """Fit on the first batch; later batches are only checked.

        The standardisation is learned from the first batch and then kept:
        changing it would change every feature already computed downstream
        (the sufficient statistics of :class:`RMRegressor` in particular).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            A batch of coordinates.
        y : None
            Ignored.
        sample_weight : array-like of shape (n_samples,), default=None
            Weights for the standardisation of the first batch.

        Returns
        -------
        self : object
            Fitted transformer.
        """
        if not hasattr(self, "weights_"):
            return self.fit(X, sample_weight=sample_weight)
        self._validate_input(X, reset=False)
        return self

    def transform(self, X):
        """Map X to the random feature space.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Coordinates to map.

        Returns
        -------
        S : ndarray of shape (n_samples, n_components)
            Mapped features, float32 for float32 input, float64 otherwise.
        """
        check_is_fitted(self)
        X = self._validate_input(X, reset=False)
        return feature_map_of(self)(X)

    @property
    def _n_features_out(self):
        return self.weights_.shape[0]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.transformer_tags.preserves_dtype = ["float64", "float32"]
        return tags


def feature_map_of(mapping):
    """The :class:`FeatureMap` of a fitted :class:`RandomMappingFeatures`."""
    return FeatureMap(
        mapping.weights_,
        mapping.bias_,
        mapping.mean_,
        mapping.scale_,
        mapping.activation,
    )


def fitted_mapping(params, n_features, mean, scale, feature_names=None):
    """A fitted :class:`RandomMappingFeatures` with the given parameters, whose
    standardisation (used when ``params["standardize"]``) is ``mean`` and
    ``scale``, learned elsewhere: by an estimator from its validated rows, or
    from a dask array's moments.

    Parameters
    ----------
    params : dict
        Parameters of RandomMappingFeatures.
    n_features : int
        Number of input columns.
    mean, scale : ndarray of shape (n_features,) or None
    feature_names : ndarray of str, default=None
        Column names of the training X, if it had any.

    Returns
    -------
    mapping : RandomMappingFeatures
    """
    mapping = RandomMappingFeatures(**params)._draw(n_features, mean, scale)
    mapping.n_features_in_ = n_features
    if feature_names is not None:
        mapping.feature_names_in_ = feature_names
    return mapping


# A partial_fit batch is "far outside" the standardisation learned from the
# first batch when more than this share of its rows lie more than this many of
# the first batch's standard deviations from its mean, in some column.
_FAR_SHARE, _FAR_DEVIATIONS = 0.01, 4.0


def warn_if_scaling_does_not_suit(mapping, X, first_batch):
    """Warn when a partial_fit's standardisation of ``mapping``, learned from
    its first batch, does not suit the batch ``X``: a column without spread
    in the first batch, or a later batch far outside it (data streamed in
    spatial order)."""
    if mapping.mean_ is None or mapping.input_bounds is not None:
        return
    advice = (
        "Pass input_bounds (the extent of all the data, e.g. the survey's "
        "bounds) to set the standardisation up front, or feed the first batch "
        "from all over the domain."
    )
    if first_batch:
        flat = np.flatnonzero(np.ptp(X, axis=0) == 0)
        if flat.size:
            warnings.warn(
                f"partial_fit learns the standardisation from its first batch, "
                f"whose column(s) {flat.tolist()} do not vary; they get scale 1, "
                f"which later batches that do vary will not suit. {advice}",
                UserWarning,
                stacklevel=3,
            )
        return
    deviations = np.abs(X - mapping.mean_) / mapping.scale_
    share = float(np.mean((deviations > _FAR_DEVIATIONS).any(axis=1)))
    if share > _FAR_SHARE:
        warnings.warn(
            f"{share:.0%} of this partial_fit batch's rows lie more than "
            f"{_FAR_DEVIATIONS:g} standard deviations from the mean of the first "
            f"batch, from which the standardisation was learned; the model will "
            f"fit them poorly. {advice}",
            UserWarning,
            stacklevel=3,
        )
