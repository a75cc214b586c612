"""BaggedRMR: the paper's split-and-average parallel training, and a pooled mode."""

import functools
from contextlib import nullcontext
from numbers import Integral

import numpy as np
from joblib import effective_n_jobs
from sklearn.base import BaseEstimator, MetaEstimatorMixin, RegressorMixin, clone
from sklearn.utils import check_random_state
from sklearn.utils.metadata_routing import (
    MetadataRouter,
    MethodMapping,
    process_routing,
)
from sklearn.utils.parallel import Parallel, delayed
from sklearn.utils.validation import check_is_fitted

from rmr_sklearn._base import (
    DelegatesToFitted,
    RMRBase,
    engine_parameters,
    mapping_seed,
)
from rmr_sklearn._choosing.penalty import penalty_rows, penalty_weights_of
from rmr_sklearn._compat import (
    HasMethods,
    Interval,
    StrOptions,
    fit_context,
    routing_enabled,
    validate_params,
)
from rmr_sklearn._engine import sufficient_stats
from rmr_sklearn._mapping import MAPPING_DEFAULTS, feature_map_of
from rmr_sklearn._parallel import compute_threads, single_threaded_blas, thread_count
from rmr_sklearn._regressor import RMRegressor, average_of, keeps_stats
from rmr_sklearn._row_split import (
    distinct_ranks,
    subset_labels,
    weighted_row_hashes,
)
from rmr_sklearn._sgd import check_sgd_input

__all__ = ["BaggedRMR"]

_MAX_SEED = np.iinfo(np.int32).max

_AVERAGE_HAS_NO_STATS = (
    "is the average of BaggedRMR members' coefficients, which no statistics "
    "solve to. Use BaggedRMR(combine='pooled', ...), whose model partial_fit "
    "continues exactly"
)

# A member that solves its own normal equations needs as many rows as
# RMRegressor.fit accepts.
_MIN_ROWS_PER_SOLVE = 2

# What the split counts: a weight counts as repeated rows.
_DISTINCT = "distinct training rows of positive weight (copies of a row count once)"


