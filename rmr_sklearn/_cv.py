"""RMRegressorCV: K-fold search over n_components, alpha and weight_scale in one
pass over the data per weight scale."""

import functools
import warnings
from dataclasses import dataclass, field
from numbers import Integral, Real

import numpy as np
from scipy.linalg import LinAlgWarning
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin

from rmr_sklearn._base import (
    ENGINE_PARAMETER_CONSTRAINTS,
    DelegatesToFitted,
    RMRBase,
    engine_parameters,
)
from rmr_sklearn._choosing.grids import search_grid
from rmr_sklearn._choosing.penalty import block_penalty_weights
from rmr_sklearn._choosing.scoring import (
    SCORERS,
    best_candidate,
    gap_rmse,
    grid_positions,
    score_splits,
    search_results,
)
from rmr_sklearn._choosing.splitters import (
    BlockKFold,
    checked_splits,
    fold_labels,
    gap_labels,
)
from rmr_sklearn._compat import Interval, StrOptions, fit_context
from rmr_sklearn._mapping import MAPPING_DEFAULTS, MAPPING_PARAMETER_CONSTRAINTS
from rmr_sklearn._parallel import thread_count
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn._stats import check_gram_fits_memory

__all__ = ["RMRegressorCV"]

# Spatial folds choose for the holes; the candidates they may choose from are
# those within 2% of the best RMSE at random gaps (shuffled folds of this
# many splits), which keeps the accuracy between the samples.
_SPATIAL_GAP_TOLERANCE = 0.02


