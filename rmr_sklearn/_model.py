"""The fitted model: one value that holds everything a fitted random mapping
ridge model is, and the functions that predict with it.

An estimator that has been fitted holds one :class:`FittedModel`; its public
attributes (``coef_``, ``mapping_``, ``stats_``, ...) are read from it, and
meta-estimators own fitted estimators rather than copies of their state. This
module knows nothing of estimators: it takes validated arrays.
"""

from dataclasses import dataclass, replace

import numpy as np

from rmr_sklearn._domain import Domain
from rmr_sklearn._engine import grid_backend, in_blocks, predict_backend
from rmr_sklearn._mapping import feature_map_of
from rmr_sklearn._parallel import compute_threads, thread_count
from rmr_sklearn._progress import report_step
from rmr_sklearn._solve import RidgePosterior, solve_ridge
from rmr_sklearn._stats import block_rows

__all__ = [
    "COMPACTED",
    "FittedModel",
    "as_grid",
    "averaged_model",
    "grid_axis",
    "grid_points",
    "solved_model",
    "state_of_0_2",
]

COMPACTED = (
    "was made compact: compact() dropped the statistics that partial_fit and "
    "predict(return_std=True) need; refit it, and call compact() only on the "
    "model you save"
)


@dataclass(frozen=True)
class FittedModel:
    """A fitted model ``y = coef_ᵀ g(W x + b) + intercept_``.

    Attributes
    ----------
    mapping : RandomMappingFeatures
        The fitted mapping.
    coef : ndarray of shape (M, T)
    intercept : ndarray of shape (T,)
    alpha : float
        The penalty the coefficients were solved with (for SGD, its penalty
        on the summed errors; for an average of models, theirs).
    single_target : bool
        Whether y was 1-d: the estimator's ``coef_`` is then (M,) and its
        ``intercept_`` a float.
    fit_intercept : bool
    solver : str
        The solver that fitted it: ``"sgd"``, or the closed-form one.
    domain : Domain
        The training rows' bounding box and coverage.
    penalty_weights : ndarray of shape (M,) or None
        Per-feature weights of the penalty (None: all ones).
    stats : SufficientStats or None
        The statistics the coefficients solve; None when none were kept.
    sgd_state : SGDState or None
        What continues an SGD fit.
    no_stats_reason : str or None
        Without statistics, why (quoted by ``partial_fit`` and
        ``return_std``).
    n_iter : int
        Passes over the data.
    calibration : UncertaintyCalibration or None
        The out-of-sample calibration of the std and the intervals, kept by
        ``compact`` and forgotten by a new fit.
    """

    mapping: object
    coef: np.ndarray
    intercept: np.ndarray
    alpha: float
    single_target: bool
    fit_intercept: bool
    solver: str
    domain: object
    penalty_weights: np.ndarray | None = None
    stats: object = None
    sgd_state: object = None
    no_stats_reason: str | None = None
    n_iter: int = 1
    calibration: object = None

    @property
    def n_targets(self):
        return self.coef.shape[1]

    def compact(self):
        """The same model without what only continuing the fit needs."""
        return replace(self, stats=None, sgd_state=None, no_stats_reason=COMPACTED)

    def posterior(self, owner):
        """The model's :class:`~rmr_sklearn._solve.RidgePosterior`, or an
        error naming ``owner`` (the estimator's class name) and why it has
        none."""
        if self.stats is None:
            raise ValueError(
                f"This {owner} {self.no_stats_reason}; predict(return_std=True) "
                "and a calibration made before compact() (predict_interval) need "
                "the statistics the model was solved from."
            )
        return RidgePosterior(
            self.stats,
            self.coef,
            self.intercept,
            self.alpha,
            self.fit_intercept,
            self.penalty_weights,
        )

    def shaped(self, values):
        """Rows of values for every target, (n, T), shaped as y was."""
        return values[:, 0] if self.single_target else values

    # -- prediction -----------------------------------------------------------

    def predict(self, X, *, algorithm="auto", batch_size=None, n_jobs=None):
        """Predictions at validated numpy rows, (n, T), in X's precision, by
        the backend ``algorithm`` and the rows call for."""
        feature_map = feature_map_of(self.mapping)
        backend = predict_backend(
            algorithm,
            feature_map,
            X,
            n_targets=self.n_targets,
            # The threads the nufft backend would run on: its grids' memory.
            n_threads=thread_count(compute_threads(n_jobs), X.shape[0]),
        )
        return backend.predict(
            feature_map,
            self.coef,
            self.intercept,
            X,
            n_jobs=n_jobs,
            batch_size=batch_size,
        )

    def std(self, X, posterior, *, batch_size=None, n_jobs=None):
        """Predictive standard deviations at validated numpy rows, (n, T)."""
        report_step(f"predictive standard deviations at {X.shape[0]:,} points")
        feature_map = feature_map_of(self.mapping)

        def std_block(block):
            return np.sqrt(posterior.variance(feature_map(block))).astype(X.dtype)

        if X.shape[0] == 0:
            return np.empty((0, self.n_targets), dtype=X.dtype)
        rows = batch_size or block_rows(feature_map.n_components, X.dtype.itemsize)
        return in_blocks(std_block, X, rows, n_jobs)

    def grid(self, xs, ys, *, algorithm="auto", batch_size=None, n_jobs=None):
        """Predictions on the grid ``xs`` x ``ys``, (T, n_y, n_x): exact
        separable products for sin and cos mappings, else point by point."""
        feature_map = feature_map_of(self.mapping)
        return grid_backend(feature_map).grid(
            feature_map, self.coef, self.intercept, xs, ys, n_jobs=n_jobs
        )


