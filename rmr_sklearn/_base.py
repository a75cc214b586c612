"""The estimators' shared base: input validation, the mapping, the one entry
point to the statistics backends, and the hooks of the estimators.

:class:`RMRegressor`, :class:`RMRegressorCV` and :class:`BaggedRMR` derive
from :class:`RMRBase`, as scikit-learn's ridge estimators derive from
``_BaseRidge``. Each says where its mapping parameters come from
(``_mapping_parameters``) and how the engine runs (``_engine_parameters``);
the base validates numpy or dask input, builds the mapping and sums the
statistics the same way for all. A fitted model is one
:class:`~rmr_sklearn._model.FittedModel`, owned by an :class:`RMRegressor`;
the meta-estimators own fitted RMRegressors and delegate to them
(:class:`DelegatesToFitted`).
"""

import functools
import warnings
from dataclasses import dataclass, field
from numbers import Integral

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.utils import check_random_state
from sklearn.utils.validation import (
    check_is_fitted,
    check_X_y,
    validate_data,
)

from rmr_sklearn._choosing.penalty import (
    CV_MAX_ROWS,
    auto_penalty,
    chooses_by_gcv,
    penalty_rows,
)
from rmr_sklearn._choosing.weight_scale import (
    neighbour_score,
    plan_search,
    rule_scale,
    search_scale,
)
from rmr_sklearn._compat import (
    ALL_ZERO_WEIGHTS,
    Interval,
    StrOptions,
    check_sample_weight,
)
from rmr_sklearn._domain import (
    Domain,
    OutsideDomainWarning,
    bounding_box,
    merge_boxes,
)
from rmr_sklearn._engine import modeled_speedup, sufficient_stats
from rmr_sklearn._hole_fill import cell_sums, chunk_cell_sums, summed_groups
from rmr_sklearn._mapping import (
    BOUNDED_ACTIVATIONS,
    MAPPING_DEFAULTS,
    bounds_mean_and_scale,
    feature_map_of,
    fitted_mapping,
    mapping_blocks,
    scale_from_variance,
    weighted_mean_and_scale,
)
from rmr_sklearn._model import grid_axis, grid_points
from rmr_sklearn._parallel import blas_threads, current_progress, thread_count
from rmr_sklearn._progress import report_step
from rmr_sklearn._uncertainty import CalibratesPredictions, DelegatesCalibration

__all__ = [
    "DelegatesToFitted",
    "ENGINE_PARAMETER_CONSTRAINTS",
    "PredictsRows",
    "RMRBase",
    "TrainingData",
    "default_mapping_parameters",
    "engine_parameters",
    "mapping_seed",
    "validate_chunk",
]

# How every estimator checks its training rows (numpy input, or each dask chunk).
_TRAINING_CHECKS = {
    "dtype": [np.float64, np.float32],
    "multi_output": True,
    "y_numeric": True,
}
_PREDICT_CHECKS = {"dtype": [np.float64, np.float32]}

# Parameters of how the statistics are computed, shared by every estimator.
ENGINE_PARAMETER_CONSTRAINTS = {
    "algorithm": [StrOptions({"auto", "direct", "nufft"})],
    "batch_size": [Interval(Integral, 1, None, closed="left"), None],
    "n_jobs": [Integral, None],
}
_MAX_SEED = np.iinfo(np.int32).max


def mapping_seed(random_state):
    """The mapping's seed for one fit: an int as given (so that estimators and
    RandomMappingFeatures with the same seed draw the same W), else an int
    drawn from the RandomState (the global one for None), so that every
    mapping of the fit (the weight-scale search's, the final one) is nested in
    the same draw."""
    if isinstance(random_state, (int, np.integer)):
        return int(random_state)
    return int(check_random_state(random_state).randint(_MAX_SEED))


def engine_parameters(estimator):
    """How an estimator with the parameters of
    :data:`ENGINE_PARAMETER_CONSTRAINTS` runs its statistics."""
    return {name: getattr(estimator, name) for name in ENGINE_PARAMETER_CONSTRAINTS}


def default_mapping_parameters(estimator):
    """The mapping parameters (those of :data:`MAPPING_DEFAULTS`, and
    ``random_state``) of an estimator that has them as its own."""
    params = {name: getattr(estimator, name) for name in MAPPING_DEFAULTS}
    params["random_state"] = estimator.random_state
    return params