class RMRegressorCV(
    DelegatesToFitted, RMRBase, MultiOutputMixin, RegressorMixin, BaseEstimator
):
    """Random Mapping Regression with a K-fold search over n_components, alpha
    and weight_scale, at about the cost of one fit per weight scale.

    The sufficient statistics of the ridge problem are additive and the random
    mappings nested (the first m features do not depend on the mapping
    dimension), so one streaming pass per weight scale at the largest
    ``n_components`` gives the statistics of every fold; the training
    statistics of fold k are the total minus fold k; an m-feature model uses
    their leading m x m block; one Cholesky factor per (fold, alpha) serves
    every m; and the validation error is a quadratic form of the fold's
    statistics, ``SSE_k = yy_k - 2 betaᵀc_k + betaᵀG_k beta`` (plus intercept
    terms). No feature matrix is ever materialised. The scores are those of
    :class:`~sklearn.model_selection.GridSearchCV` over :class:`RMRegressor`
    on the same folds and grid.

    Parameters
    ----------
    n_components : int or array-like of int, default=None
        Mapping dimensions to search. None searches ten evenly spaced values up
        to the default ``n_components`` of :class:`RMRegressor` (2000), or up
        to the number of rows when there are fewer. The cost is that of one
        pass at the largest value. A list holding one sequence of block sizes,
        such as ``[(300, 1700)]``, searches that multi-scale mapping instead:
        its per-block ``weight_scales`` and ``block_penalties`` (see
        :ref:`holes`).
    alphas : float or array-like of float, default=None
        Ridge penalties to search (on the scale of the summed squared error,
        as in :class:`RMRegressor`). Each costs about one Cholesky
        factorisation at the largest ``n_components`` per fold. None searches
        ``sum_w * 10**k`` for k from -5 to 2 (``sum_w`` the total sample
        weight, the number of rows without weights), which spans the penalties
        ``alpha="auto"`` chooses among for sin features.
    weight_scales : float or array-like of float, default=None
        Spreads of the random weights to search; each costs one pass over the
        data. None searches six scales a factor 2 apart around the scale
        ``RandomMappingFeatures(weight_scale="auto")`` takes for the data,
        from 1/8 to 4 times it. For a multi-scale mapping each entry is a
        sequence, one scale per block; None searches the finest block at
        that scale (for the mapping's total size) times 1/2, 1 and 2, with
        each coarser block 4 or 16 times coarser than the next.
    block_penalties : array-like of shape (n_candidates, n_blocks), \
            default=None
        Multi-scale mappings only: the per-block penalty factors to search
        (see ``block_penalty`` of :class:`RMRegressor`). All come from the
        same pass. None searches block k of B penalised ``r**(k / (B - 1))``
        times block 0, for r = 1, 1e2, 1e4, 1e6 and 1e8 (blocks listed
        coarse to fine, the fine ones penalised more).
    activation : {"sin", "cos", "sigmoid", "tanh", "linear"} or callable, \
            default="sin"
        Activation of the mapping; see :class:`RandomMappingFeatures`.
    weight_distribution : {"uniform", "normal", "student_t"}, default="uniform"
        Distribution of the random weights; see :class:`RandomMappingFeatures`.
    bias_distribution : {"phase", "scaled"}, default="phase"
        Distribution of the bias; see :class:`RandomMappingFeatures`.
    sampling : {"random", "halton"}, default="random"
        Independent or quasi-random (Halton) draws of the weights; see
        :class:`RandomMappingFeatures`.
    standardize : bool, default=True
        Centre and scale X before the projection. The standardisation is
        learned **once, from all of X** (sample-weighted), not per fold as
        ``GridSearchCV`` would: every fold then shares one mapping, which is
        what makes the single pass possible. Its effect on the scores is
        small (the fold means and deviations are close to the global ones);
        with ``standardize=False`` the mapping does not depend on the data
        and every score equals GridSearchCV's.
    cv : int, cross-validation generator or iterable, default=None
        Splitting strategy: None for 5 folds, an int for that many folds, a
        splitter, or an iterable of (train, test) index arrays, as in
        :func:`~sklearn.model_selection.check_cv`, except that the folds of
        None and an int are shuffled (``KFold(shuffle=True)``, seeded by
        ``random_state``): unshuffled folds of data stored in spatial order
        (a raster's rows, scan lines) are strips of the terrain. For hole
        filling pass :class:`~rmr_sklearn.BlockKFold`, which holds out whole
        regions (see :ref:`holes`). When the splits partition the rows
        (KFold, GroupKFold, LeaveOneGroupOut, ...) one pass serves all folds;
        otherwise (ShuffleSplit, repeated splits) each split's statistics are
        accumulated on their own, still without materialising features.
    gap_tolerance : "auto", float >= 0 or None, default="auto"
        Keeps the accuracy between the samples when ``cv`` holds out whole
        regions. With a number, every candidate is also scored on shuffled
        5-fold splits of the rows ("gaps", from the same pass: one group per
        fold and gap fold), and the chosen one is the best on ``cv`` among the
        candidates whose RMSE at the gaps is within a factor
        ``1 + gap_tolerance`` of the smallest. None chooses the best on ``cv``
        alone, as GridSearchCV does. "auto" is 0.02 when ``cv`` is a
        :class:`~rmr_sklearn.BlockKFold` (or verde's), None otherwise. A
        number needs folds that partition the rows, and holds one M x M
        matrix per (fold, gap fold) pair during each pass (see :ref:`holes`).
    scoring : {"neg_mean_squared_error", "neg_root_mean_squared_error", "r2"}, \
            default="neg_mean_squared_error"
        Score to maximise, computed from the statistics of the scored rows
        and averaged over targets. With ``sample_weight`` the scores are
        weighted.
    fit_intercept : bool, default=True
        Fit an unpenalised intercept.
    return_train_score : bool, default=False
        Also report each candidate's training score (``split{k}_train_score``,
        ``mean_train_score``, ``std_train_score``), at almost no extra cost.
    refit : bool, default=True
        Fit the best candidate on all the data, from the statistics already
        summed (no further pass), so that ``predict`` works directly.
    algorithm : {"auto", "direct", "nufft"}, default="auto"
        How the statistics of the folds are computed; see
        :class:`RMRegressor`. The nufft backend takes all folds in one plan,
        one strength vector per fold.
    batch_size : int, default=None
        Rows mapped at a time; None picks about 32 MiB of features per block.
    n_jobs : int, default=None
        Threads that map and sum row blocks, as in
        :class:`RMRegressor`: None means as many as BLAS has, -1 all cores.
    random_state : int, RandomState instance or None, default=None
        Seeds the mapping, shared by all candidates and folds. An int gives
        the mapping of ``RMRegressor(random_state=...)``.

    Attributes
    ----------
    cv_results_ : dict of numpy (masked) ndarrays
        Keyed as :class:`~sklearn.model_selection.GridSearchCV`'s: ``params``,
        ``param_alpha``, ``param_n_components``, ``param_weight_scale``
        (and ``param_block_penalty`` for a multi-scale mapping),
        ``split{k}_test_score``, ``mean_test_score``, ``std_test_score``,
        ``rank_test_score`` (and the train scores with
        ``return_train_score=True``), and with a gap tolerance
        ``mean_gap_rmse``, each candidate's RMSE at the gaps. Candidates are
        in :class:`~sklearn.model_selection.ParameterGrid` order. There are
        no fit or score times: the candidates are not fitted one by one.
    best_index_ : int
        Index of the chosen candidate in ``cv_results_``: the top of
        ``rank_test_score``, or with a gap tolerance the best of the
        candidates within it (as a callable ``refit`` of GridSearchCV
        chooses).
    best_params_ : dict
        Parameters of the best candidate (``alpha``, ``n_components``,
        ``weight_scale``), ready for ``RMRegressor(**best_params_)``.
    best_score_ : float
        Mean cross-validated score of the best candidate.
    n_components_ : int or tuple of int
        Selected mapping dimension (the block sizes of a multi-scale one).
    alpha_ : float
        Selected penalty.
    weight_scale_ : float or tuple of float
        Selected weight scale (one per block of a multi-scale mapping).
    block_penalty_ : tuple of float or None
        Selected per-block penalty factors; None for a one-block mapping.
    n_splits_ : int
        Number of cross-validation splits.
    gap_tolerance_ : float or None
        The gap tolerance used ("auto" resolved).
    best_estimator_ : RMRegressor
        The best candidate fitted on all the data (with ``refit=True``); its
        ``random_state`` is the integer seed of the mapping, so fitting it
        again reproduces it.
    mapping_ : RandomMappingFeatures
        The refitted model's mapping.
    coef_ : ndarray of shape (n_components,) or (n_targets, n_components)
        The refitted model's coefficients.
    intercept_ : float or ndarray of shape (n_targets,)
        The refitted model's intercept.
    n_features_in_ : int
        Number of features seen during ``fit``.
    feature_names_in_ : ndarray of shape (n_features,)
        Names of features seen during ``fit``, defined only when X has feature
        names that are all strings.

    See Also
    --------
    RMRegressor : The model being tuned.
    sklearn.model_selection.GridSearchCV : The same search, one fit per
        candidate and fold.
    sklearn.linear_model.RidgeCV : Ridge with a built-in search over alpha.

    Notes
    -----
    Cost: one pass over the data per weight scale at the largest
    ``n_components`` M (the same as one :class:`RMRegressor` fit), plus one
    M x M Cholesky factorisation per fold and alpha, and O(m²) work per
    candidate and fold. Memory: one M x M matrix per fold in addition to a
    fit's, refused up front (``MemoryError``) when it would not fit. With a
    gap tolerance, one per (fold, gap fold) pair during a pass and one per
    weight scale until the choice, and the gap folds' factorisations too.

    A system that is numerically singular (tiny alpha) is solved as
    :class:`RMRegressor` solves it, by the minimum-norm solution, with one
    ``LinAlgWarning`` for all those of the search (and one more if the refitted
    model's is).

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressorCV
    >>> rng = np.random.RandomState(0)
    >>> X = rng.uniform(-3, 3, size=(400, 2))
    >>> y = np.sin(X[:, 0]) * np.cos(X[:, 1]) + 0.05 * rng.normal(size=400)
    >>> search = RMRegressorCV(
    ...     n_components=[20, 50, 100], alphas=[1e-3, 1.0], random_state=0
    ... ).fit(X, y)
    >>> sorted(search.best_params_)
    ['alpha', 'n_components', 'weight_scale']
    >>> len(search.cv_results_["params"])  # 3 x 2 x the 6 default scales
    36
    >>> bool(search.best_score_ > -0.01)
    True
    >>> search.predict(X[:3]).shape
    (3,)
    """

    _parameter_constraints: dict = {
        "n_components": [
            Interval(Integral, 1, None, closed="left"),
            "array-like",
            None,
        ],
        "alphas": [Interval(Real, 0, None, closed="left"), "array-like", None],
        "weight_scales": [
            Interval(Real, 0, None, closed="neither"),
            "array-like",
            None,
        ],
        "block_penalties": ["array-like", None],
        "activation": MAPPING_PARAMETER_CONSTRAINTS["activation"],
        "weight_distribution": MAPPING_PARAMETER_CONSTRAINTS["weight_distribution"],
        "bias_distribution": MAPPING_PARAMETER_CONSTRAINTS["bias_distribution"],
        "sampling": MAPPING_PARAMETER_CONSTRAINTS["sampling"],
        "standardize": MAPPING_PARAMETER_CONSTRAINTS["standardize"],
        "cv": ["cv_object"],
        "gap_tolerance": [
            StrOptions({"auto"}),
            Interval(Real, 0, None, closed="left"),
            None,
        ],
        "scoring": [StrOptions(set(SCORERS))],
        "fit_intercept": ["boolean"],
        "return_train_score": ["boolean"],
        "refit": ["boolean"],
        **ENGINE_PARAMETER_CONSTRAINTS,
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        n_components=None,
        *,
        alphas=None,
        weight_scales=None,
        block_penalties=None,
        activation=MAPPING_DEFAULTS["activation"],
        weight_distribution=MAPPING_DEFAULTS["weight_distribution"],
        bias_distribution=MAPPING_DEFAULTS["bias_distribution"],
        sampling=MAPPING_DEFAULTS["sampling"],
        standardize=MAPPING_DEFAULTS["standardize"],
        cv=None,
        gap_tolerance="auto",
        scoring="neg_mean_squared_error",
        fit_intercept=True,
        return_train_score=False,
        refit=True,
        algorithm="auto",
        batch_size=None,
        n_jobs=None,
        random_state=None,
    ):
        self.n_components = n_components
        self.alphas = alphas
        self.weight_scales = weight_scales
        self.block_penalties = block_penalties
        self.activation = activation
        self.weight_distribution = weight_distribution
        self.bias_distribution = bias_distribution
        self.sampling = sampling
        self.standardize = standardize
        self.cv = cv
        self.gap_tolerance = gap_tolerance
        self.scoring = scoring
        self.fit_intercept = fit_intercept
        self.return_train_score = return_train_score
        self.refit = refit
        self.algorithm = algorithm
        self.batch_size = batch_size
        self.n_jobs = n_jobs
        self.random_state = random_state

    # -- what the base needs --------------------------------------------------

    def _mapping_parameters(self):
        # n_components and weight_scale are set per candidate.
        return {
            "activation": self.activation,
            "weight_distribution": self.weight_distribution,
            "bias_distribution": self.bias_distribution,
            "sampling": self.sampling,
            "standardize": self.standardize,
            "random_state": self.random_state,
        }

    def _engine_parameters(self):
        return engine_parameters(self)

    # -- one weight scale ----------------------------------------------------

    def _gap_tolerance(self):
        if self.gap_tolerance != "auto":
            return self.gap_tolerance
        cv = type(self.cv)
        spatial = issubclass(cv, BlockKFold) or (
            cv.__name__ == "BlockKFold" and cv.__module__.split(".")[0] == "verde"
        )
        return _SPATIAL_GAP_TOLERANCE if spatial else None

    def _split_stats(self, mapping, data, splits, labels, gap_labels=None):
        """The statistics of all rows, an iterator over the (train, test)
        statistics of every split, one split at a time, and one over the gap
        folds' (None without ``gap_labels``)."""
        y_offset, s_offset = self._references(data, mapping)
        if labels is not None:
            n_folds = len(splits) + 1  # the last: rows in no test set
            if gap_labels is None:
                parts = self._stats(
                    mapping, data, y_offset, s_offset, labels, n_groups=n_folds
                )
                gap_folds = None
            else:
                # One group per (fold, gap fold) cell: each fold and each gap
                # fold is a sum of cells, so one pass serves both partitions.
                n_gap = int(gap_labels.max()) + 1
                cells = self._stats(
                    mapping,
                    data,
                    y_offset,
                    s_offset,
                    labels * n_gap + gap_labels,
                    n_groups=n_folds * n_gap,
                )
                gap_folds = [_summed(cells[g::n_gap], copy=True) for g in range(n_gap)]
                parts = [
                    _summed(cells[k * n_gap : (k + 1) * n_gap], copy=False)
                    for k in range(n_folds)
                ]
                del cells
            total, folds = parts[-1], parts[:-1]
            for fold in folds:
                total.iadd(fold)
            gap_splits = (
                None
                if gap_folds is None
                else ((total - fold, fold) for fold in gap_folds)
            )
            return total, ((total - fold, fold) for fold in folds), gap_splits

        def stats_of(rows):
            (stats,) = self._stats(mapping, data.subset(rows), y_offset, s_offset)
            return stats

        (total,) = self._stats(mapping, data, y_offset, s_offset)

        def each_split():
            # Not a partition: each split's own statistics, one at a time.
            n_samples = data.n_samples
            for train, test in splits:
                test_stats = stats_of(test)
                complement = np.ones(n_samples, dtype=bool)
                complement[test] = False
                if np.array_equal(np.bincount(train, minlength=n_samples), complement):
                    yield total - test_stats, test_stats
                else:
                    yield stats_of(train), test_stats

        return total, each_split(), None

    # -- public API -------------------------------------------------------------

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y, sample_weight=None, groups=None):
        """Search the grid by cross-validation and refit the best candidate.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Training coordinates (float32 input is mapped in float32).
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Target values.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the samples, used in the fits, the
            standardisation and the scores.
        groups : array-like of shape (n_samples,), default=None
            Group labels for a group splitter (e.g.
            :class:`~sklearn.model_selection.GroupKFold`).

        Returns
        -------
        self : object
            Fitted estimator.
        """
        data = self._validate_training(X, y, sample_weight, reset=True)
        plan = self._plan(data, groups)
        scores = self._score_scales(data, plan)
        self._choose(plan, scores)
        self.__dict__.pop("best_estimator_", None)
        if self.refit:
            positions = [at for _, at in grid_positions(plan.grid)]
            total = scores.totals[positions[self.best_index_][0]]
            self.best_estimator_ = self._refit(data, plan.params, total)
        return self

    def _plan(self, data, groups):
        """What the search does: the grid and its distinct values, the
        mapping's seed, the splits and their fold labels, the gap folds, and
        the memory it needs (refused up front when it would not fit)."""
        grid = search_grid(
            {
                "n_components": self.n_components,
                "alphas": self.alphas,
                "weight_scales": self.weight_scales,
                "block_penalties": self.block_penalties,
                "weight_distribution": self.weight_distribution,
            },
            self.n_features_in_,
            data.sum_w,
        )
        # A multi-scale grid has one block structure and its block penalties.
        structure = grid["n_components"][0] if "block_penalty" in grid else None
        block_penalties = list(dict.fromkeys(grid.get("block_penalty", [None])))
        distinct = (
            [sum(structure)] if structure else sorted(set(grid["n_components"])),
            list(dict.fromkeys(grid["alpha"])),
            [block_penalty_weights(structure, b) for b in block_penalties],
        )
        # One mapping seed for every weight scale, fold and the refit; the
        # default folds are shuffled with it.
        params = self._fit_mapping_parameters()
        splits = checked_splits(
            self.cv,
            data.X,
            # A dask single target stays 1-d; a numpy one is a column.
            data.Y[:, 0] if data.single_target and data.Y.ndim == 2 else data.Y,
            groups,
            params["random_state"],
        )
        labels = fold_labels(splits, data.n_samples)
        if labels is None and data.is_dask:
            raise ValueError(
                "With a dask X, cv must partition the rows (KFold, GroupKFold, "
                "LeaveOneGroupOut, ...) so that one pass over the chunks gives every "
                "fold's statistics; the splits given overlap or leave rows out."
            )
        tolerance = self._gap_tolerance()
        gap_folds = None
        if tolerance is not None:
            if labels is None:
                raise ValueError(
                    f"gap_tolerance={tolerance!r} scores the gap folds from the "
                    "pass that sums the cv folds, which needs cv folds that "
                    "partition the rows; these splits overlap or leave rows out. "
                    "Use gap_tolerance=None with them."
                )
            gap_folds = gap_labels(data.n_samples, params["random_state"])
        plan = _SearchPlan(
            grid,
            structure,
            distinct,
            params,
            splits,
            labels,
            gap_folds,
            tolerance,
            thread_count(self.n_jobs, len(splits)),
        )
        _check_search_memory(plan)
        return plan

    def _score_scales(self, data, plan):
        """One pass over the data per weight scale: every candidate's scores
        on the splits (and the gap folds), and the statistics of all rows
        that the refit may need."""
        score = functools.partial(
            score_splits,
            grid=plan.distinct,
            fit_intercept=self.fit_intercept,
            n_threads=plan.n_threads,
        )
        scores = _ScaleScores()
        best = None  # (score, -position) of the best candidate so far
        for i_scale, weight_scale in enumerate(plan.grid["weight_scale"]):
            mapping = self._mapping_for(
                data,
                plan.params,
                n_components=plan.structure or plan.distinct[0][-1],
                weight_scale=weight_scale,
            )
            total, split_stats, gap_stats = self._split_stats(
                mapping, data, plan.splits, plan.labels, plan.gap_labels
            )
            test, train, singular = score(
                split_stats,
                scoring=self.scoring,
                return_train=self.return_train_score,
            )
            scores.test.append(test)
            scores.train.append(train)
            scores.singular += singular
            if gap_stats is not None:
                gap, _, singular = score(
                    gap_stats, scoring="neg_mean_squared_error", return_train=False
                )
                scores.gap.append(gap)
                scores.singular += singular
            if self.refit and gap_stats is not None:
                scores.totals[i_scale] = total  # the choice waits for every scale
            elif self.refit:
                candidate = _best_of_scale(test, plan.grid, i_scale)
                if best is None or candidate > best:
                    best, scores.totals = candidate, {i_scale: total}
            del total, split_stats, gap_stats
        if scores.singular:
            _warn_singular(plan, scores.singular)
        return scores

    def _choose(self, plan, scores):
        """``cv_results_`` and the choice: the best candidate on the splits,
        among those within the gap tolerance when there is one."""
        grid = plan.grid
        self.cv_results_ = search_results(
            grid,
            np.stack(scores.test, axis=1),
            np.stack(scores.train, axis=1) if self.return_train_score else None,
        )
        gaps = None
        if scores.gap:
            gaps = gap_rmse(grid, np.stack(scores.gap, axis=1))
            self.cv_results_["mean_gap_rmse"] = gaps
        self.n_splits_ = len(plan.splits)
        self.gap_tolerance_ = plan.tolerance
        self.best_index_ = best_candidate(
            self.cv_results_["mean_test_score"], gaps, plan.tolerance
        )
        self.best_params_ = self.cv_results_["params"][self.best_index_]
        self.best_score_ = float(self.cv_results_["mean_test_score"][self.best_index_])
        self.n_components_ = self.best_params_["n_components"]
        self.alpha_ = self.best_params_["alpha"]
        self.weight_scale_ = self.best_params_["weight_scale"]
        self.block_penalty_ = self.best_params_.get("block_penalty")

    def _refit(self, data, params, total):
        """The best candidate on all rows, solved from the summed statistics
        through RMRegressor's hook (no further pass over the data)."""
        best_params = {
            **params,
            "n_components": self.n_components_,
            "weight_scale": self.weight_scale_,
        }
        # Nested draws: this mapping is the first n_components_ rows of the
        # one the search used.
        mapping = self._mapping_for(data, best_params)
        best = RMRegressor(
            **best_params,
            alpha=self.alpha_,
            block_penalty=self.block_penalty_,
            fit_intercept=self.fit_intercept,
            **engine_parameters(self),
        )
        return best.fit_mapped(
            mapping,
            total.leading(mapping.weights_.shape[0]).copy(),
            domain=self._domain_for(data),
            single_target=data.single_target,
        )

    # -- delegation to best_estimator_ (DelegatesToFitted) -------------------

    _fitted_estimator_name = "best_estimator_"

    def _no_fitted_estimator(self):
        return (
            "This RMRegressorCV was fitted with refit=False, so it has only "
            "the search results (cv_results_, best_params_) and no model to "
            "predict with; fit it with refit=True, or fit "
            "RMRegressor(**best_params_)."
        )