def subsets_of(labels, n_subsets):
    """The rows of each subset of ``labels``, one sorted index array each,
    so that a member reads its rows in data order."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_subsets + 1))
    return [order[bounds[k] : bounds[k + 1]] for k in range(n_subsets)]


def member_stats(feature_map, X, Y, sample_weight, references, engine, limit_blas):
    """A pooled member's work: the sufficient statistics of its rows under
    the shared mapping, with the shared references (so that they add)."""
    y_offset, s_offset = references
    with single_threaded_blas() if limit_blas else nullcontext():
        (stats,) = sufficient_stats(
            feature_map,
            X,
            Y,
            sample_weight,
            y_offset=y_offset,
            s_offset=s_offset,
            **engine,
        )
    return stats


def fit_member(member, mapping, rows, domain, limit_blas):
    """An averaged member: ``member`` (an unfitted RMRegressor) fitted on its
    rows ``(X, y, sample_weight)`` and the shared mapping, without keeping
    its statistics."""
    X, y, sample_weight = rows
    with single_threaded_blas() if limit_blas else nullcontext():
        member.fit_mapped(mapping, X=X, y=y, sample_weight=sample_weight, domain=domain)
    return member.compact()


class BaggedRMR(
    DelegatesToFitted, RMRBase, MetaEstimatorMixin, RegressorMixin, BaseEstimator
):
    """Parallel Random Mapping Regression: split the rows, fit members, combine.

    The training rows are split at random into ``n_estimators`` disjoint,
    near-equal subsets and each member fits the estimator's ridge model on its
    own subset, in parallel. A row's subset follows from a seeded hash of its
    values (x, y), not from its position, so copies of a row go to the same
    member and a sample weight of k is k copies of a row (scikit-learn's
    convention), with the same members. All members share one random mapping
    (drawn once, its standardisation learned from all training rows), so their
    models live in the same feature space and combine into a single model:

    - ``combine="average"``: each member solves its own subset and the
      coefficients are averaged, the parallel training of Liu et al. [1]_;
    - ``combine="pooled"``: the members' sufficient statistics are summed and
      solved once, which is exactly a single fit on all the rows.

    The combined model is an ordinary fitted :class:`RMRegressor`
    (``estimator_``): predicting costs the same as with one model.

    Parameters
    ----------
    estimator : RMRegressor, default=None
        The model each member fits; None means ``RMRegressor()``. Any
        configuration is accepted. Its ``random_state`` is replaced by this
        estimator's (which draws the shared mapping and the members' seeds) and
        its ``n_jobs`` by the threads each member gets from ``n_jobs``.
    n_estimators : int, default=2
        Number of members, i.e. of disjoint subsets of the rows.
    combine : {"average", "pooled"}, default="average"
        How members are combined: average of their coefficients, or one solve
        of their summed statistics (exact, needs a closed-form solver).
    n_jobs : int, default=None
        Total number of threads. Members run in parallel through joblib
        (threads by default, or any :func:`joblib.parallel_config` backend such
        as dask); with several members at once BLAS is limited to one thread
        inside each, so the machine is not oversubscribed. When there are fewer
        members than ``n_jobs``, each member's own engine gets the spare
        threads. None means as many as BLAS has (the cores, or the limit of
        ``threadpoolctl.threadpool_limits`` or ``OMP_NUM_THREADS``), or a
        :obj:`joblib.parallel_config` context's n_jobs where that is more, as
        for :class:`RMRegressor`; -1 means all cores.
    random_state : int, RandomState instance or None, default=None
        Seeds the shared mapping (an int draws the same mapping as
        ``RMRegressor(random_state=...)``), the hash that splits the rows and
        the members' seeds.
    verbose : int, default=0
        Verbosity of the joblib parallel loop.

    Attributes
    ----------
    estimator_ : RMRegressor
        The combined model, a fitted RMRegressor that predicts for this
        estimator. With ``combine="pooled"`` and ``keep_stats=True`` it keeps
        the pooled statistics, so its ``partial_fit`` continues exactly.
    mapping_ : RandomMappingFeatures
        The mapping shared by all members.
    coef_ : ndarray of shape (n_components,) or (n_targets, n_components)
        Coefficients of the combined model.
    intercept_ : float or ndarray of shape (n_targets,)
        Intercept of the combined model.
    estimators_coef_ : ndarray of shape (n_estimators, n_components) or \
            (n_estimators, n_targets, n_components)
        Each member's own coefficients; only with ``combine="average"``
        (pooled members do not solve).
    estimators_intercept_ : ndarray of shape (n_estimators,) or \
            (n_estimators, n_targets)
        Each member's own intercept; only with ``combine="average"``.
    estimators_samples_ : list of ndarray
        The indices of the training rows each member saw, one sorted array
        each, from the member of each row that the model keeps (one byte per
        training row up to 256 members, two up to 65,536).
    n_features_in_ : int
        Number of features seen during ``fit``.
    feature_names_in_ : ndarray of shape (n_features,)
        Names of features seen during ``fit``, defined only when X has feature
        names that are all strings.

    See Also
    --------
    RMRegressor : The single model; its ``n_jobs`` threads one exact fit.
    sklearn.ensemble.BaggingRegressor : Bagging of any regressor, by averaging
        predictions of independent models.

    Notes
    -----
    Averaging coefficients is the paper's choice: it costs one solve per
    member and no communication but an M-vector, and on large data it is
    close to the single fit (the paper: test MSE 3.22 with one model, 3.27
    with 16). On small data each member sees few rows and the average is
    shrunk towards the mean, so prefer few members or ``combine="pooled"``,
    whose result does not depend on ``n_estimators`` beyond rounding.

    The split deals out the distinct rows of positive weight: sorted by a
    seeded 64-bit hash of their values, they are cut into ``n_estimators``
    contiguous blocks whose numbers of distinct rows differ by at most one
    (so no member is empty); the copies of a row go together, rows of zero
    weight with the block their hash falls in, where they change nothing.
    Weighted and repeated rows therefore give the same members, and a weight
    of zero is the row's removal: with closed-form members, the same model up
    to rounding. Members' sizes in rows, or in weight, can differ where rows
    repeat or weights vary; the average is the plain mean of their
    coefficients, as in the paper.

    Dask arrays are accepted by ``fit`` (install ``rmr_sklearn[dask]``): the
    rows' hashes are computed on the workers chunk by chunk (9 bytes a row
    reach the client; the split equals the numpy one), the members'
    statistics as dask tasks over X's chunks and tree-summed; only M x M
    statistics reach the client.

    References
    ----------
    .. [1] Liu, X., Li, D., He, Y. "Random Mapping Method for Large-Scale
       Terrain Modeling." AAAI Conference on Artificial Intelligence, 2022.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import BaggedRMR, RMRegressor
    >>> rng = np.random.RandomState(0)
    >>> X = rng.uniform(-3, 3, size=(2000, 2))
    >>> y = np.sin(X[:, 0]) * np.cos(X[:, 1])
    >>> member = RMRegressor(n_components=200, weight_scale=2.0, alpha=1e-3)
    >>> bagged = BaggedRMR(member, n_estimators=4, random_state=0).fit(X, y)
    >>> bool(bagged.score(X, y) > 0.99)
    True
    >>> bagged.estimators_coef_.shape
    (4, 200)
    >>> pooled = BaggedRMR(member, n_estimators=4, combine="pooled", random_state=0)
    >>> single = RMRegressor(n_components=200, weight_scale=2.0, alpha=1e-3,
    ...                      random_state=0)
    >>> bool(np.allclose(pooled.fit(X, y).predict(X), single.fit(X, y).predict(X)))
    True
    """

    _parameter_constraints: dict = {
        "estimator": [HasMethods(["fit", "predict"]), None],
        "n_estimators": [Interval(Integral, 1, None, closed="left")],
        "combine": [StrOptions({"average", "pooled"})],
        "n_jobs": [Integral, None],
        "random_state": ["random_state"],
        "verbose": ["verbose"],
    }

    def __init__(
        self,
        estimator=None,
        *,
        n_estimators=2,
        combine="average",
        n_jobs=None,
        random_state=None,
        verbose=0,
    ):
        self.estimator = estimator
        self.n_estimators = n_estimators
        self.combine = combine
        self.n_jobs = n_jobs
        self.random_state = random_state
        self.verbose = verbose

    # -- what the base needs --------------------------------------------------

    def _get_estimator(self):
        return RMRegressor() if self.estimator is None else self.estimator

    def _mapping_parameters(self):
        params = self._get_estimator().get_params()
        return {
            **{name: params[name] for name in MAPPING_DEFAULTS},
            "random_state": self.random_state,
        }

    def _engine_parameters(self):
        # The members' backend and blocks are the estimator's; the threads
        # are this estimator's.
        return {**engine_parameters(self._get_estimator()), "n_jobs": self.n_jobs}

    # -- helpers ------------------------------------------------------------

    def _checked_estimator(self):
        """The estimator, checked for use as members (not fitted)."""
        estimator = self._get_estimator()
        if not isinstance(estimator, RMRegressor):
            raise TypeError(
                "BaggedRMR combines models that share one random mapping, so its "
                f"estimator must be an RMRegressor; got {type(estimator).__name__}. "
                "Pass estimator=RMRegressor(...) with the settings you want, or use "
                "sklearn.ensemble.BaggingRegressor for other regressors."
            )
        if self.combine == "pooled" and estimator.solver == "sgd":
            raise ValueError(
                "combine='pooled' sums the members' sufficient statistics, which "
                "solver='sgd' does not compute. Use combine='average' with SGD "
                "members, or a closed-form solver."
            )
        validate_params(estimator)
        return estimator

    def _check_member_rows(self, n_distinct):
        """Every member must get rows of positive weight (two distinct ones,
        to solve its own subset)."""
        if self.n_estimators > n_distinct:
            raise ValueError(
                f"n_estimators={self.n_estimators} members cannot get disjoint, "
                f"non-empty subsets of {n_distinct} training rows: the split deals "
                f"out {_DISTINCT}. Use at most n_estimators={n_distinct}."
            )
        needed = _MIN_ROWS_PER_SOLVE * self.n_estimators
        if self.combine == "average" and n_distinct < needed:
            raise ValueError(
                f"With combine='average' each member solves its own subset and "
                f"needs at least {_MIN_ROWS_PER_SOLVE} rows, but {n_distinct} "
                f"{_DISTINCT} split into n_estimators={self.n_estimators} subsets "
                f"give fewer. Use at most "
                f"n_estimators={n_distinct // _MIN_ROWS_PER_SOLVE}, or "
                "combine='pooled'."
            )

    def _split(self, data, seed):
        """The member of each training row, from a hash of its values seeded
        by ``seed`` (see :mod:`rmr_sklearn._row_split`), after checking that
        every member gets enough rows; for dask, the hashes are computed on
        the workers, chunk by chunk."""
        row_values = functools.partial(weighted_row_hashes, seed)
        if data.is_dask:
            from rmr_sklearn._dask import dask_row_values

            hashes, positive = dask_row_values(
                data.X, data.Y, data.sample_weight, self._chunk_validator(), row_values
            )
        else:
            hashes, positive = row_values(data.X, data.Y, data.sample_weight)
        ranks, n_distinct = distinct_ranks(hashes, positive)
        self._check_member_rows(n_distinct)
        return subset_labels(ranks, n_distinct, self.n_estimators)

    def _thread_budget(self):
        """(members run at once, engine threads per member): at most n_jobs
        threads in all; with several members at once, BLAS runs on one
        thread inside each."""
        n_jobs = compute_threads(self.n_jobs)
        n_parallel = thread_count(n_jobs, self.n_estimators)
        return n_parallel, max(1, effective_n_jobs(n_jobs) // n_parallel)

    def _members(self, estimator, seeds, engine_threads):
        """Unfitted members: the estimator with its own seed and threads."""
        return [
            clone(estimator).set_params(random_state=int(seed), n_jobs=engine_threads)
            for seed in seeds
        ]

    def _in_parallel(self, function, arguments):
        """``function(*args, limit_blas)`` for each ``args`` of ``arguments``,
        on the members' threads: with several at once, BLAS is limited to one
        thread in each."""
        n_parallel, _ = self._thread_budget()
        limit_blas = n_parallel > 1
        # The limit around the loop covers members on threads of this process;
        # the one inside each member covers process and dask workers.
        with single_threaded_blas() if limit_blas else nullcontext():
            return Parallel(n_jobs=n_parallel, prefer="threads", verbose=self.verbose)(
                delayed(function)(*args, limit_blas) for args in arguments
            )

    def _pooled_stats(self, estimator, mapping, data, subsets):
        """The statistics of all rows, as the members' sums under one mapping
        and one reference (for dask, one pass over the chunks)."""
        references = self._references(data, mapping)
        if data.is_dask:
            (total,) = self._stats(mapping, data, *references)
            return total
        engine = {**engine_parameters(estimator), "n_jobs": self._thread_budget()[1]}
        feature_map = feature_map_of(mapping)
        parts = self._in_parallel(
            member_stats,
            ((feature_map, *data.rows(rows), references, engine) for rows in subsets),
        )
        total = parts[0]
        for part in parts[1:]:
            total.iadd(part)
        return total

    def _averaged_members(self, estimator, mapping, data, labels, seeds, domain):
        """The members, each fitted on its own subset (rows ``labels``)
        through RMRegressor's hook (for dask, from one labelled pass)."""
        members = self._members(estimator, seeds, self._thread_budget()[1])
        if not data.is_dask:
            return self._in_parallel(
                fit_member,
                (
                    (member, mapping, _member_rows(data, rows), domain)
                    for member, rows in zip(
                        members, subsets_of(labels, len(members)), strict=True
                    )
                ),
            )
        references = self._references(data, mapping)
        stats = self._stats(mapping, data, *references, labels, n_groups=len(members))
        n_components = feature_map_of(mapping).n_components
        fitted = []
        for member, part, rows in zip(
            members, stats, subsets_of(labels, len(members)), strict=True
        ):
            # An "auto" penalty is scored on the rows a numpy member chooses
            # from its own (only they are computed), else by GCV as it is:
            # by GCV alone, two of three members' penalties differed.
            scored = None
            if member.alpha == "auto":
                seed = mapping_seed(member.random_state)
                scored = penalty_rows(len(rows), n_components, seed)
            if scored is None:
                member.fit_mapped(
                    mapping, part, domain=domain, single_target=data.single_target
                )
            else:
                X, y, sample_weight = _member_rows(data, rows[scored])
                member.fit_mapped(
                    mapping, part, X=X, y=y, sample_weight=sample_weight, domain=domain
                )
            fitted.append(member.compact())
        return fitted

    # -- public API ---------------------------------------------------------

    @fit_context(prefer_skip_nested_validation=False)
    def fit(self, X, y, sample_weight=None):
        """Split the rows, fit the members in parallel and combine them.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Training coordinates (float32 input is mapped in float32).
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Target values.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the samples; each member gets its own rows'
            weights, and the shared standardisation is weighted. A weight
            counts as repeated rows: the split does not depend on it. With metadata
            routing enabled, passed only if the estimator requests it
            (``RMRegressor().set_fit_request(sample_weight=True)``).

        Returns
        -------
        self : object
            Fitted estimator.
        """
        if routing_enabled():
            routed = process_routing(self, "fit", sample_weight=sample_weight)
            sample_weight = routed.estimator.fit.get("sample_weight")
        estimator = self._checked_estimator()
        keep_stats = keeps_stats(estimator)
        settings = estimator.get_params()
        penalty_weights_of(settings)  # its errors before anything is fitted
        check_sgd_input(settings["solver"], X)
        params = self._fit_mapping_parameters()
        rng = check_random_state(self.random_state)
        data = self._validate_training(X, y, sample_weight, reset=True)
        split_seed = int(rng.randint(_MAX_SEED))
        member_seeds = rng.randint(_MAX_SEED, size=self.n_estimators)
        labels = self._split(data, split_seed)
        weight_scale = self._weight_scale_for(
            data,
            params,
            settings["fit_intercept"],
            search=settings["solver"] != "sgd",
        )
        mapping = self._mapping_for(data, params, weight_scale=weight_scale)
        for name in ("estimators_coef_", "estimators_intercept_", "estimators_alpha_"):
            self.__dict__.pop(name, None)
        if self.combine == "pooled":
            total = self._pooled_stats(
                estimator, mapping, data, subsets_of(labels, self.n_estimators)
            )
            rows = {}
            if not data.is_dask:  # for an "auto" alpha by leave-one-out
                X, y, sample_weight = _member_rows(data, None)
                rows = {"X": X, "y": y, "sample_weight": sample_weight}
            combined = clone(estimator).set_params(random_state=params["random_state"])
            combined.fit_mapped(
                mapping,
                total,
                domain=self._domain_for(data),
                single_target=data.single_target,
                **rows,
            )
        else:
            members = self._averaged_members(
                estimator, mapping, data, labels, member_seeds, self._domain_for(data)
            )
            combined = average_of(members, _AVERAGE_HAS_NO_STATS).set_params(
                random_state=params["random_state"], n_jobs=estimator.n_jobs
            )
            self.estimators_coef_ = np.stack([member.coef_ for member in members])
            self.estimators_intercept_ = np.array(
                [member.intercept_ for member in members]
            )
            self.estimators_alpha_ = np.array([member.alpha_ for member in members])
        self.estimator_ = combined.compact() if keep_stats is False else combined
        self._member_labels, self._n_estimators_fit = labels, self.n_estimators
        return self

    # -- delegation to estimator_ (DelegatesToFitted) ------------------------

    _fitted_estimator_name = "estimator_"

    def _no_fitted_estimator(self):
        return "This BaggedRMR has no combined model; fit it again."

    @property
    def alpha_(self):
        """The combined model's penalty (for averaged members, their common
        penalty or the geometric mean of theirs)."""
        return self._fitted_estimator().alpha_

    @property
    def weight_scale_(self):
        """The weight scale of the shared mapping."""
        return self._fitted_estimator().weight_scale_

    @property
    def estimators_samples_(self):
        """The training row indices of each member, one sorted array each."""
        check_is_fitted(self, "_member_labels")
        return subsets_of(self._member_labels, self._n_estimators_fit)

    def get_metadata_routing(self):
        """Get metadata routing of this object.

        Returns
        -------
        routing : MetadataRouter
            ``sample_weight`` of ``fit`` goes to the estimator's ``fit``
            request.
        """
        return MetadataRouter(owner=self).add(
            estimator=self._get_estimator(),
            method_mapping=MethodMapping().add(caller="fit", callee="fit"),
        )

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        return tags


def _member_rows(data, rows):
    """``(X, y, sample_weight)`` of the training rows ``rows`` (all for None),
    y shaped as it was given."""
    X, Y, sample_weight = data.rows(slice(None) if rows is None else rows)
    return X, Y[:, 0] if data.single_target else Y, sample_weight