def grid_axis(axis, name):
    """A grid's axis as a 1-d float64 array of finite coordinates."""
    axis = np.asarray(axis, dtype=np.float64)
    if axis.ndim > 1:
        raise ValueError(
            f"{name} must be the grid's coordinates along one axis, 1-d; got "
            f"shape {axis.shape}. Pass the axes of a meshgrid, not its arrays "
            "(the grid is every pair of xs and ys)."
        )
    axis = axis.ravel()
    if axis.size == 0 or not np.isfinite(axis).all():
        raise ValueError(
            f"{name} must hold at least one finite coordinate, and only finite "
            f"ones; got {axis.size} values."
        )
    return axis


def grid_points(xs, ys):
    """The points of the grid ``xs`` x ``ys``, x fastest, shape (n, 2)."""
    return np.column_stack([np.tile(xs, ys.size), np.repeat(ys, xs.size)])


def as_grid(values, xs, ys):
    """Values at :func:`grid_points` (x fastest), (n, T), as (T, n_y, n_x)."""
    values = values.reshape(values.shape[0], -1)
    return np.moveaxis(values.reshape(ys.size, xs.size, -1), -1, 0)


def solved_model(
    mapping,
    stats,
    alpha,
    *,
    solver,
    fit_intercept,
    single_target,
    domain,
    penalty_weights=None,
):
    """The model whose coefficients solve ``stats`` with penalty ``alpha``:
    the one solve of every closed-form fit (a fit, a partial_fit, a refit of a
    search, a pooled ensemble, a tile)."""
    coef, intercept = solve_ridge(
        stats,
        alpha,
        solver=solver,
        fit_intercept=fit_intercept,
        penalty_weights=penalty_weights,
    )
    return FittedModel(
        mapping,
        coef,
        intercept,
        float(alpha),
        single_target,
        fit_intercept,
        solver,
        domain,
        penalty_weights=penalty_weights,
        stats=stats,
    )


def averaged_model(models, no_stats_reason):
    """The FittedModel whose coefficients and intercept are the average of
    those of ``models``, which share one mapping (the parallel training of
    Liu et al.). No statistics solve to it; its ``alpha`` is the models'
    common penalty, or their geometric mean when they differ.

    Parameters
    ----------
    models : sequence of FittedModel
        On the same mapping, with targets of the same shape.
    no_stats_reason : str
        Why it has no statistics, as :attr:`FittedModel.no_stats_reason`.

    Returns
    -------
    average : FittedModel
    """
    first = models[0]
    alphas = np.array([model.alpha for model in models])
    alpha = (
        float(alphas[0])
        if np.all(alphas == alphas[0])
        else float(np.exp(np.mean(np.log(alphas))))
    )
    return FittedModel(
        first.mapping,
        np.mean([model.coef for model in models], axis=0),
        np.mean([model.intercept for model in models], axis=0),
        alpha,
        first.single_target,
        first.fit_intercept,
        first.solver,
        first.domain,
        penalty_weights=first.penalty_weights,
        no_stats_reason=no_stats_reason,
        n_iter=max(model.n_iter for model in models),
    )


def state_of_0_2(state):
    """The pickled state of an RMRegressor saved by rmr_sklearn 0.2, which
    kept its fitted model in attributes, with them made one FittedModel
    (``_fitted``), so that its files still load."""
    state = dict(state)
    old = {
        name: state.pop(name, None)
        for name in (
            "mapping_",
            "coef_",
            "intercept_",
            "alpha_",
            "weight_scale_",
            "n_iter_",
            "domain_",
            "stats_",
            "_coverage",
            "_single_target",
            "_fit_intercept",
            "_fitted_penalty_weights",
            "_no_stats_reason",
            "_sgd_state",
        )
    }
    single_target = old["_single_target"]
    coef = np.asarray(old["coef_"], dtype=np.float64)
    state["_fitted"] = FittedModel(
        old["mapping_"],
        coef[:, None] if single_target else coef.T,
        np.atleast_1d(np.asarray(old["intercept_"], dtype=np.float64)),
        float(old["alpha_"]),
        single_target,
        old["_fit_intercept"],
        "sgd" if old["_sgd_state"] is not None else state["solver"],
        Domain(np.asarray(old["domain_"]), old["_coverage"]),
        penalty_weights=old["_fitted_penalty_weights"],
        stats=old["stats_"],
        sgd_state=old["_sgd_state"],
        no_stats_reason=old["_no_stats_reason"],
        n_iter=old["n_iter_"],
    )
    return state