def _summed(parts, *, copy):
    """The sum of statistics, into a copy of the first or into the first."""
    first = parts[0].copy() if copy else parts[0]
    return functools.reduce(lambda into, part: into.iadd(part), parts[1:], first)


def _best_of_scale(scores, grid, i_scale):
    """``(mean score, -position)`` of the best candidate of one weight scale,
    ordered as GridSearchCV ranks: the higher mean, then the earlier candidate
    in ParameterGrid order (non-finite means rank last)."""
    mean = scores.mean(axis=0)
    mean = np.where(np.isfinite(mean), mean, -np.inf)
    return max(
        (mean[at[1:]], -position)
        for position, (_, at) in enumerate(grid_positions(grid))
        if at[0] == i_scale
    )


@dataclass
class _SearchPlan:
    """What one RMRegressorCV fit searches, and how (see ``_plan``)."""

    grid: dict
    structure: tuple | None
    distinct: tuple
    params: dict
    splits: list
    labels: np.ndarray | None
    gap_labels: np.ndarray | None
    tolerance: float | None
    n_threads: int

    @property
    def n_gap_folds(self):
        return 0 if self.gap_labels is None else int(self.gap_labels.max()) + 1


@dataclass
class _ScaleScores:
    """The scores of every weight scale's pass, as they come."""

    test: list = field(default_factory=list)
    train: list = field(default_factory=list)
    gap: list = field(default_factory=list)
    singular: list = field(default_factory=list)
    # Weight scale position -> statistics of all rows, for the refit.
    totals: dict = field(default_factory=dict)