def _finish_rows(X, y, sample_weight, *, allow_all_zero=False):
    """Validated X and y to (X, Y as 2-d float64, float64 sample weights)."""
    sample_weight = check_sample_weight(sample_weight, X, allow_all_zero=allow_all_zero)
    Y = np.asarray(y, dtype=np.float64)
    return X, (Y[:, None] if Y.ndim == 1 else Y), sample_weight


def validate_chunk(estimator_name, X, y, sample_weight):
    """The checks of a numpy training set, applied to one dask chunk (any
    number of rows, possibly none): the same conversions and messages."""
    if len(X) == 0:
        n_targets = np.shape(y)[1] if np.ndim(y) == 2 else 1
        dtype = X.dtype if X.dtype in (np.float32, np.float64) else np.float64
        return np.empty(X.shape, dtype), np.empty((0, n_targets)), np.zeros(0)
    X, y = check_X_y(
        X, y, estimator=estimator_name, ensure_min_samples=0, **_TRAINING_CHECKS
    )
    return _finish_rows(X, y, sample_weight, allow_all_zero=True)


@dataclass
class TrainingData:
    """Validated training rows (numpy, or dask arrays to be checked chunk by
    chunk) and what a fit needs to know of them before the statistics.

    ``x_mean`` and ``x_scale`` are the weighted mean and standard deviation of
    X's columns, ``y_mean`` the targets' weighted mean, ``sum_w`` the total
    weight and ``box`` the columns' (min, max); they are computed for the
    first fit of a model (``reset=True``), and ``box`` for every numpy batch
    (for a later dask batch, once its values have been checked).
    ``chosen_penalties`` maps a weight scale to the "auto" penalty that the
    scale search chose for it (on these rows and features, or on a smaller
    problem of the same kind, scaled to them); ``penalty_hints`` to the
    search's penalty scaled to the fit, where the fit chooses its own by
    leave-one-out, from there.
    """

    X: object
    Y: object
    sample_weight: object
    single_target: bool
    is_dask: bool
    x_mean: np.ndarray | None = None
    x_scale: np.ndarray | None = None
    y_mean: np.ndarray | None = None
    sum_w: float | None = None
    box: np.ndarray | None = None
    chosen_penalties: dict = field(default_factory=dict)
    penalty_hints: dict = field(default_factory=dict)

    @property
    def n_samples(self):
        return self.X.shape[0]

    def rows(self, rows):
        """``(X, Y, sample_weight)`` of the training rows ``rows`` as numpy
        arrays (only those rows are computed for dask data)."""
        if not self.is_dask:
            return self.X[rows], self.Y[rows], self.sample_weight[rows]
        import dask

        weight = None if self.sample_weight is None else self.sample_weight[rows]
        # Their values were checked in the moments pass.
        X, y, weight = dask.compute(self.X[rows], self.Y[rows], weight)
        return _finish_rows(X, y, weight, allow_all_zero=True)

    def fitted_rows(self):
        """X's numpy rows of positive weight: the domain is theirs, as a row
        of zero weight is as good as absent (scikit-learn's convention)."""
        if self.sample_weight.all():
            return self.X
        return self.X[self.sample_weight > 0]

    def penalty_rows(self, n_components, random_state, walked=False):
        """``(X, Y, sample_weight)`` of the rows an "auto" penalty is scored
        on (see :func:`~rmr_sklearn._choosing.penalty.penalty_rows`), or
        None for GCV on the statistics."""
        rows = penalty_rows(
            self.n_samples, n_components, mapping_seed(random_state), walked
        )
        return None if rows is None else self.rows(rows)

    def subset(self, rows):
        """The training rows ``rows`` (numpy data), without moments."""
        return TrainingData(
            self.X[rows],
            self.Y[rows],
            self.sample_weight[rows],
            self.single_target,
            self.is_dask,
        )


def _standardising_scale(data, params):
    """What the mapping of ``params`` divides X's centred columns by."""
    if not params["standardize"]:
        return 1.0
    if params["input_bounds"] is not None:
        return bounds_mean_and_scale(params["input_bounds"], data.box.shape[0])[1]
    return data.x_scale


