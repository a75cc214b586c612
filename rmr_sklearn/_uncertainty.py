"""Calibrated uncertainty for every estimator that predicts: ``calibrate``,
``predict_interval``, and the calibrated std of ``predict`` and
``predict_grid``.

:class:`CalibratesPredictions` is mixed into
:class:`~rmr_sklearn._base.PredictsRows`, so every estimator that predicts
from its own fitted model gets it; :class:`DelegatesCalibration` into
:class:`~rmr_sklearn._base.DelegatesToFitted`, for the meta-estimators. The
relation and the intervals are the engine's
(:mod:`rmr_sklearn._calibration`, on the fields of
:mod:`rmr_sklearn._coverage_fields`); this module only asks the estimator for
its held-out predictions and keeps the result.

An estimator supports :meth:`~CalibratesPredictions.calibrate` by defining
three hooks (besides those of ``PredictsRows``):

``_held_out_predictions(data, plan, rows)``
    ``data`` is the :class:`~rmr_sklearn._base.TrainingData` of the rows
    given to ``calibrate``, ``plan`` a
    :class:`~rmr_sklearn._calibration.CalibrationPlan` (a group label per
    row, and for each held-out set the groups its model leaves out), ``rows``
    the numpy X of each held-out set's evaluated rows. It returns
    ``(predictions, stds)``: for each held-out set, the predictions (n, T) at
    its rows of a model fitted without the groups it leaves out, and the
    posterior std (n, T) of that model there, or ``stds=None`` when the model
    has no posterior.
``_uncertainty_calibration()``
    The kept :class:`~rmr_sklearn._calibration.UncertaintyCalibration`, or
    None (a new fit forgets it).
``_set_uncertainty_calibration(calibration)``
    Keep it.

and may define ``_fills_holes()``: True when the fitted model predicts its
holes by a fill of the surface around them (default False), whose error
away from the data then grows with the targets' variogram. A model that
does not is measured against such a fill of its training rows instead:
away from the data, how far its predictions depart from it enters its std
(the rows' cell sums from ``_coverage_cell_sums``, as
:class:`~rmr_sklearn._base.RMRBase` sums them for 2-d inputs).

The distance to the training points is measured here, from the
``_training_domain()`` coverage raster; the posterior std from
``_row_predictors(True)`` and ``_grid_values(xs, ys, True)``.
"""

import functools
import operator
import warnings

import numpy as np
from sklearn.utils.validation import check_array, check_is_fitted

from rmr_sklearn._calibration import (
    block_of,
    calibration_plan,
    fit_calibration,
    near_distance,
    terrain_variogram,
    variogram_rows,
)
from rmr_sklearn._coverage_fields import (
    FIELD_GRID_POINTS,
    coarse_axis,
    field_at,
    grid_distance,
    grid_interpolation,
    group_occupancy,
    held_out_distance,
    local_scale_field,
    residual_sums,
    row_distance,
)
from rmr_sklearn._hole_fill import fill_holes, held_out_hole_fills

__all__ = ["CalibratesPredictions", "DelegatesCalibration"]

_PREDICT_CHECKS = {"dtype": [np.float64, np.float32]}


def _check_coverage(coverage):
    if not (
        isinstance(coverage, (float, int, np.floating))
        and not isinstance(coverage, bool)
        and 0 < coverage < 1
    ):
        raise ValueError(
            "coverage must be a share strictly between 0 and 1, e.g. 0.9; got "
            f"{coverage!r}."
        )
    return float(coverage)


def _seed_of(estimator):
    """The calibration's folds' seed: the estimator's integer random_state,
    else 0 (the folds do not depend on the global random state)."""
    seed = getattr(estimator, "random_state", None)
    return int(seed) if isinstance(seed, (int, np.integer)) else 0


