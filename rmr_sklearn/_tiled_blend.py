"""Prediction and calibration of a model made of tiles: the tiles' models
blended by the tiling's weights, at rows, on grids and held out.

:class:`BlendsTiles` is the base of :class:`~rmr_sklearn._tiled.TiledRMR`
(it is :class:`~rmr_sklearn._base.PredictsRows` for tiles). A subclass sets
``tiling_`` (a :class:`~rmr_sklearn._tiling.Tiling`), ``tiles_`` (a fitted
RMRegressor or None per tile, in the tiling's order), ``coarse_`` (the model
of the tiles without one), ``hole_fill_`` (a
:class:`~rmr_sklearn._hole_fill.HoleFill` or None), ``_target_shape_`` and
``_domain`` when it fits, and has ``n_jobs``, ``_engine_parameters()`` and
``_tiles_compact()`` (whether its tiles dropped their statistics).
"""

import warnings

import numpy as np

from rmr_sklearn._base import PredictsRows
from rmr_sklearn._calibration import held_out_predictions, held_out_references
from rmr_sklearn._choosing.penalty import penalty_weights_of
from rmr_sklearn._domain import OutsideDomainWarning
from rmr_sklearn._engine import sufficient_stats
from rmr_sklearn._hole_fill import cell_sums, held_out_hole_fills
from rmr_sklearn._mapping import feature_map_of
from rmr_sklearn._parallel import (
    compute_threads,
    map_in_threads,
    single_threaded_blas,
    thread_count,
)
from rmr_sklearn._progress import steps_hidden
from rmr_sklearn._tile_rows import weighted_tile_rows

__all__ = ["BlendsTiles"]