class RMRBase:
    """What RMRegressor, RMRegressorCV and BaggedRMR share.

    Subclasses define ``_mapping_parameters()``, the RandomMappingFeatures
    parameters of their mapping, and ``_engine_parameters()``, the
    ``algorithm``, ``batch_size`` and ``n_jobs`` their statistics run with.
    """

    # -- validation ---------------------------------------------------------

    def _validate_training(self, X, y, sample_weight, *, reset, drop_zero_weight=False):
        """Validate a training set fully before anything fitted is touched.

        numpy input is checked here; dask input has its shapes checked here
        and its values chunk by chunk where it is summed, with the same
        messages. With ``reset`` the columns' and targets' moments are
        computed too (a pass over a dask array). With ``drop_zero_weight``
        numpy rows of zero weight are left out, so that they are absent
        (scikit-learn's convention) from what counts rows too: the searches'
        subsamples, a calibration's held-out sets (for estimators that do
        not index the rows they were given, as CV folds and bagging do).
        """
        min_samples = 2 if reset else 1
        if hasattr(X, "__dask_graph__"):
            from rmr_sklearn._dask import as_row_chunked

            X, y, sample_weight = as_row_chunked(X, y, sample_weight)
            if X.shape[0] >= min_samples:
                return self._validate_dask_training(X, y, sample_weight, reset=reset)
            # Too few rows to distribute: the numpy path says so, in its words.
            X, y = np.asarray(X), np.asarray(y)
            if sample_weight is not None:
                sample_weight = np.asarray(sample_weight)
        X, y = validate_data(
            self,
            X,
            y,
            reset=reset,
            ensure_min_samples=min_samples,
            **_TRAINING_CHECKS,
        )
        X, Y, sample_weight = _finish_rows(X, y, sample_weight)
        if drop_zero_weight and not sample_weight.all():
            fitted = sample_weight > 0
            if np.count_nonzero(fitted) < min_samples:
                raise ValueError(
                    f"{np.count_nonzero(fitted)} row(s) have a positive sample "
                    f"weight; at least {min_samples} are needed to fit."
                )
            X, Y, sample_weight = X[fitted], Y[fitted], sample_weight[fitted]
        data = TrainingData(X, Y, sample_weight, np.ndim(y) == 1, is_dask=False)
        data.box = bounding_box(data.fitted_rows())
        if reset:
            data.x_mean, data.x_scale = weighted_mean_and_scale(X, sample_weight)
            data.y_mean = np.average(Y, axis=0, weights=sample_weight)
            data.sum_w = float(sample_weight.sum())
        return data

    def _validate_dask_training(self, X, y, sample_weight, *, reset):
        from rmr_sklearn._dask import dask_moments

        X = validate_data(self, X, skip_check_array=True, reset=reset)
        if y.ndim > 2:
            raise ValueError(f"y must have 1 or 2 dimensions; got shape {y.shape}.")
        if X.dtype not in (np.float32, np.float64):
            X = X.astype(np.float64)
        data = TrainingData(X, y, sample_weight, y.ndim == 1, is_dask=True)
        if reset:
            moments = dask_moments(X, y, sample_weight, self._chunk_validator())
            data.x_mean = moments.mean
            data.x_scale = scale_from_variance(moments.mean, moments.variance)
            data.y_mean = moments.y_mean
            data.sum_w = moments.sum_w
            data.box = moments.box
        return data

    def _domain_for(self, data, *, previous=None):
        """The training domain to keep: the bounding box of ``data``'s rows of
        positive weight and, for 2-d inputs, their coverage raster; extended
        from ``previous`` (the model's own, when partial_fit adds a batch)."""
        if not data.is_dask:
            if previous is None:
                raster = self._raster_box(data.box)
                return Domain.of_points(data.fitted_rows(), data.box, raster)
            raster = self._raster_box(merge_boxes(previous.box, data.box))
            return previous.extended(data.fitted_rows(), data.box, raster)
        from rmr_sklearn._dask import dask_box, dask_coverage

        if data.box is None:
            # A later batch: its values were checked when it was summed.
            data.box = dask_box(data.X, data.sample_weight)
        box = data.box if previous is None else merge_boxes(previous.box, data.box)
        if data.X.shape[1] != 2:
            return Domain(box)
        raster = self._raster_box(box)
        coverage = dask_coverage(data.X, data.sample_weight, raster)
        if previous is not None:
            coverage = coverage.merged(previous.coverage.centres(), raster)
        return Domain(box, coverage)

    def _raster_box(self, box):
        """The box the coverage raster of a domain of box ``box`` is laid
        over: ``box`` itself, unless the estimator knows its extent before
        the data (see TiledRMR)."""
        return box

    def _chunk_validator(self):
        return functools.partial(validate_chunk, type(self).__name__)

    # -- the mapping and the statistics -------------------------------------

    def _fit_mapping_parameters(self):
        """This fit's mapping parameters, with the seed drawn once."""
        params = self._mapping_parameters()
        params["random_state"] = mapping_seed(params["random_state"])
        return params

    def _mapping_for(self, data, params, **overrides):
        """A fitted mapping with parameters ``params`` (``overrides`` replace
        some), standardised with the training moments."""
        return fitted_mapping(
            {**params, **overrides},
            self.n_features_in_,
            data.x_mean,
            data.x_scale,
            getattr(self, "feature_names_in_", None),
        )

    def _weight_scale_for(
        self,
        data,
        params,
        fit_intercept,
        *,
        search=True,
        fits_served=1.0,
        step="choosing the weight scale",
    ):
        """The weight scale to fit with: the parameter's value; for "auto",
        the search over scales scored from the data's own statistics, or the
        rule alone, at least 1 (``search=False``, for SGD, which keeps no
        statistics, and whose steps cannot resolve the nearly constant
        features of smaller scales). A search that serves several fits of
        this size (``fits_served``) may cost as much more; it reports itself
        as ``step``."""
        blocks = mapping_blocks(params["n_components"], params["weight_scale"])
        if len(blocks) > 1:
            return tuple(scale for _, scale in blocks)
        n_components, weight_scale = blocks[0]
        if weight_scale != "auto":
            return float(weight_scale)
        n_samples, n_features = data.n_samples, self.n_features_in_
        # Weights count as repeated rows (scikit-learn's convention).
        start = rule_scale(
            data.sum_w, n_features, n_components, params["weight_distribution"]
        )
        if not search:
            return max(start, 1.0)
        # The search scores a smaller problem of the same shape when the data
        # is large: a share of the rows with that share of the features, its
        # cost a share of the fit's on the backend the fit will run on.
        engine = self._engine_parameters()
        speedup = 1.0
        if not data.is_dask:
            full = self._mapping_for(data, params, weight_scale=start)
            speedup = modeled_speedup(
                feature_map_of(full),
                data.X,
                algorithm=engine["algorithm"],
                n_threads=thread_count(engine["n_jobs"], n_samples),
            )
        plan = plan_search(
            n_samples,
            n_components,
            n_features,
            params["weight_distribution"],
            total_weight=data.sum_w,
            standardised_range=(data.box[:, 1] - data.box[:, 0])
            / _standardising_scale(data, params),
            cv_max_rows=CV_MAX_ROWS,
            pass_speedup=speedup,
            fits_served=fits_served,
        )
        rows = slice(None)
        if plan.n_samples < n_samples:
            rng = np.random.RandomState(params["random_state"])
            rows = np.sort(rng.choice(n_samples, plan.n_samples, replace=False))
        X, Y, sample_weight = data.rows(rows)
        # Small plans score by leave-one-out on materialised features, larger
        # ones by a statistics pass and GCV.
        leave_one_out = plan.n_samples <= CV_MAX_ROWS
        penalties = {}

        def score(scale, neighbour):
            mapping = self._mapping_for(
                data, params, n_components=plan.n_components, weight_scale=scale
            )
            featurize = feature_map_of(mapping)
            stats = None
            if not leave_one_out:
                y_offset, s_offset = self._references(data, mapping)
                (stats,) = sufficient_stats(
                    featurize,
                    X,
                    Y,
                    sample_weight,
                    y_offset=y_offset,
                    s_offset=s_offset,
                    **engine,
                )
            loo_rows = (X, Y, sample_weight) if stats is None else None
            # Leave-one-out walks from the penalty of the nearest scale scored.
            near = None if neighbour is None else penalties[neighbour]
            penalties[scale], value = auto_penalty(
                featurize, stats, fit_intercept, loo_rows, near=near
            )
            return value

        # A model that predicts held-out rows worse than their nearest row
        # does misses detail: the search then looks past its plateau.
        @functools.cache
        def neighbours():
            standardised = (X - data.x_mean) / _standardising_scale(data, params)
            return neighbour_score(
                standardised, Y, sample_weight, mapping_seed(params["random_state"])
            )

        report_step(step)
        best, _ = search_scale(
            score,
            plan.start,
            plan.ceiling,
            # Leave-one-out scores on one thread: their factorisations are
            # scipy's, which hold the GIL, and two threads made the search of a
            # 2-d sine of 1,000 rows slower (0.17 s against 0.14 on one).
            n_threads=1 if leave_one_out else blas_threads(),
            missing_detail=lambda value: value > neighbours(),
        )
        scale = best * plan.rescale
        transferred = penalties[best] * n_components / plan.n_components
        if plan.is_whole(n_samples, n_components):
            # The search scored the fit's own problem: its penalty is known.
            data.chosen_penalties[scale] = penalties[best]
        elif chooses_by_gcv(n_samples, n_components):
            # Where the fit would choose its penalty by GCV (one M x M
            # eigendecomposition, up to 3 fits), the search's serves: an
            # absolute alpha of summed statistics does not depend on the
            # rows' number (noise over prior variance) and grows with the
            # features' (a function's prior is the sum of M coefficients').
            # On planet, a DEM sample and friedman1 at 4,000-10,000 rows the
            # test R² moved by -0.0009 to +0.006 against choosing it again;
            # on fewer rows, where leave-one-out chooses it again cheaply,
            # the moves were larger both ways (-0.065 to +0.07).
            data.chosen_penalties[scale] = transferred
        else:
            # Leave-one-out chooses it again, walking its grid from there.
            data.penalty_hints[scale] = transferred
        return scale

    @staticmethod
    def _references(data, mapping):
        """``(y_offset, s_offset)`` for the statistics of a new model: the
        targets' mean, and for features that are not bounded (linear, or a
        callable activation) their value at the inputs' mean; bounded ones
        are small already and are summed as they are."""
        feature_map = feature_map_of(mapping)
        if feature_map.activation in BOUNDED_ACTIVATIONS:
            return data.y_mean, np.zeros(feature_map.n_components)
        x_mean = data.x_mean[None, :].astype(data.X.dtype)
        return data.y_mean, feature_map(x_mean)[0].astype(np.float64)

    def _coverage_cell_sums(self, data, coverage, labels=None, n_groups=1):
        """The hole fill's :class:`~rmr_sklearn._hole_fill.CellSums` of
        ``data`` on ``coverage``'s raster, one per group of ``labels`` (one
        when None): numpy rows, or dask chunk by chunk on the workers."""
        if not data.is_dask:
            return cell_sums(
                data.X, data.Y, data.sample_weight, coverage, labels, n_groups
            )
        from rmr_sklearn._dask import dask_reduce

        return dask_reduce(
            data.X,
            data.Y,
            data.sample_weight,
            self._chunk_validator(),
            functools.partial(chunk_cell_sums, coverage, labels, n_groups),
            summed_groups,
        )

    def _stats(self, mapping, data, y_offset, s_offset, labels=None, n_groups=1):
        """The statistics of ``data`` under ``mapping``, from the backend its
        input calls for; one per group of ``labels`` (one when None)."""
        engine = self._engine_parameters()
        feature_map = feature_map_of(mapping)
        numpy_stats = functools.partial(
            sufficient_stats,
            feature_map,
            y_offset=y_offset,
            s_offset=s_offset,
            n_groups=n_groups,
            algorithm=engine["algorithm"],
            batch_size=engine["batch_size"],
        )
        progress = current_progress()
        report_step(f"summing the statistics of {data.n_samples:,} rows")
        if not data.is_dask:
            return numpy_stats(
                data.X,
                data.Y,
                data.sample_weight,
                labels,
                n_jobs=engine["n_jobs"],
                progress=progress,
            )
        from rmr_sklearn._dask import dask_stats

        stats = dask_stats(
            data.X,
            data.Y,
            data.sample_weight,
            self._chunk_validator(),
            numpy_stats,
            labels,
        )
        if not any(part.sum_w > 0 for part in stats):
            raise ValueError(ALL_ZERO_WEIGHTS)
        if progress is not None:
            progress(data.n_samples)
        return stats