class CalibratesPredictions:
    """``calibrate``, ``predict_interval`` and the calibrated std, for an
    estimator that predicts from its own fitted model (see the module)."""

    def _uncertainty_calibration(self):
        return None

    def _held_out_predictions(self, data, plan, rows):
        raise TypeError(
            f"{type(self).__name__} does not support calibrate yet; its std is "
            "the posterior's (predict(return_std=True))."
        )

    def _set_uncertainty_calibration(self, calibration):
        self._held_out_predictions(None, None, None)

    def _fills_holes(self):
        return False

    def _warn_if_compact_breaks_calibration(self):
        """Before ``compact()``: warn where the calibration multiplies the
        posterior std, which needs the statistics that compact drops."""
        calibration = self._uncertainty_calibration()
        if calibration is not None and calibration.uses_posterior:
            warnings.warn(
                f"This {type(self).__name__}'s calibration multiplies the "
                "posterior std, which needs the statistics that compact() drops: "
                "predict_interval and predict(return_std=True) will raise. For a "
                "small calibrated model call compact() first, then calibrate(X, y) "
                "(on the distance to the data alone).",
                UserWarning,
                stacklevel=3,
            )

    @property
    def is_calibrated(self):
        """Whether :meth:`calibrate` has calibrated the current fit: the std
        of ``predict(return_std=True)`` and ``predict_grid`` is then the
        calibrated one and :meth:`predict_interval` works; else the std is
        the posterior's, which in holes grows far less than the error."""
        check_is_fitted(self)
        return self._uncertainty_calibration() is not None

    def calibrate(self, X, y, sample_weight=None):
        """Calibrate the predictive std and the intervals out of sample.

        Whole spatial blocks of the training rows are held out (interior
        blocks, an eighth of the extent on a side: holes with data on every
        side) and a random tenth of the rows (gaps). One pass sums the
        statistics of every group, and each held-out set's model is solved
        from the others with this model's penalty. On the held-out rows the
        squared residual over the posterior variance is fitted as a function
        of the distance to the training points (non-decreasing near the data
        and, apart, away from it); it then multiplies the posterior variance
        in :meth:`predict` (``return_std=True``) and :meth:`predict_grid`.
        A model that fills its holes (``TiledRMR``'s ``hole_fill``) has its
        std away from the data grow instead with the training targets'
        variogram, fitted to the held-out blocks, so that it goes on growing
        in holes larger than they are.
        The residuals over that std give the split-conformal quantiles of
        :meth:`predict_interval`. It costs about one fit.

        Read more in the :ref:`User Guide <calibrated_uncertainty>`.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            The rows the model was fitted on.
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Their targets.
        sample_weight : array-like of shape (n_samples,), default=None
            Their weights, which the held-out models' statistics use; rows of
            zero weight are not scored.

        Returns
        -------
        self : object
            The estimator, calibrated until it is fitted again.

        See Also
        --------
        predict_interval : The calibrated intervals.

        Examples
        --------
        >>> import numpy as np
        >>> from rmr_sklearn import RMRegressor
        >>> rng = np.random.RandomState(0)
        >>> X = rng.uniform(0, 100, size=(3000, 2))
        >>> y = np.sin(X[:, 0] / 10) + 0.1 * rng.normal(size=3000)
        >>> model = RMRegressor(n_components=100, random_state=0).fit(X, y)
        >>> model = model.calibrate(X, y)
        >>> lower, upper = model.predict_interval(X[:5], coverage=0.9)
        >>> bool(np.all(lower < upper))
        True
        """
        check_is_fitted(self)
        data = self._validate_training(
            X, y, sample_weight, reset=False, drop_zero_weight=True
        )
        plan = calibration_plan(
            data.X, data.n_samples, self.n_features_in_, _seed_of(self)
        )
        rows = [data.rows(evaluated) for evaluated in plan.evaluated]
        predictions, stds = self._held_out_predictions(
            data, plan, [X for X, _, _ in rows]
        )
        coverage = self._training_domain().coverage
        near, hole_near, lags = 0.0, None, None
        if coverage is None:
            distances = [np.zeros(len(X)) for X, _, _ in rows]
        else:
            occupancy = group_occupancy(
                data.X, plan.labels, plan.n_groups, coverage, data.sample_weight
            )

            def held_out_distances(hole_near):
                return [
                    held_out_distance(occupancy, left_out, coverage, X, hole_near)
                    for (left_out, _), (X, _, _) in zip(
                        plan.held_out, rows, strict=True
                    )
                ]

            # "Near" from the gaps' distances; beyond it, hole-scaled.
            lags = distances = held_out_distances(None)
            near = near_distance(
                np.concatenate(
                    [d for d, gap in zip(distances, plan.gaps, strict=True) if gap]
                    or [np.zeros(0)]
                )
            )
            hole_near = near
            distances = held_out_distances(hole_near)
        scored = np.concatenate([weight > 0 for _, _, weight in rows])
        truth = np.concatenate([Y for _, Y, _ in rows])
        residuals = truth - np.concatenate(predictions)
        gap = np.concatenate(
            [np.full(len(d), gap) for d, gap in zip(distances, plan.gaps, strict=True)]
        )
        field, local_scale, blocks, variogram = None, None, None, None
        departures, reference_fill = None, None
        if coverage is not None and self._fills_holes():
            variogram = terrain_variogram(
                *data.rows(variogram_rows(data.n_samples, _seed_of(self)))
            )
        elif coverage is not None:
            groups = self._coverage_cell_sums(
                data, coverage, plan.labels, plan.n_groups
            )
            departures = [
                np.zeros_like(mean) if fill is None else mean - fill.blended(X, mean)
                for fill, mean, (X, _, _) in zip(
                    held_out_hole_fills(groups, plan), predictions, rows, strict=True
                )
            ]
            reference_fill = fill_holes(functools.reduce(operator.add, groups))
        if coverage is not None:
            box = self._training_domain().box
            blocks = block_of(box, np.concatenate([X for X, _, _ in rows]))[scored]
            scale_field = self._residual_scale_field(data, coverage)
            field = (scale_field, coverage.origin.copy(), float(coverage.cell))
            local_scale = np.concatenate(
                [field_at(scale_field, coverage, X, beyond=False) for X, _, _ in rows]
            )[scored]
        calibration = fit_calibration(
            residuals[scored],
            None if stds is None else np.concatenate(stds)[scored],
            np.concatenate(distances)[scored],
            near,
            gap=gap[scored],
            local_scale=local_scale,
            field=field,
            block=blocks,
            hole_near=hole_near,
            variogram=variogram,
            lag=None if lags is None else np.concatenate(lags)[scored],
            departure=None
            if departures is None
            else np.concatenate(departures)[scored],
            reference_fill=reference_fill,
        )
        self._set_uncertainty_calibration(calibration)
        return self

    def _residual_scale_field(self, data, coverage):
        """The local scale of the fitted model's residuals on the training
        rows, per cell of the coverage raster (one prediction pass)."""
        predict_mean, _ = self._row_predictors(False)

        def sums(X, Y, weight):
            squared = np.where(weight[:, None] > 0, (Y - predict_mean(X)) ** 2, 0.0)
            return residual_sums(X, squared.mean(axis=1), coverage)

        if not data.is_dask:
            total = sums(data.X, data.Y, data.sample_weight)
        else:
            import dask

            weight = data.sample_weight
            if weight is None:
                weight = dask.array.ones(data.n_samples, chunks=data.X.chunks[0])
            Y = data.Y if data.Y.ndim == 2 else data.Y[:, None]
            parts = [
                dask.delayed(sums)(x, y, w)
                for x, y, w in zip(
                    data.X.to_delayed()[:, 0],
                    Y.rechunk((data.X.chunks[0], -1)).to_delayed()[:, 0],
                    # One tuple per dimension: a bare tuple of sizes would
                    # be read as one size per dimension (uneven chunks).
                    weight.rechunk((data.X.chunks[0],)).to_delayed(),
                    strict=True,
                )
            ]
            computed = dask.compute(*parts)
            total = tuple(
                np.sum([part[i] for part in computed], axis=0) for i in (0, 1)
            )
        return local_scale_field(*total)

    def predict_interval(self, X, coverage=0.9):
        """Prediction intervals of a calibrated model (see :meth:`calibrate`).

        The interval is the prediction plus and minus the calibrated std
        times the split-conformal quantile of the held-out residuals over
        that std: one quantile for the points near the training points (the
        gaps), one for those away from them (holes).

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Coordinates to predict at.
        coverage : float, default=0.9
            The share of new observations the interval should hold, strictly
            between 0 and 1.

        Returns
        -------
        lower : ndarray of shape (n_samples,) or (n_samples, n_targets)
            Lower bounds (a dask array, computed lazily, for a dask X).
        upper : ndarray of the same shape
            Upper bounds.
        """
        coverage = _check_coverage(coverage)
        X = self._validate_rows(X)
        calibration = self._uncertainty_calibration()
        if calibration is None:
            raise ValueError(
                f"This {type(self).__name__} is not calibrated: predict_interval "
                "needs the held-out residuals that calibrate measures. Call "
                "calibrate(X, y) with the training rows after fit."
            )
        calibration.warn_if_beyond(coverage)
        predict_mean, predict_std = self._row_functions(True)
        raster = self._training_domain().coverage

        def bounds(X):
            mean, std = predict_mean(X), predict_std(X)
            distance = row_distance(raster, X, calibration.hole_near)
            half = calibration.half_width(std, distance, coverage)
            return np.concatenate([mean - half, mean + half], axis=1).astype(X.dtype)

        self._warn_if_outside_domain(self._training_domain().n_outside(X), X.shape[0])
        _, n_targets = self._target_shape()
        (both,) = self._apply_rows(X, [bounds], n_columns=2 * n_targets)
        lower, upper = both[:, :n_targets], both[:, n_targets:]
        single_target, _ = self._target_shape()
        return (lower[:, 0], upper[:, 0]) if single_target else (lower, upper)

    def predict_grid_interval(self, xs, ys, *, coverage=0.9, mask_distance=None):
        """Prediction intervals of a calibrated model on a grid (see
        :meth:`predict_interval` and :meth:`predict_grid`).

        Parameters
        ----------
        xs : array-like of shape (n_x,)
            First coordinates of the grid's columns.
        ys : array-like of shape (n_y,)
            Second coordinates of the grid's rows.
        coverage : float, default=0.9
            The share of new observations the interval should hold.
        mask_distance : float, default=None
            Give NaN where the nearest training point is farther than this.

        Returns
        -------
        lower, upper : ndarray of shape (n_y, n_x), or (n_targets, n_y, n_x)
            The bounds, rows along y.
        """
        coverage = _check_coverage(coverage)
        calibration = self._uncertainty_calibration()
        if calibration is None:
            raise ValueError(
                f"This {type(self).__name__} is not calibrated: "
                "predict_grid_interval needs the held-out residuals that "
                "calibrate measures. Call calibrate(X, y) with the training rows "
                "after fit."
            )
        calibration.warn_if_beyond(coverage)
        grid, std = self.predict_grid(
            xs, ys, return_std=True, mask_distance=mask_distance
        )
        xs, ys = np.ravel(xs).astype(np.float64), np.ravel(ys).astype(np.float64)
        distance = grid_distance(
            self._training_domain().coverage, xs, ys, calibration.hole_near
        )
        shape = std.shape
        std = std.reshape(-1, ys.size, xs.size)
        half = calibration.half_width(np.moveaxis(std, 0, -1), distance, coverage)
        half = np.moveaxis(half, -1, 0).reshape(shape)
        return grid - half, grid + half

    # -- what predict and predict_grid use ----------------------------------

    def _row_functions(self, return_std):
        """The row functions of ``predict``: the mean, and with
        ``return_std`` the std, calibrated when the model was."""
        calibration = self._uncertainty_calibration() if return_std else None
        if calibration is None:
            predict_mean, predict_std = self._row_predictors(return_std)
            return [predict_mean, predict_std] if return_std else [predict_mean]
        predict_mean, posterior_std = self._row_predictors(calibration.uses_posterior)
        raster = self._training_domain().coverage

        def predict_std(X):
            posterior = None if posterior_std is None else posterior_std(X)
            distance = row_distance(raster, X, calibration.hole_near)
            scale = calibration.local_scale(X)
            lag = row_distance(raster, X) if calibration.grows_by_lag else None
            departure = None
            if calibration.reference_fill is not None:
                departure = calibration.departure(X, predict_mean(X))
            std = calibration.std(posterior, distance, scale, lag, departure)
            return std.astype(X.dtype, copy=False)

        return [predict_mean, predict_std]

    def _apply_rows(self, X, functions, n_columns=None):
        """Each function of validated numpy rows (n, T), or (n, n_columns),
        applied to X: numpy, or lazily per chunk of a dask X. Without
        ``n_columns`` the results are shaped as y was."""
        single_target, n_targets = self._target_shape()
        squeeze = single_target and n_columns is None
        if not hasattr(X, "__dask_graph__"):
            results = [function(X) for function in functions]
            return [values[:, 0] for values in results] if squeeze else results
        from rmr_sklearn._dask import dask_predict

        def on_chunks(predict_rows):
            def predict_chunk(chunk):
                chunk = check_array(
                    chunk, estimator=type(self).__name__, **_PREDICT_CHECKS
                )
                values = predict_rows(chunk)
                return values[:, 0] if squeeze else values

            width = None if squeeze else (n_columns or n_targets)
            return dask_predict(predict_chunk, X, width)

        return [on_chunks(function) for function in functions]

    def _grids(self, xs, ys, return_std):
        """The grid of values and, with ``return_std``, of the std: the
        calibrated one when the model was. Its posterior std (if a feature)
        is evaluated on at most 32 x 32 points, as it costs M² a point, and
        all but the departure from a fill on at most 512 x 512 (it follows
        the coverage raster's fields), then interpolated."""
        calibration = self._uncertainty_calibration() if return_std else None
        if calibration is None:
            return self._grid_values(xs, ys, return_std)
        grid, _ = self._grid_values(xs, ys, False)
        xf, yf = coarse_axis(xs, FIELD_GRID_POINTS), coarse_axis(ys, FIELD_GRID_POINTS)
        coverage = self._training_domain().coverage
        distance = grid_distance(coverage, xf, yf, calibration.hole_near)
        posterior = None
        if calibration.uses_posterior:
            xc, yc = coarse_axis(xs), coarse_axis(ys)
            # Point by point: a grid backend's values there would cost as much
            # as the whole grid's (the nufft grid's cost barely depends on it).
            _, posterior_std = self._row_predictors(True)
            points = np.column_stack([np.tile(xc, yc.size), np.repeat(yc, xc.size)])
            coarse = posterior_std(points).reshape(yc.size, xc.size, -1)
            variance = grid_interpolation(np.swapaxes(coarse**2, 0, 1), xc, yc, xf, yf)
            posterior = np.sqrt(np.maximum(variance, 0.0))
        scale = calibration.grid_local_scale(xf, yf)
        lag = grid_distance(coverage, xf, yf) if calibration.grows_by_lag else None
        std = calibration.std(posterior, distance, scale, lag)
        if not (np.array_equal(xf, xs) and np.array_equal(yf, ys)):
            std = grid_interpolation(np.swapaxes(std, 0, 1), xf, yf, xs, ys)
        if calibration.reference_fill is not None:
            departure = calibration.grid_departure(xs, ys, grid)
            std = calibration.with_departure(std, departure)
        return grid, np.moveaxis(std, -1, 0).astype(grid.dtype, copy=False)


