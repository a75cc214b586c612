"""RMRegressor: ridge regression in a random mapping space."""

import warnings
from dataclasses import replace
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted

from rmr_sklearn._base import (
    ENGINE_PARAMETER_CONSTRAINTS,
    PredictsRows,
    RMRBase,
    default_mapping_parameters,
    engine_parameters,
)
from rmr_sklearn._calibration import (
    held_out_predictions,
    held_out_references,
    remainder_groups,
    sums_match,
)
from rmr_sklearn._choosing.penalty import penalty_for, penalty_weights_of
from rmr_sklearn._compat import Hidden, Interval, StrOptions, fit_context
from rmr_sklearn._mapping import (
    MAPPING_DEFAULTS,
    MAPPING_PARAMETER_CONSTRAINTS,
    block_sizes,
    feature_map_of,
    warn_if_scaling_does_not_suit,
)
from rmr_sklearn._model import (
    FittedModel,
    as_grid,
    averaged_model,
    grid_points,
    solved_model,
    state_of_0_2,
)
from rmr_sklearn._progress import report_step
from rmr_sklearn._sgd import (
    check_sgd_input,
    sgd_coef,
    sgd_epoch,
    sgd_fit,
    sgd_settings,
    sgd_start,
)
from rmr_sklearn._solve import CLOSED_FORM_SOLVERS
from rmr_sklearn._stats import block_rows, check_gram_fits_memory

__all__ = ["RMRegressor", "average_of", "keeps_stats"]


def keeps_stats(estimator):
    """The deprecated ``keep_stats`` of an RMRegressor: None when not set,
    else its value, with a FutureWarning (for the caller of ``fit``)."""
    if estimator.keep_stats == "deprecated":
        return None
    warnings.warn(
        "keep_stats is deprecated since 0.2.0 and will be removed in 0.3.0: fit "
        "now keeps the statistics that partial_fit needs; call compact() on a "
        "fitted model to drop them.",
        FutureWarning,
        stacklevel=4,
    )
    return estimator.keep_stats


_SGD_HAS_NO_STATS = (
    "was fitted with solver='sgd', which keeps no statistics; refit it with a "
    "closed-form solver"
)