class PredictsRows(CalibratesPredictions):
    """``predict`` and ``predict_grid`` of an estimator that predicts from its
    own fitted model(s): validation of numpy and dask rows, the warning
    outside the training domain, grid masks and output shapes are done here.

    Subclasses define ``_row_predictors(return_std)``, which returns
    functions of validated numpy rows giving the predictions (and the
    standard deviations, or None) as (n, T) arrays; ``_grid_values(xs, ys,
    return_std)``, which returns the (T, n_y, n_x) grids; ``_target_shape()``,
    ``(single_target, n_targets)``; and ``_training_domain()``, a
    :class:`~rmr_sklearn._domain.Domain`. ``calibrate`` and
    ``predict_interval`` come from
    :class:`~rmr_sklearn._uncertainty.CalibratesPredictions`, with its hooks.
    """

    def _validate_rows(self, X):
        """Rows to predict at: numpy validated here, dask checked per chunk."""
        check_is_fitted(self)
        if hasattr(X, "__dask_graph__"):
            from rmr_sklearn._dask import as_row_chunked

            X = validate_data(self, X, skip_check_array=True, reset=False)
            (X, _, _) = as_row_chunked(X)
            return X if X.dtype in (np.float32, np.float64) else X.astype(np.float64)
        return validate_data(self, X, reset=False, **_PREDICT_CHECKS)

    def predict(self, X, return_std=False):
        """Predict with the fitted model.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Coordinates to predict at. Predicting outside the training
            domain (``domain_``) warns: the model does not extrapolate.
        return_std : bool, default=False
            Also return the predictive standard deviation of the Bayesian
            reading of the ridge model (as
            :class:`~sklearn.linear_model.BayesianRidge` gives it): the
            coefficients' posterior spread at X plus the noise, whose variance
            is estimated from the residuals. It needs the statistics the model
            was solved from, which a compact model has dropped. It costs about
            ``n_samples * n_components**2`` work, like a fit. After
            :meth:`calibrate`, the calibrated std: calibrated out of sample at
            gaps and in holes (see :ref:`calibrated_uncertainty`).

        Returns
        -------
        y_pred : ndarray of shape (n_samples,) or (n_samples, n_targets)
            Predictions, in X's precision (float32 or float64); a dask array,
            computed lazily chunk by chunk, for a dask X.
        y_std : ndarray of the same shape
            Standard deviations, with ``return_std=True``.
        """
        X = self._validate_rows(X)
        functions = self._row_functions(return_std)
        self._warn_if_outside_domain(self._training_domain().n_outside(X), X.shape[0])
        results = self._apply_rows(X, functions)
        return tuple(results) if return_std else results[0]

    def predict_grid(self, xs, ys, *, return_std=False, mask_distance=None):
        """Predict on the grid of points ``(xs[j], ys[i])``: a raster.

        For sin and cos mappings the grid is evaluated exactly by separable
        products (``sin(u + v) = sin u cos v + cos u sin v`` makes it two
        matrix products, about ``(len(xs) + len(ys)) * n_components`` sines
        instead of ``len(xs) * len(ys) * n_components``); other mappings are
        evaluated point by point.

        Parameters
        ----------
        xs : array-like of shape (n_x,)
            First coordinates of the grid's columns.
        ys : array-like of shape (n_y,)
            Second coordinates of the grid's rows.
        return_std : bool, default=False
            Also return the predictive standard deviations (see
            :meth:`predict`), point by point; after :meth:`calibrate`, the
            calibrated ones, whose posterior part is evaluated on at most
            32 x 32 points and the rest but the departure from a fill on at
            most 512 x 512, then interpolated.
        mask_distance : float, default=None
            Give NaN where the nearest training point is farther than this,
            in the inputs' units (as verde's ``distance_mask``). Distances are
            measured to the cells of a coverage raster of the training points
            kept by the model (256 cells along the longer side of
            ``domain_``), so they are within half a cell's diagonal of the
            distance to the nearest point.

        Returns
        -------
        grid : ndarray of shape (n_y, n_x), or (n_targets, n_y, n_x)
            Predictions, rows along y (``grid[i, j]`` at ``(xs[j], ys[i])``).
        grid_std : ndarray of the same shape
            Standard deviations, with ``return_std=True``.
        """
        check_is_fitted(self)
        if self.n_features_in_ != 2:
            raise ValueError(
                f"predict_grid needs a model of 2 input columns (x, y); this one "
                f"has {self.n_features_in_}. Use predict on the grid's points."
            )
        xs, ys = grid_axis(xs, "xs"), grid_axis(ys, "ys")
        single_target, _ = self._target_shape()
        masked = None
        if mask_distance is not None:
            if not mask_distance > 0:
                raise ValueError(
                    f"mask_distance must be a positive distance; got {mask_distance}."
                )
            distance = self._training_domain().distance(grid_points(xs, ys))
            masked = (distance > mask_distance).reshape(ys.size, xs.size)
        else:
            far = self._training_domain().n_outside_grid(xs, ys)
            self._warn_if_outside_domain(far, xs.size * ys.size)
        results = [grid for grid in self._grids(xs, ys, return_std) if grid is not None]
        for result in results:
            if masked is not None:
                result[:, masked] = np.nan
        results = [result[0] if single_target else result for result in results]
        return tuple(results) if return_std else results[0]

    def _warn_if_outside_domain(self, far, n_points):
        """Warn that ``far`` of ``n_points`` lie far outside ``domain_``
        (see :meth:`~rmr_sklearn._domain.Domain.n_outside`), if any."""
        if far:
            warnings.warn(
                f"{far} of the {n_points} points to predict at lie outside the "
                "training domain (domain_, widened by 5% of its width), where a "
                "random mapping model follows no data; restrict the query to "
                "domain_, or mask it (mask_distance).",
                OutsideDomainWarning,
                stacklevel=3,
            )