def _check_search_memory(plan):
    """Refuse, before the first pass, a search whose M x M matrices would not
    fit: per pass the folds (or a split and the total), or with gap folds
    their cells and the gap folds; the totals a refit may need (every scale's
    when the choice waits for all gap scores); and per scoring thread a
    split's training statistics and solve."""
    if plan.gap_labels is None:
        per_pass = len(plan.splits) + 1 if plan.labels is not None else 2
    else:
        per_pass = (len(plan.splits) + 2) * plan.n_gap_folds
    kept = len(plan.grid["weight_scale"]) if plan.tolerance is not None else 1
    held = per_pass + kept + 3 * plan.n_threads
    gaps = plan.gap_labels is not None
    try:
        check_gram_fits_memory(plan.distinct[0][-1], n_matrices=held)
    except MemoryError as exc:
        raise MemoryError(
            f"{exc} RMRegressorCV holds one such matrix per fold "
            + ("and gap fold pair " if gaps else "")
            + "besides those of the fit: fewer folds"
            + (" or gap_tolerance=None" if gaps else "")
            + " also help."
        ) from exc


def _warn_singular(plan, singular):
    """One warning for all the singular systems of the search."""
    n_solved = len(plan.splits) + plan.n_gap_folds
    n_systems = (
        n_solved
        * len(plan.grid["weight_scale"])
        * np.prod([len(values) for values in plan.distinct])
    )
    warnings.warn(
        f"{len(singular)} of the {n_systems} ridge systems of the search "
        "(split x weight_scale x n_components x alpha x block_penalty) are "
        "singular or not positive definite to working precision, e.g. "
        f"n_components={singular[0][0]}, alpha={singular[0][1]}; they use the "
        "minimum-norm solution (solver='pinv'), as RMRegressor would. "
        "Increase the smallest alpha to avoid this.",
        LinAlgWarning,
        stacklevel=4,
    )