class RMRegressor(
    PredictsRows, RMRBase, MultiOutputMixin, RegressorMixin, BaseEstimator
):
    """Random Mapping Regression: ridge regression on ``s = g(W x + b)``.

    The inputs are mapped by a :class:`RandomMappingFeatures` mapping and a
    linear model ``y = coef_ s + intercept_`` is fitted in the mapped space,
    either in closed form from additive sufficient statistics (streamed over
    row blocks, so memory does not grow with the number of points) or by
    stochastic gradient descent. By default the weight scale and the penalty
    are chosen from the data (``weight_scale_``, ``alpha_``).

    Read more in the :ref:`User Guide <defaults>`.

    Parameters
    ----------
    n_components : int, default=2000
        Mapping dimension M.
    activation : {"sin", "cos", "sigmoid", "tanh", "linear"} or callable, \
            default="sin"
        Activation of the mapping; see :class:`RandomMappingFeatures`.
    weight_scale : float or "auto", default="auto"
        Spread of the random weights, relative to standardised coordinates
        when ``standardize=True``; see :class:`RandomMappingFeatures`.
        ``"auto"`` searches scales sqrt(2) apart, from a rule fitted on the
        defaults suite, scoring each by the penalty criterion below on the
        data (for large data on fewer features, or a random share of the rows
        and the same share of the features, the scale then rescaled to the
        whole), never above the scale where uniform weights can no longer fit
        the data (about 0.85 ``n_components**(1/d)``), and on past a plateau
        where the model predicts held-out rows worse than their nearest row
        does; with ``solver="sgd"``, which keeps no statistics, the rule
        alone.
    weight_distribution : {"uniform", "normal", "student_t"}, default="uniform"
        Distribution of the random weights; see :class:`RandomMappingFeatures`.
    bias_distribution : {"phase", "scaled"}, default="phase"
        Distribution of the bias: random phases U[0, 2π), or the weights' own
        (the paper's); see :class:`RandomMappingFeatures`.
    sampling : {"random", "halton"}, default="random"
        Independent draws of the weights, or the points of a scrambled
        Halton sequence; see :class:`RandomMappingFeatures`.
    standardize : bool, default=True
        Centre and scale X (learned in ``fit``, or from the first
        ``partial_fit`` batch) before the projection.
    input_bounds : array-like of shape (n_features, 2), default=None
        ``(min, max)`` of each input column, known before the data: the
        standardisation is then taken from them instead of learned from X
        (see :class:`RandomMappingFeatures`). For ``partial_fit`` over data
        streamed in spatial order, whose first batch does not span the domain.
    alpha : float or "auto", default="auto"
        Ridge penalty on the coefficients (the intercept is not penalised),
        on the scale of the summed squared error, as in
        :class:`~sklearn.linear_model.Ridge`. ``"auto"`` chooses it among
        ``r * lambda_max`` for r from 1e-5 to 100 (``lambda_max`` the largest
        eigenvalue of the centred Gram matrix) by exact leave-one-out
        cross-validation on up to 1000 rows (a random 1000 of up to 4000,
        while that is cheaper than a GCV of the statistics: nearly the same
        absolute penalty serves all rows), else by generalised cross-validation from
        the statistics (guarded against degrees of freedom near n); it is
        chosen again, by GCV, at each ``partial_fit``. With ``solver="sgd"`` the same
        objective is used: SGD's per-sample penalty is ``alpha`` divided by the
        (weighted) number of samples seen, and ``"auto"`` is a per-sample
        penalty of 1e-4 (SGDRegressor's default).
    block_penalty : array-like of shape (n_blocks,), default=None
        For a multi-scale mapping (``n_components`` a sequence of blocks), the
        factor of each block's penalty: block k's coefficients are penalised
        by ``alpha * block_penalty[k]`` ("auto" then chooses the common
        ``alpha``). Fine blocks penalised far more than coarse ones (1e4 to
        1e8 times) add detail only where data supports it, and leave holes to
        the coarse shape; :class:`RMRegressorCV` searches these factors. None
        penalises every feature alike. Closed-form solvers only.
    solver : {"auto", "cholesky", "svd", "pinv", "sgd"}, default="auto"
        - ``"cholesky"``: Cholesky solve of the normal equations; falls back,
          with a ``LinAlgWarning``, to ``"pinv"`` when they are singular.
        - ``"svd"``: eigendecomposition of the Gram matrix (the SVD of the
          feature matrix).
        - ``"pinv"``: minimum-norm least squares; with ``alpha=0`` this is the
          paper's ``β = S⁺ y``.
        - ``"sgd"``: averaged stochastic gradient descent over row blocks
          (scikit-learn's :class:`~sklearn.linear_model.SGDRegressor`, one per
          target), for online learning.
        - ``"auto"``: ``"cholesky"``.
    fit_intercept : bool, default=True
        Fit an unpenalised intercept.
    keep_stats : bool, default="deprecated"
        Deprecated since 0.2.0, removed in 0.3.0: ``fit`` now keeps its M x M
        sufficient statistics (``stats_``), so ``partial_fit`` continues it
        exactly; :meth:`compact` drops them. ``keep_stats=False`` still drops
        them after ``fit``.
    algorithm : {"auto", "direct", "nufft"}, default="auto"
        How the sufficient statistics (and predictions) are computed:
        ``"direct"`` maps row blocks on threads (any activation);
        ``"nufft"`` uses non-uniform FFTs for sin and cos mappings of 1 to 3
        input columns (``pip install "rmr_sklearn[fast]"``), about n + M²
        work instead of n M²; ``"auto"`` picks by a cost model calibrated by
        ``benchmarks/calibrate_fourier.py``, and uses direct without finufft,
        for other mappings, or where the transform's grid would be too large
        (raw coordinates of a wide extent). Results agree to about 1e-14.
    batch_size : int, default=None
        Rows mapped at a time. None picks about 32 MiB of features per block.
        Results do not depend on it beyond floating-point rounding.
    n_jobs : int, default=None
        Threads that map and sum row blocks (or run the nufft backend's
        transforms). None means as many as BLAS has (the cores, or the limit
        of ``threadpoolctl.threadpool_limits`` or ``OMP_NUM_THREADS``), or a
        :obj:`joblib.parallel_config` context's n_jobs where that is more;
        -1 means all cores; predictions map row blocks on as many. Results do
        not depend on it beyond floating-point rounding: on the jacksboro DEM
        at the default alpha, test predictions with 1 and 2 threads differ by
        5e-13 relative at most (``benchmarks/bench_summation_order.py``).
    random_state : int, RandomState instance or None, default=None
        Seeds the mapping (an int gives the same W as
        ``RandomMappingFeatures(random_state=...)``) and SGD's shuffling.
    learning_rate : {"invscaling", "constant"}, default="invscaling"
        SGD step schedule: ``eta0 / t**power_t`` or ``eta0``. (scikit-learn's
        ``"optimal"`` diverges on sin features with small penalties.)
    eta0 : float or "auto", default="auto"
        Initial SGD step. ``"auto"`` is the normalised least-mean-squares
        step, ``1 / mean |s|²`` over the first block of features, which is stable
        whatever ``n_components``.
    power_t : float, default=0.25
        Exponent of the inverse-scaling schedule.
    max_iter : int, default=20
        Maximum number of SGD epochs in ``fit``.
    tol : float or None, default=1e-4
        SGD stops when an epoch's mean training loss has not improved by
        ``tol`` for 5 consecutive epochs; None runs ``max_iter`` epochs.
    average : bool or int, default=True
        Averaged SGD; an int starts averaging after that many samples.
    shuffle : bool, default=True
        Shuffle the rows before each SGD epoch.

    Attributes
    ----------
    mapping_ : RandomMappingFeatures
        The fitted mapping.
    alpha_ : float
        The penalty used (``alpha``, or the one "auto" chose).
    weight_scale_ : float or tuple of float
        The weight scale used (``weight_scale``, or the one "auto" chose); one
        per block for a multi-scale mapping.
    coef_ : ndarray of shape (n_components,) or (n_targets, n_components)
        Coefficients in the mapped space.
    intercept_ : float or ndarray of shape (n_targets,)
        Intercept.
    n_iter_ : int
        Passes over the data: SGD epochs (each ``partial_fit`` call adds one);
        1 for the closed-form solvers, which read the data once.
    stats_ : SufficientStats
        The sufficient statistics the coefficients solve, kept by the
        closed-form solvers until :meth:`compact`; ``partial_fit`` adds to
        them.
    n_features_in_ : int
        Number of features seen during ``fit``.
    feature_names_in_ : ndarray of shape (n_features,)
        Names of features seen during ``fit``, defined only when X has feature
        names that are all strings.

    See Also
    --------
    RandomMappingFeatures : The mapping on its own.
    sklearn.linear_model.Ridge : The same model on given features.
    sklearn.kernel_ridge.KernelRidge : Exact kernel counterpart, O(n²) memory.

    Notes
    -----
    The closed-form fit never materialises the (n_samples, n_components)
    feature matrix: each block of rows is mapped, its contribution to
    ``SᵀS``, ``Sᵀy`` and the sums is added in float64, and the block is
    dropped. float32 X is mapped in float32 (several times faster) with the
    sums still in float64.

    ``partial_fit`` over batches gives the coefficients of one ``fit`` on
    all of them (to rounding) exactly when the mapping does not depend on the
    first batch and the penalty is chosen alike: ``standardize=False`` (or
    ``input_bounds``), a numeric ``weight_scale`` (an "auto" one is chosen on
    the first batch), and a numeric ``alpha`` or an "auto" one on more than
    4000 rows in all (``partial_fit`` chooses it by GCV on the running
    statistics, which ``fit`` uses from there; below, ``fit`` may
    cross-validate on the rows). With ``standardize=True`` the
    standardisation is that of the first batch.

    :meth:`fit_mapped` fits the model on a mapping and statistics made
    elsewhere: the hook through which :class:`RMRegressorCV` and
    :class:`BaggedRMR` make the RMRegressor they own.

    References
    ----------
    .. [1] Liu, X., Li, D., He, Y. "Random Mapping Method for Large-Scale
       Terrain Modeling." AAAI Conference on Artificial Intelligence, 2022.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.uniform(-3, 3, size=(500, 2))
    >>> y = np.sin(X[:, 0]) * np.cos(X[:, 1])
    >>> model = RMRegressor(n_components=200, weight_scale=4, random_state=0)
    >>> X_new = rng.uniform(-3, 3, size=(100, 2))
    >>> y_new = np.sin(X_new[:, 0]) * np.cos(X_new[:, 1])
    >>> bool(model.fit(X, y).score(X_new, y_new) > 0.99)
    True
    >>> model.coef_.shape
    (200,)
    """

    _parameter_constraints: dict = {
        **MAPPING_PARAMETER_CONSTRAINTS,
        **ENGINE_PARAMETER_CONSTRAINTS,
        "alpha": [Interval(Real, 0, None, closed="left"), StrOptions({"auto"})],
        "block_penalty": ["array-like", None],
        "solver": [StrOptions({*CLOSED_FORM_SOLVERS, "sgd"})],
        "fit_intercept": ["boolean"],
        "keep_stats": ["boolean", Hidden(StrOptions({"deprecated"}))],
        "learning_rate": [StrOptions({"invscaling", "constant"})],
        "eta0": [Interval(Real, 0, None, closed="neither"), StrOptions({"auto"})],
        "power_t": [Interval(Real, 0, None, closed="left")],
        "max_iter": [Interval(Integral, 1, None, closed="left")],
        "tol": [Interval(Real, 0, None, closed="left"), None],
        "average": ["boolean", Interval(Integral, 1, None, closed="left")],
        "shuffle": ["boolean"],
    }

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
        alpha="auto",
        block_penalty=None,
        solver="auto",
        fit_intercept=True,
        keep_stats="deprecated",
        algorithm="auto",
        batch_size=None,
        n_jobs=None,
        random_state=None,
        learning_rate="invscaling",
        eta0="auto",
        power_t=0.25,
        max_iter=20,
        tol=1e-4,
        average=True,
        shuffle=True,
    ):
        self.n_components = n_components
        self.activation = activation
        self.weight_scale = weight_scale
        self.weight_distribution = weight_distribution
        self.bias_distribution = bias_distribution
        self.sampling = sampling
        self.standardize = standardize
        self.input_bounds = input_bounds
        self.alpha = alpha
        self.block_penalty = block_penalty
        self.solver = solver
        self.fit_intercept = fit_intercept
        self.keep_stats = keep_stats
        self.algorithm = algorithm
        self.batch_size = batch_size
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.learning_rate = learning_rate
        self.eta0 = eta0
        self.power_t = power_t
        self.max_iter = max_iter
        self.tol = tol
        self.average = average
        self.shuffle = shuffle

    # -- what the base needs --------------------------------------------------

    def _mapping_parameters(self):
        return default_mapping_parameters(self)

    def _engine_parameters(self):
        return engine_parameters(self)

    def _penalty_weights(self):
        """The per-feature penalty weights of ``block_penalty``, or an error
        naming what does not fit it (raised before anything fitted changes)."""
        return penalty_weights_of(self.get_params(deep=False))

    # -- the fitted model -----------------------------------------------------

    def __sklearn_is_fitted__(self):
        return "_fitted" in self.__dict__

    def _model(self):
        check_is_fitted(self)
        return self._fitted

    @property
    def mapping_(self):
        """The fitted mapping (:class:`RandomMappingFeatures`)."""
        return self._model().mapping

    @property
    def coef_(self):
        """Coefficients in the mapped space, (n_components,) or
        (n_targets, n_components)."""
        coef = self._model().coef
        return coef[:, 0] if self._fitted.single_target else coef.T

    @property
    def intercept_(self):
        """Intercept, a float or (n_targets,)."""
        intercept = self._model().intercept
        return float(intercept[0]) if self._fitted.single_target else intercept

    @property
    def alpha_(self):
        """The penalty used (``alpha``, or the one "auto" chose)."""
        return self._model().alpha

    @property
    def weight_scale_(self):
        """The weight scale used (one per block of a multi-scale mapping)."""
        return self._model().mapping.weight_scale_

    @property
    def n_iter_(self):
        """Passes over the data."""
        return self._model().n_iter

    @property
    def domain_(self):
        """The training data's bounding box, shape (n_features, 2)."""
        return self._model().domain.box

    @property
    def stats_(self):
        """The statistics the coefficients solve (until :meth:`compact`)."""
        stats = self._model().stats
        if stats is None:
            raise AttributeError(
                f"This RMRegressor has no stats_: it {self._fitted.no_stats_reason}."
            )
        return stats

    def _set_model(self, model):
        self._fitted = model
        return self

    def __setstate__(self, state):
        if "coef_" in state and "_fitted" not in state:
            state = state_of_0_2(state)
        super().__setstate__(state)

    def compact(self):
        """Drop what only continuing the fit needs, leaving a small model.

        A fitted model keeps its M x M sufficient statistics (``stats_``), so
        that ``partial_fit`` continues it exactly and ``predict`` can give a
        standard deviation; for saving, ``compact()`` drops them (and SGD's
        state), leaving the mapping, its standardisation and the coefficients
        (as scikit-learn's ``sparsify()`` shrinks a linear model).

        Returns
        -------
        self : object
            The same estimator, compact.
        """
        self._warn_if_compact_breaks_calibration()
        return self._set_model(self._model().compact())

    # -- what prediction needs (PredictsRows) --------------------------------

    def _target_shape(self):
        return self._fitted.single_target, self._fitted.n_targets

    def _training_domain(self):
        return self._fitted.domain

    def _row_predictors(self, return_std):
        model, engine = self._fitted, self._engine_parameters()
        posterior = model.posterior(type(self).__name__) if return_std else None

        def predict_mean(X):
            return model.predict(X, **engine)

        def predict_std(X):
            return model.std(
                X, posterior, batch_size=engine["batch_size"], n_jobs=engine["n_jobs"]
            )

        return predict_mean, predict_std if return_std else None

    def _grid_values(self, xs, ys, return_std):
        model, engine = self._fitted, self._engine_parameters()
        posterior = model.posterior(type(self).__name__) if return_std else None
        grid = model.grid(xs, ys, **engine)
        if not return_std:
            return grid, None
        std = model.std(
            grid_points(xs, ys),
            posterior,
            batch_size=engine["batch_size"],
            n_jobs=engine["n_jobs"],
        )
        return grid, as_grid(std, xs, ys)

    # -- what calibrate needs (CalibratesPredictions) ------------------------

    def _uncertainty_calibration(self):
        return self._model().calibration

    def _set_uncertainty_calibration(self, calibration):
        self._set_model(replace(self._fitted, calibration=calibration))

    def _held_out_predictions(self, data, plan, rows):
        """Each held-out set's model, solved with this model's penalty from
        the groups' statistics (one labelled pass), at its rows."""
        model = self._fitted
        references = held_out_references(
            model.solver, model.stats, model.intercept, model.coef.shape[0], plan
        )
        group_stats = self._held_out_group_stats(data, plan, references)
        return held_out_predictions(
            feature_map_of(model.mapping),
            group_stats,
            plan,
            rows,
            {
                "alpha": model.alpha,
                "solver": model.solver,
                "fit_intercept": model.fit_intercept,
                "penalty_weights": model.penalty_weights,
            },
            with_posterior=model.stats is not None,
        )

    def _held_out_group_stats(self, data, plan, references):
        """The statistics of each group of ``plan``, one labelled pass. For
        numpy rows that sum as the kept statistics do (the rows fitted on),
        the groups that no held-out set leaves out are not mapped: their sum
        is the kept statistics less the other groups' (on the 2-D plan the
        blocks never held out, 40% to 55% of the rows of bench_uncertainty's
        data sets)."""
        model = self._fitted
        rest = remainder_groups(plan)
        if (
            data.is_dask
            or model.stats is None
            or not rest
            or not sums_match(model.stats, data.Y, data.sample_weight)
        ):
            return self._stats(
                model.mapping, data, *references, plan.labels, n_groups=plan.n_groups
            )
        mapped = ~np.isin(plan.labels, rest)
        group_stats = self._stats(
            model.mapping,
            data.subset(mapped),
            *references,
            plan.labels[mapped],
            n_groups=plan.n_groups,
        )
        remainder = model.stats.copy()
        for part in group_stats:
            remainder = remainder - part
        group_stats[rest[0]] = remainder
        return group_stats

    # -- fitting ------------------------------------------------------------

    def _solved(
        self,
        mapping,
        stats,
        single_target,
        domain,
        *,
        rows=None,
        alpha=None,
        near=None,
    ):
        """The closed-form model of ``stats``: the penalty ``alpha``, or
        this estimator's (for "auto" chosen by leave-one-out on ``rows``,
        ``(X, Y, sample_weight)`` of the rows summed, when given and few,
        from the penalty ``near`` when known; else by GCV on the
        statistics), then solved. The one solve of every fit, partial_fit
        and hook."""
        report_step(
            "choosing the penalty and solving"
            if alpha is None and self.alpha == "auto"
            else "solving"
        )
        penalty_weights = self._penalty_weights()
        if alpha is None:
            alpha = penalty_for(
                self.alpha,
                feature_map_of(mapping),
                stats,
                self.fit_intercept,
                rows=rows,
                penalty_weights=penalty_weights,
                near=near,
            )
        return solved_model(
            mapping,
            stats,
            alpha,
            solver=self.solver,
            fit_intercept=self.fit_intercept,
            single_target=single_target,
            domain=domain,
            penalty_weights=penalty_weights,
        )

    def _sgd_model(self, mapping, data, state, domain, rng):
        """SGD over ``data``: a whole fit (``state`` None), or one epoch over
        a batch that continues ``state``."""
        seen = 0.0 if state is None else state.weight_seen
        settings = sgd_settings(
            self.get_params(deep=False), seen + data.sample_weight.sum()
        )
        featurize = feature_map_of(mapping)
        batch_size = self.batch_size or block_rows(
            mapping.weights_.shape[0], data.X.dtype.itemsize
        )
        arrays = (data.X, data.Y, data.sample_weight)
        if state is None:
            state = sgd_fit(featurize, *arrays, rng, settings, batch_size)
        else:
            sgd_epoch(state, featurize, *arrays, rng, settings, batch_size)
        coef, intercept = sgd_coef(state)
        return FittedModel(
            mapping,
            coef,
            intercept,
            settings["alpha"],
            data.single_target,
            self.fit_intercept,
            "sgd",
            domain,
            sgd_state=state,
            no_stats_reason=_SGD_HAS_NO_STATS,
            n_iter=state.n_iter,
        )

    def _fit_on(self, mapping, data, domain, *, stats=None):
        """The model of ``data`` on a fitted ``mapping``: SGD epochs, or the
        solve of ``stats`` (summed here from ``data`` when None); ``domain``
        None is ``data``'s."""
        if self.solver == "sgd":
            if domain is None:
                domain = self._domain_for(data)
            rng = check_random_state(self.random_state)
            return self._sgd_model(mapping, data, None, domain, rng)
        if stats is None:
            (stats,) = self._stats(mapping, data, *self._references(data, mapping))
        rows, alpha = None, None
        near = data.penalty_hints.get(mapping.weight_scale_)
        if self.alpha == "auto" and self.block_penalty is None:
            alpha = data.chosen_penalties.get(mapping.weight_scale_)
        if self.alpha == "auto" and alpha is None:
            n_components = feature_map_of(mapping).n_components
            rows = data.penalty_rows(
                n_components, self.random_state, walked=near is not None
            )
        if domain is None:
            domain = self._domain_for(data)
        return self._solved(
            mapping,
            stats,
            data.single_target,
            domain,
            rows=rows,
            alpha=alpha,
            near=near,
        )

    # -- public API ---------------------------------------------------------

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y, sample_weight=None):
        """Fit the mapping and the ridge model.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Training coordinates (float32 input is mapped in float32).
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Target values.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the samples. A row of zero weight is as
            absent (scikit-learn's convention): it is left out, of the
            automatic choices and of ``domain_`` too.

        Returns
        -------
        self : object
            Fitted estimator.
        """
        check_sgd_input(self.solver, X)
        self._penalty_weights()
        self._check_statistics_fit_memory()
        keep_stats = keeps_stats(self)
        data = self._validate_training(
            X, y, sample_weight, reset=True, drop_zero_weight=True
        )
        params = self._fit_mapping_parameters()
        weight_scale = self._weight_scale_for(
            data, params, self.fit_intercept, search=self.solver != "sgd"
        )
        mapping = self._mapping_for(data, params, weight_scale=weight_scale)
        model = self._fit_on(mapping, data, None)
        return self._set_model(model.compact() if keep_stats is False else model)

    def _check_statistics_fit_memory(self):
        """Refuse, before the weight-scale search (which may take long), M x
        M statistics that cannot fit in memory; SGD keeps none."""
        if self.solver != "sgd":
            check_gram_fits_memory(sum(block_sizes(self.n_components)))

    @fit_context(prefer_skip_nested_validation=True)
    def fit_mapped(
        self,
        mapping,
        stats=None,
        *,
        X=None,
        y=None,
        sample_weight=None,
        domain=None,
        single_target=None,
    ):
        """Fit the ridge model on a given, fitted mapping, from statistics
        summed elsewhere: the hook through which meta-estimators
        (:class:`RMRegressorCV`, :class:`BaggedRMR`) make the RMRegressor
        they own.

        The mapping is used as it is (no weight scale is chosen, no
        standardisation learned); this estimator's other parameters (``alpha``,
        ``solver``, ``fit_intercept``, ``block_penalty``, the engine's) apply.

        Parameters
        ----------
        mapping : RandomMappingFeatures
            A fitted mapping; it becomes ``mapping_``.
        stats : SufficientStats, default=None
            The statistics of the training rows under ``mapping``, e.g. summed
            by other processes or in one pass for many models. None sums them
            from X and y. Closed-form solvers only.
        X, y, sample_weight : array-like, default=None
            The training rows. With ``stats`` they are optional: when given,
            an "auto" alpha is chosen by leave-one-out on them as ``fit``
            does; without, by GCV from the statistics. ``solver="sgd"``
            runs its epochs over them.
        domain : Domain, default=None
            The training domain to keep; None takes X's. Needed without X.
        single_target : bool, default=None
            Whether y is 1-d; needed without y.

        Returns
        -------
        self : object
            Fitted estimator.
        """
        check_is_fitted(mapping)
        if X is None:
            if stats is None or domain is None or single_target is None:
                raise ValueError(
                    "fit_mapped needs the training rows X, y, or their stats with "
                    "the domain and single_target."
                )
            if self.solver == "sgd":
                raise ValueError("solver='sgd' fits on rows: pass X and y.")
            self.n_features_in_ = mapping.n_features_in_
            self.__dict__.pop("feature_names_in_", None)
            model = self._solved(mapping, stats, single_target, domain)
        else:
            check_sgd_input(self.solver, X)
            self._penalty_weights()
            data = self._validate_training(X, y, sample_weight, reset=True)
            model = self._fit_on(mapping, data, domain, stats=stats)
        # The columns are the mapping's: a model fitted on rows without names
        # (a meta-estimator's share of them) takes the names it was fitted on.
        if hasattr(mapping, "feature_names_in_"):
            self.feature_names_in_ = mapping.feature_names_in_
        return self._set_model(model)

    @fit_context(prefer_skip_nested_validation=True)
    def partial_fit(self, X, y, sample_weight=None):
        """Update the model with one batch of data.

        With ``solver="sgd"`` this is one SGD epoch over the batch. With the
        closed-form solvers the batch's statistics are added to the running
        ones (``stats_``) and the model is re-solved exactly (an "auto"
        penalty chosen again by GCV from the running statistics). The first
        call draws the mapping, learns the standardisation and, for an "auto"
        weight scale, chooses it, all from its batch.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            A batch of coordinates.
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Its targets.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the batch's samples; a row of zero weight
            is left out, as in ``fit``.

        Returns
        -------
        self : object
            Updated estimator.
        """
        check_sgd_input(self.solver, X)
        self._penalty_weights()
        self._check_statistics_fit_memory()
        first_call = not self.__sklearn_is_fitted__()
        data = self._validate_training(
            X, y, sample_weight, reset=first_call, drop_zero_weight=True
        )
        if first_call:
            params = self._fit_mapping_parameters()
            weight_scale = self._weight_scale_for(
                data, params, self.fit_intercept, search=self.solver != "sgd"
            )
            mapping = self._mapping_for(data, params, weight_scale=weight_scale)
            previous = None
        else:
            self._check_continuation(data)
            mapping, previous = self._fitted.mapping, self._fitted
        if not data.is_dask:
            warn_if_scaling_does_not_suit(mapping, data.X, first_call)
        previous_domain = None if first_call else previous.domain
        if self.solver == "sgd":
            rng = check_random_state(self.random_state)
            domain = self._domain_for(data, previous=previous_domain)
            if first_call:
                state = sgd_start(
                    data.Y, data.sample_weight, rng, self.get_params(deep=False)
                )
            else:
                state = previous.sgd_state
            return self._set_model(self._sgd_model(mapping, data, state, domain, rng))
        if first_call:
            references = self._references(data, mapping)
        else:
            references = (previous.stats.y_offset, previous.stats.s_offset)
        (batch,) = self._stats(mapping, data, *references)
        stats = batch if first_call else previous.stats + batch
        domain = self._domain_for(data, previous=previous_domain)
        # The running statistics have no rows to cross-validate on: GCV.
        return self._set_model(self._solved(mapping, stats, data.single_target, domain))

    def _check_continuation(self, data):
        """Errors for a partial_fit that cannot continue the fitted model."""
        model = self._fitted
        if self.solver == "sgd" and model.sgd_state is None:
            reason = (
                model.no_stats_reason
                if model.solver == "sgd"
                else "was fitted with a closed-form solver, which SGD cannot "
                "continue; call fit with solver='sgd' first"
            )
            raise ValueError(f"This RMRegressor {reason}.")
        if self.solver != "sgd" and model.stats is None:
            raise ValueError(
                f"This RMRegressor {model.no_stats_reason}; partial_fit cannot "
                "continue it exactly."
            )
        single_target = data.single_target
        n_given = 1 if single_target else data.Y.shape[1]
        if n_given != model.n_targets or single_target != model.single_target:
            fitted = (
                "1-d y" if model.single_target else f"y of {model.n_targets} columns"
            )
            given = "1-d y" if single_target else f"y of {n_given} columns"
            raise ValueError(
                f"This RMRegressor was fitted with {fitted} but partial_fit got "
                f"{given}; pass y of the same shape as in the first fit."
            )


def average_of(models, no_stats_reason):
    """A new fitted RMRegressor whose model is the average of those of
    fitted RMRegressors ``models`` that share one mapping (see
    :func:`~rmr_sklearn._model.averaged_model`), with the parameters of
    ``models[0]``; ``no_stats_reason`` is what ``partial_fit`` and
    ``return_std`` say of it, after "This RMRegressor"."""
    average = averaged_model([model._model() for model in models], no_stats_reason)
    result = clone(models[0])
    result.n_features_in_ = models[0].n_features_in_
    if hasattr(models[0], "feature_names_in_"):
        result.feature_names_in_ = models[0].feature_names_in_
    return result._set_model(average)