class DelegatesToFitted(DelegatesCalibration):
    """The prediction API of a meta-estimator that owns a fitted
    :class:`RMRegressor` and delegates to it, as
    :class:`~sklearn.model_selection.GridSearchCV` delegates to its
    ``best_estimator_``.

    Subclasses define ``_fitted_estimator_name`` (the attribute holding the
    fitted RMRegressor) and ``_no_fitted_estimator()``, the message when a
    fitted meta-estimator has none (e.g. ``refit=False``).
    """

    def _fitted_estimator(self):
        """The fitted RMRegressor, or a NotFittedError saying why there is
        none."""
        check_is_fitted(self)
        estimator = self.__dict__.get(self._fitted_estimator_name)
        if estimator is None:
            raise NotFittedError(self._no_fitted_estimator())
        return estimator

    @property
    def mapping_(self):
        """The fitted model's mapping (:class:`RandomMappingFeatures`)."""
        return self._fitted_estimator().mapping_

    @property
    def coef_(self):
        """The fitted model's coefficients."""
        return self._fitted_estimator().coef_

    @property
    def intercept_(self):
        """The fitted model's intercept."""
        return self._fitted_estimator().intercept_

    @property
    def n_iter_(self):
        """The fitted model's passes over the data."""
        return self._fitted_estimator().n_iter_

    @property
    def domain_(self):
        """The training data's bounding box, shape (n_features, 2)."""
        return self._fitted_estimator().domain_

    @property
    def stats_(self):
        """The statistics the fitted model solves, until :meth:`compact`."""
        return self._fitted_estimator().stats_

    def predict(self, X, return_std=False):
        """Predict with the fitted model (see :meth:`RMRegressor.predict`).

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Coordinates to predict at.
        return_std : bool, default=False
            Also return the predictive standard deviation.

        Returns
        -------
        y_pred : ndarray of shape (n_samples,) or (n_samples, n_targets)
            Predictions, in X's precision (float32 or float64).
        y_std : ndarray of the same shape
            Predictive standard deviations; only with ``return_std=True``.
        """
        return self._fitted_estimator().predict(X, return_std=return_std)

    def predict_grid(self, xs, ys, *, return_std=False, mask_distance=None):
        """Predict on a grid (see :meth:`RMRegressor.predict_grid`).

        Parameters
        ----------
        xs, ys : array-like of shape (n_x,) and (n_y,)
            The grid's coordinates.
        return_std : bool, default=False
            Also return the predictive standard deviations.
        mask_distance : float, default=None
            Give NaN where the nearest training point is farther than this.

        Returns
        -------
        grid : ndarray of shape (n_y, n_x), or (n_targets, n_y, n_x)
        grid_std : ndarray of the same shape
            Only with ``return_std=True``.
        """
        return self._fitted_estimator().predict_grid(
            xs, ys, return_std=return_std, mask_distance=mask_distance
        )

    def compact(self):
        """Drop what only continuing the fit needs, from the fitted model.

        Returns
        -------
        self : object
            The same estimator, compact.
        """
        self._fitted_estimator().compact()
        return self