class DelegatesCalibration:
    """``calibrate`` and ``predict_interval`` of a meta-estimator, delegated
    to its fitted estimator (see
    :class:`~rmr_sklearn._base.DelegatesToFitted`)."""

    @property
    def is_calibrated(self):
        """Whether the fitted model is calibrated (see
        :attr:`RMRegressor.is_calibrated`)."""
        return self._fitted_estimator().is_calibrated

    def calibrate(self, X, y, sample_weight=None):
        """Calibrate the fitted model's std and intervals out of sample (see
        :meth:`RMRegressor.calibrate`).

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            The rows the estimator was fitted on.
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Their targets.
        sample_weight : array-like of shape (n_samples,), default=None
            Their weights.

        Returns
        -------
        self : object
            The estimator, its fitted model calibrated.
        """
        self._fitted_estimator().calibrate(X, y, sample_weight=sample_weight)
        return self

    def predict_interval(self, X, coverage=0.9):
        """Prediction intervals of the calibrated model (see
        :meth:`RMRegressor.predict_interval`).

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Coordinates to predict at.
        coverage : float, default=0.9
            The share of new observations the interval should hold.

        Returns
        -------
        lower, upper : ndarray of shape (n_samples,) or (n_samples, n_targets)
        """
        return self._fitted_estimator().predict_interval(X, coverage=coverage)

    def predict_grid_interval(self, xs, ys, *, coverage=0.9, mask_distance=None):
        """Prediction intervals of the calibrated model on a grid (see
        :meth:`RMRegressor.predict_grid_interval`).

        Parameters
        ----------
        xs, ys : array-like of shape (n_x,) and (n_y,)
            The grid's coordinates.
        coverage : float, default=0.9
            The share of new observations the interval should hold.
        mask_distance : float, default=None
            Give NaN where the nearest training point is farther than this.

        Returns
        -------
        lower, upper : ndarray of shape (n_y, n_x), or (n_targets, n_y, n_x)
        """
        return self._fitted_estimator().predict_grid_interval(
            xs, ys, coverage=coverage, mask_distance=mask_distance
        )