class BlendsTiles(PredictsRows):
    """``predict``, ``predict_grid`` and ``calibrate`` of a tiled model: see
    the module docstring for what a subclass provides."""

    def _in_parallel(self, function, arguments):
        """``function(*args)`` for each of ``arguments``, tiles on threads,
        BLAS on one thread in each."""
        # A tile's matrices are small: BLAS threads cost more than they give
        # (a 2000 x 2000 Cholesky took 16 times longer on two BLAS threads
        # than on one, on the busy 2 cores; the DEM's 64 tiles fitted in 9.7 s
        # instead of 44 s), so
        # BLAS has one thread even when the tiles run one after another.
        n_threads = thread_count(compute_threads(self.n_jobs), len(arguments))
        # The tiles' own steps are parts of the one that runs them, on worker
        # threads (which see no progress context) or not.
        with single_threaded_blas(), steps_hidden():
            return map_in_threads(lambda args: function(*args), arguments, n_threads)

    # -- what prediction needs (PredictsRows) -------------------------------

    def _target_shape(self):
        return self._target_shape_

    def _training_domain(self):
        return self._domain

    def _hole_fill(self):
        # Models pickled before the fill existed have none.
        return self.__dict__.get("hole_fill_")

    def _models(self):
        """Each tile's model, the coarse one for those without their own."""
        return [self.coarse_ if model is None else model for model in self.tiles_]

    def _check_tiles_keep_statistics(self):
        """An error naming this estimator where the posterior std is asked of
        tiles that dropped their statistics (``compact``)."""
        if self._tiles_compact():
            raise ValueError(
                f"This {type(self).__name__} was made compact: compact() dropped "
                "its tiles' statistics, which the posterior std of "
                "predict(return_std=True) needs; refit it, and call compact() "
                "only on the model you save."
            )

    def _row_predictors(self, return_std):
        if return_std:
            self._check_tiles_keep_statistics()

        def predict_mean(X):
            mean = self._blend(X, return_std=False)[0]
            fill = self._hole_fill()
            return mean if fill is None else fill.blended(X, mean)

        def predict_std(X):
            # In X's dtype, as the mean and a single model's std.
            return np.sqrt(self._blend(X, return_std=True)[1]).astype(X.dtype)

        return predict_mean, predict_std if return_std else None

    def _blend(self, X, *, return_std):
        """``Σ_t w_t f_t`` at validated rows, (n, T), and with ``return_std``
        the blended predictive variance ``Σ_t w_t σ_t²``."""
        _, n_targets = self._target_shape_
        mean = np.zeros((X.shape[0], n_targets))
        variance = np.zeros_like(mean) if return_std else None
        per_tile = [
            (model, rows, w)
            for model, (_, rows, w) in zip(
                self._models(), self._all_tiles(X), strict=True
            )
            if rows.size
        ]
        with warnings.catch_warnings():
            # The tiles' models predict near their edges, inside the domain.
            warnings.simplefilter("ignore", OutsideDomainWarning)
            results = self._in_parallel(
                predict_tile,
                [(model, X[rows], return_std) for model, rows, _ in per_tile],
            )
        for (_, rows, w), (tile_mean, tile_std) in zip(per_tile, results, strict=True):
            mean[rows] += w[:, None] * tile_mean
            if return_std:
                variance[rows] += w[:, None] * tile_std**2
        return mean.astype(X.dtype, copy=False), variance

    def _all_tiles(self, X):
        """``(index, rows, weights)`` of every tile, rows possibly none."""
        found = {index: (rows, w) for index, rows, w in self.tiling_.tiles_of(X)}
        empty = (np.empty(0, dtype=np.intp), np.empty(0))
        return [(index, *found.get(index, empty)) for index in self.tiling_.indices()]

    def _grid_values(self, xs, ys, return_std):
        if return_std:
            self._check_tiles_keep_statistics()
        _, n_targets = self._target_shape_
        grid = np.zeros((n_targets, ys.size, xs.size))
        variance = np.zeros_like(grid) if return_std else None
        wx = self.tiling_.axis_weights(0, xs)
        wy = self.tiling_.axis_weights(1, ys)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideDomainWarning)
            for model, (i, j) in zip(
                self._models(), self.tiling_.indices(), strict=True
            ):
                columns, rows = (
                    np.flatnonzero(wx[:, i] > 0),
                    np.flatnonzero(wy[:, j] > 0),
                )
                if not columns.size or not rows.size:
                    continue
                values = model.predict_grid(
                    xs[columns], ys[rows], return_std=return_std
                )
                values = values if return_std else (values, None)
                weight = wy[rows, j][:, None] * wx[columns, i][None, :]
                block = np.ix_(np.arange(n_targets), rows, columns)
                grid[block] += weight * values[0].reshape(
                    n_targets, rows.size, columns.size
                )
                if return_std:
                    variance[block] += (
                        weight
                        * values[1].reshape(n_targets, rows.size, columns.size) ** 2
                    )
        fill = self._hole_fill()
        if fill is not None:
            grid = fill.blended_grid(xs, ys, grid)
        return grid, None if variance is None else np.sqrt(variance)

    # -- calibration (CalibratesPredictions) ---------------------------------

    def _uncertainty_calibration(self):
        return self.__dict__.get("_calibration")

    def _set_uncertainty_calibration(self, calibration):
        self._calibration = calibration

    def _fills_holes(self):
        return self._hole_fill() is not None

    def _held_out_predictions(self, data, plan, rows):
        """Each held-out set's tiled model at its rows, as :meth:`predict`
        blends the tiles' models: every model (a tile's, or the coarse one
        for the tiles without) sums the statistics of its training rows per
        group of ``plan`` in one labelled pass, and solves each held-out
        set's model from its totals minus the groups the set leaves out,
        with its own penalty; the posterior variances are blended likewise."""
        # The tiled fit holds its rows in memory; so does its calibration.
        X, Y, weight = data.rows(slice(None))
        # A compact model has no statistics: no posterior (stats_ says why).
        with_posterior = all(
            hasattr(model, "stats_")
            for model in (*self.tiles_, self.coarse_)
            if model is not None
        )
        per_set = [self._all_tiles(X_set) for X_set in rows]
        jobs, served = [], []
        # Each tile's training rows, weighted as its fit weighted them.
        supports = {
            index: (tile_rows, tile_weights)
            for index, tile_rows, tile_weights in weighted_tile_rows(
                self.tiling_, X, weight
            )
        }
        for t, (index, model) in enumerate(
            zip(self.tiling_.indices(), self.tiles_, strict=True)
        ):
            at = [tiles[t][1] for tiles in per_set]
            if model is not None and any(r.size for r in at):
                served.append((t,))
                jobs.append((model, *supports[index], at))
        # The coarse model, at the rows of every tile without a model.
        coarse_tiles = [t for t, model in enumerate(self.tiles_) if model is None]
        if coarse_tiles:
            at = [
                np.unique(np.concatenate([tiles[t][1] for t in coarse_tiles]))
                for tiles in per_set
            ]
            served.append(tuple(coarse_tiles))
            jobs.append((self.coarse_, slice(None), weight, at))
        results = self._in_parallel(
            held_out_of_model,
            [
                (
                    model,
                    (X[train], Y[train], train_weight, plan.labels[train]),
                    plan,
                    [X_set[r] for X_set, r in zip(rows, at, strict=True)],
                    with_posterior,
                    self._engine_parameters(),
                )
                for model, train, train_weight, at in jobs
            ],
        )
        _, n_targets = self._target_shape_
        means = [np.zeros((len(X_set), n_targets)) for X_set in rows]
        variances = [np.zeros_like(mean) for mean in means]
        for tiles, (*_, at), (predictions, stds) in zip(
            served, jobs, results, strict=True
        ):
            for k, tiles_of_set in enumerate(per_set):
                for t in tiles:
                    _, tile_rows, w = tiles_of_set[t]
                    position = np.searchsorted(at[k], tile_rows)
                    means[k][tile_rows] += w[:, None] * predictions[k][position]
                    if with_posterior:
                        variances[k][tile_rows] += w[:, None] * stds[k][position] ** 2
        if self._hole_fill() is not None:
            means = held_out_fills(
                (X, Y, weight), plan, rows, means, self._domain.coverage
            )
        return means, [np.sqrt(v) for v in variances] if with_posterior else None


def held_out_fills(training, plan, rows, means, coverage):
    """The held-out sets' predictions ``means`` at their rows ``rows`` with
    each set's hole fill, from the cell sums of the groups it keeps."""
    X, Y, weight = training
    groups = cell_sums(X, Y, weight, coverage, plan.labels, plan.n_groups)
    return [
        mean if fill is None else fill.blended(X_set, mean)
        for fill, X_set, mean in zip(
            held_out_hole_fills(groups, plan), rows, means, strict=True
        )
    ]


def predict_tile(model, X, return_std):
    """A tile's (mean, std) at its rows, each (n, T)."""
    result = model.predict(X, return_std=return_std)
    mean, std = result if return_std else (result, None)
    mean = mean.reshape(X.shape[0], -1)
    return mean, None if std is None else std.reshape(X.shape[0], -1)


def held_out_of_model(model, training, plan, rows, with_posterior, engine):
    """``(predictions, stds)`` of each held-out set's model of a fitted
    RMRegressor at its rows ``rows``: its training rows ``training``,
    ``(X, Y, sample_weight, labels)``, summed per group of ``plan`` under
    its mapping, and each set's model solved from them with its penalty
    (see :func:`~rmr_sklearn._calibration.held_out_predictions`)."""
    X, Y, sample_weight, labels = training
    feature_map = feature_map_of(model.mapping_)
    y_offset, s_offset = held_out_references(
        model.solver,
        model.stats_ if with_posterior else None,
        model.intercept_,
        feature_map.n_components,
        plan,
    )
    group_stats = sufficient_stats(
        feature_map,
        X,
        Y,
        sample_weight,
        labels,
        y_offset=y_offset,
        s_offset=s_offset,
        n_groups=plan.n_groups,
        **engine,
    )
    settings = {
        "alpha": model.alpha_,
        "solver": model.solver,
        "fit_intercept": model.fit_intercept,
        "penalty_weights": penalty_weights_of(model.get_params(deep=False)),
    }
    return held_out_predictions(
        feature_map, group_stats, plan, rows, settings, with_posterior
    )
