"""Calibrated uncertainty: the relation between the held-out error and what it
grows with, fitted from out-of-fold residuals, and the prediction intervals
of split-conformal quantiles on the same residuals.

The posterior standard deviation of a random-feature model is blind in holes
(a global feature's posterior is pinned by data far away), so the error there
is learned from the data instead: whole spatial blocks are held out
(:class:`~rmr_sklearn.BlockKFold`, interior blocks, so that each is a hole
with data on every side), and a random share of the rows as "gaps". The
statistics of every group come from one labelled pass; each held-out set's
model is solved from the total minus its groups. On the held-out rows the
squared residual over the posterior variance is a function of the distance
to the nearest training point; fitted as a table non-decreasing near the
data and, apart, away from it, with a power law beyond it, it multiplies
the posterior variance. For a model that fills its holes the base grows,
away from the data, with the training targets' variogram (how much the
terrain varies over the distance to the data), which goes on beyond the
size of the blocks. The same residuals, over the calibrated std, give the
conformal quantiles of the intervals, one set near the data and one away
from it.

Everything here is a plain function on arrays (or the small value
:class:`UncertaintyCalibration`); it knows nothing of estimators.
"""

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from rmr_sklearn._choosing.splitters import BlockKFold
from rmr_sklearn._coverage_fields import Raster, field_at, grid_field
from rmr_sklearn._solve import RidgePosterior, solve_ridge
from rmr_sklearn._stats import check_gram_fits_memory

__all__ = [
    "CalibrationPlan",
    "UncertaintyCalibration",
    "block_of",
    "calibration_plan",
    "fit_calibration",
    "held_out_predictions",
    "held_out_references",
    "near_distance",
    "remainder_groups",
    "sums_match",
    "terrain_variogram",
    "variogram_rows",
]

# Blocks per side of the spatial folds (an eighth of the extent, as the holes
# benchmark's spatial CV), folds of interior blocks, and the share of rows
# held out at random as gaps.
BLOCKS_PER_SIDE = 8
N_BLOCK_FOLDS = 4
GAP_SHARE = 0.1
# Held-out rows evaluated per held-out set: enough for the table and the
# quantiles, few enough that their posterior variances cost less than a fit.
MAX_EVALUATED_ROWS = 2500
# Rows per distance bin of the table, and at most this many bins.
ROWS_PER_BIN = 150
MAX_BINS = 12
# Rows nearer the data than this quantile of the gaps' distances are "near".
NEAR_QUANTILE = 0.95
# Scores kept per conformal class (order statistics, evenly spaced).
MAX_SCORES = 2000
# Away from the data the errors of a hole move together: the far std is that
# of this quantile, over the held-out blocks of at least MIN_BLOCK_ROWS far
# rows, of each block's mean squared score; the far interval's quantile is
# at least the largest, over those blocks, of each block's own (kept at
# BLOCK_LEVELS), so that a new hole as hard as the hardest is covered.
BLOCK_SHARE = 0.75
MIN_BLOCK_ROWS = 10
BLOCK_LEVELS = np.linspace(0.5, 0.99, 50)
# Beyond the table, the variance ratio grows as distance**power.
_DEFAULT_POWER, _MAX_POWER = 2.0, 4.0
# Away from the data the error grows faster than the posterior std: over the
# held-out blocks (of the seed-0 synthetic terrain, TiledRMR) the RMS
# residual went from 0.5 to 3.5 times the blocks' mean posterior std as that
# grew 5-fold (Spearman 0.84 between the two). So beyond ``near`` the std is a power of
# the posterior's, fitted over the blocks where there are this many, the
# power at least 1 and at most _MAX_STD_POWER.
MIN_POWER_BLOCKS = 8
_MAX_STD_POWER = 2.5
# A model that fills its holes predicts there what the surface around them
# continues to; its error grows as the terrain varies over the distance to
# the data, the square root of the semivariogram at that lag, which the
# blocks' residuals cannot show beyond their own size (bench_uncertainty's
# DEM, the 4.2 km hole: the error x5 from its edge to its centre, the std
# calibrated on the posterior x2.4). Estimated from the pairs of this many
# random rows, in lag bins of at least MIN_VARIOGRAM_PAIRS pairs.
VARIOGRAM_ROWS = 2000
VARIOGRAM_BINS = 40
MIN_VARIOGRAM_PAIRS = 30


@dataclass(frozen=True)
class CalibrationPlan:
    """The groups of one calibration pass and what each held-out set is.

    Attributes
    ----------
    labels : ndarray of shape (n_samples,)
        The group of each row, in ``[0, n_groups)``.
    n_groups : int
    held_out : tuple of (tuple of int, int)
        For each held-out set, the groups its model leaves out and the group
        whose rows it is evaluated on.
    evaluated : tuple of ndarray
        For each held-out set, the (sorted) rows evaluated, a subsample of
        its group.
    gaps : tuple of bool
        For each held-out set, whether its rows were held out at random (gaps)
        rather than as spatial blocks.
    """

    labels: np.ndarray
    n_groups: int
    held_out: tuple
    evaluated: tuple
    gaps: tuple


def calibration_plan(X, n_samples, n_features, seed):
    """The groups of a calibration over rows X (numpy or dask).

    For 2 columns: ``N_BLOCK_FOLDS`` folds of interior blocks of a grid of
    ``BLOCKS_PER_SIDE`` blocks per side, the rows never held out, and a
    random ``GAP_SHARE`` of all rows, the gaps. Each block fold's model
    leaves out the fold and the gaps (so that the fold is a hole); the gaps'
    model leaves out the gaps. Other inputs have no coverage raster to
    measure distances on: ``N_BLOCK_FOLDS + 1`` random folds, each held out
    in turn.
    """
    rng = np.random.RandomState(seed)
    if n_features == 2:
        labels = _block_labels(X, n_samples, seed)
        # Group N_BLOCK_FOLDS: rows of blocks never held out.
        gap_group = N_BLOCK_FOLDS + 1
        labels[rng.uniform(size=n_samples) < GAP_SHARE] = gap_group
        held_out = [((k, gap_group), k) for k in range(N_BLOCK_FOLDS)]
        held_out.append(((gap_group,), gap_group))
        held_out = [entry for entry in held_out if np.any(labels == entry[1])]
        n_groups = N_BLOCK_FOLDS + 2
    else:
        n_groups = N_BLOCK_FOLDS + 1
        labels = rng.permutation(np.arange(n_samples) % n_groups)
        held_out = [((k,), k) for k in range(n_groups)]
    evaluated = tuple(
        np.sort(_subsample(np.flatnonzero(labels == group), MAX_EVALUATED_ROWS, rng))
        for _, group in held_out
    )
    gaps = tuple(n_features != 2 or group == N_BLOCK_FOLDS + 1 for _, group in held_out)
    return CalibrationPlan(labels, n_groups, tuple(held_out), evaluated, gaps)


def _block_labels(X, n_samples, seed):
    """The block fold of each row, ``N_BLOCK_FOLDS`` for rows of blocks never
    held out; every block when too few are interior."""
    labels = np.full(n_samples, N_BLOCK_FOLDS, dtype=np.intp)
    for test_blocks in ("interior", "all"):
        folds = BlockKFold(
            shape=BLOCKS_PER_SIDE,
            n_splits=N_BLOCK_FOLDS,
            random_state=seed,
            test_blocks=test_blocks,
        )
        try:
            for fold, (_, test) in enumerate(folds.split(X)):
                labels[test] = fold
            return labels
        except ValueError:
            continue
    raise ValueError(
        f"calibrate holds out {N_BLOCK_FOLDS} folds of spatial blocks, but the "
        "training rows occupy fewer blocks; calibrate on more rows."
    )


def block_of(box, X):
    """The calibration block of each row (a grid of ``BLOCKS_PER_SIDE``
    blocks per column over ``box``), one integer per row."""
    low, width = box[:, 0], np.maximum(box[:, 1] - box[:, 0], 1e-300)
    cells = np.floor((np.asarray(X, np.float64) - low) / width * BLOCKS_PER_SIDE)
    cells = np.clip(cells.astype(np.int64), 0, BLOCKS_PER_SIDE - 1)
    return np.ravel_multi_index(tuple(cells.T), (BLOCKS_PER_SIDE,) * X.shape[1])


def _subsample(rows, size, rng):
    return rows if rows.size <= size else rng.choice(rows, size, replace=False)


def held_out_references(solver, stats, intercept, n_components, plan):
    """``(y_offset, s_offset)`` of the statistics of a fitted model's
    held-out sets (those of its own statistics ``stats``, or of its
    ``intercept`` (T,) when it kept none), after checking that they can be
    solved (``solver``) and held in memory (``n_components`` features)."""
    if solver == "sgd":
        raise ValueError(
            "calibrate solves each held-out set's model from statistics, "
            "which solver='sgd' does not keep; fit with a closed-form solver."
        )
    check_gram_fits_memory(n_components, n_matrices=plan.n_groups + 3)
    if stats is not None:
        return stats.y_offset, stats.s_offset
    return np.atleast_1d(np.asarray(intercept, np.float64)), np.zeros(n_components)


def remainder_groups(plan):
    """The groups of ``plan`` that no held-out set leaves out: their rows
    enter only the totals, so a model's own statistics of all the rows,
    less the other groups', are their sum (see :func:`sums_match`)."""
    left_out = {group for groups, _ in plan.held_out for group in groups}
    return [group for group in range(plan.n_groups) if group not in left_out]


def sums_match(stats, Y, sample_weight):
    """Whether the rows of targets ``Y`` (n, T) and weights sum to the
    count, weights and (squared) targets that ``stats`` summed: the rows a
    model was fitted on, as far as can be told without mapping them."""
    weight = np.asarray(sample_weight, dtype=np.float64)
    centred = np.asarray(Y, dtype=np.float64) - stats.y_offset
    totals = (
        float(weight.sum()),
        weight @ centred,
        weight @ centred**2,
    )
    scale = max(abs(stats.sum_w), np.finfo(np.float64).tiny)
    return (
        len(weight) == stats.n_samples
        and abs(totals[0] - stats.sum_w) <= 1e-9 * scale
        and np.allclose(totals[1], stats.sum_y, rtol=1e-9, atol=1e-9 * scale)
        and np.allclose(totals[2], stats.yy, rtol=1e-9, atol=0.0)
    )


def held_out_predictions(feature_map, group_stats, plan, rows, model, with_posterior):
    """Predictions (and posterior standard deviations) of each held-out set's
    model at its evaluated rows.

    Parameters
    ----------
    feature_map : FeatureMap
    group_stats : list of SufficientStats
        One per group of ``plan``.
    plan : CalibrationPlan
    rows : list of ndarray
        The evaluated rows' X (numpy), one per held-out set; a set of no
        rows is not solved.
    model : dict
        ``alpha``, ``solver``, ``fit_intercept`` and ``penalty_weights`` of
        the model being calibrated.
    with_posterior : bool
        Also give the posterior standard deviations.

    Returns
    -------
    predictions : list of ndarray of shape (n_rows, T)
    stds : list of ndarray of shape (n_rows, T), or None
    """
    total = group_stats[0].copy()
    for part in group_stats[1:]:
        total.iadd(part)
    predictions, stds = [], [] if with_posterior else None
    n_targets = total.cross.shape[1]
    for (left_out, _), X in zip(plan.held_out, rows, strict=True):
        if len(X) == 0:
            # A tile that holds none of the set's rows: nothing to solve.
            predictions.append(np.zeros((0, n_targets)))
            if with_posterior:
                stds.append(np.zeros((0, n_targets)))
            continue
        train = total.copy()
        for group in left_out:
            train = train - group_stats[group]
        if with_posterior:
            # One factorisation gives the solution and the posterior (the
            # solution of any closed-form solver: the system is the same).
            coef, intercept, posterior = RidgePosterior.solved(
                train, model["alpha"], model["fit_intercept"], model["penalty_weights"]
            )
        else:
            coef, intercept = solve_ridge(
                train,
                model["alpha"],
                solver=model["solver"],
                fit_intercept=model["fit_intercept"],
                penalty_weights=model["penalty_weights"],
            )
        S = feature_map(X).astype(np.float64)
        predictions.append(S @ coef + intercept)
        if with_posterior:
            stds.append(np.sqrt(posterior.variance(S)))
    return predictions, stds


# -- the relation --------------------------------------------------------------


@dataclass(frozen=True)
class UncertaintyCalibration:
    """A fitted relation between the held-out error and the distance to the
    training points (and the posterior std), and its conformal quantiles.

    The calibrated standard deviation is ``posterior_std * sqrt(ratio(d))``
    (``scale * sqrt(ratio(d))`` without a posterior), ``ratio`` the mean
    squared held-out residual over the posterior variance at distance d:
    linear between ``knots``, growing as ``d**power`` beyond the last.

    Attributes
    ----------
    knots : ndarray of shape (n_knots,)
        Distances, increasing.
    ratios : ndarray of shape (n_knots, T)
        The variance ratio at the knots, non-decreasing over the knots near
        the data and over the others.
    power : ndarray of shape (T,)
        The exponent beyond the last knot.
    near : float
        Distances up to this are "near" the data (the gaps' conformal class).
    scores : tuple of ndarray
        Sorted ``|residual| / calibrated std`` of the near and the far class,
        each (n_scores, T), and their counts in ``n_scores``.
    n_scores : tuple of int
        The number of residuals of each class (before any subsampling).
    uses_posterior : bool
        Whether the posterior std is a feature (the model kept its
        statistics); else distance alone.
    max_distance : float
        The largest distance of a held-out row: beyond it the relation is
        extrapolated.
    scale_field : ndarray of shape (n_x, n_y) or None
        The local scale of the training residuals relative to their global
        RMS, per cell of a raster of origin ``field_origin`` and side
        ``field_cell`` (the coverage's); None where there is none (inputs of
        other than 2 columns): a scale of 1.
    field_origin : ndarray of shape (2,) or None
    field_cell : float
    block_quantiles : ndarray of shape (n_blocks, len(BLOCK_LEVELS), T) or None
        Each held-out block's quantiles of its far rows' scores; the far
        class's quantile is at least the largest of them (see
        :meth:`quantile`).
    hole_near : float or None
        The distances it was fitted on are :func:`hole_scaled` beyond this
        (the ``near`` of the gaps); None, raw distances.
    std_power, std_reference : ndarray of shape (T,) or None
        Beyond ``near`` the (posterior std * local scale) enters as
        ``reference * (base / reference)**g``, g rising from 1 at ``near`` to
        ``std_power`` at twice it (see :func:`_powered`); None, as it is.
    variogram_lags : ndarray of shape (n_lags,) or None
    variogram_std : ndarray of shape (n_lags, T) or None
        For a model that fills its holes, the square root of the training
        targets' semivariogram at the lags (:func:`terrain_variogram`), to
        the power with which the held-out far rows' errors grow with it:
        beyond ``near`` the base grows from the posterior std to
        ``std_reference * local scale`` times its growth from ``near`` (see
        :func:`_grown`), in place of ``std_power``; ``std_reference`` is
        then the far rows' RMS residual over that (local scale * growth).
    reference_fill : HoleFill or None
        For a model that predicts its holes with its own features, the hole
        fill of its training rows: away from the data a prediction's
        departure from it (see :meth:`departure`) is added to the std in
        quadrature; None, none.
    """

    knots: np.ndarray
    ratios: np.ndarray
    power: np.ndarray
    near: float
    scores: tuple
    n_scores: tuple
    uses_posterior: bool
    max_distance: float
    scale_field: np.ndarray | None = None
    field_origin: np.ndarray | None = None
    field_cell: float = 0.0
    block_quantiles: np.ndarray | None = None
    hole_near: float | None = None
    std_power: np.ndarray | None = None
    std_reference: np.ndarray | None = None
    variogram_lags: np.ndarray | None = None
    variogram_std: np.ndarray | None = None
    reference_fill: object = None

    def local_scale(self, X):
        """The local scale of the residuals at rows X (n, 2), (n,)."""
        if self.scale_field is None:
            return np.ones(len(X))
        return field_at(self.scale_field, self._raster(), X, beyond=False)

    def grid_local_scale(self, xs, ys):
        """The local scale at the grid ``xs`` x ``ys``, (n_y, n_x)."""
        if self.scale_field is None:
            return np.ones((ys.size, xs.size))
        return grid_field(self.scale_field, self.field_origin, self.field_cell, xs, ys)

    def _raster(self):
        return Raster(self.field_origin, self.field_cell, self.scale_field.shape)

    @property
    def grows_by_lag(self):
        """Whether :meth:`std` takes the unscaled distance (``lag``)."""
        return self.variogram_std is not None and self.hole_near is not None

    def ratio(self, distance):
        """The variance ratio at ``distance`` (any shape), (..., T)."""
        return _ratio(self.knots, self.ratios, self.power, distance)

    def departure(self, X, mean):
        """How far predictions ``mean`` (n, T) at rows X depart from the
        reference fill, where it takes over (zeros without one), (n, T)."""
        if self.reference_fill is None:
            return np.zeros_like(mean)
        return mean - self.reference_fill.blended(X, mean)

    def grid_departure(self, xs, ys, grid):
        """:meth:`departure` of the grid of predictions ``grid`` (T, n_y,
        n_x), as (n_y, n_x, T)."""
        if self.reference_fill is None:
            return np.zeros(np.moveaxis(grid, 0, -1).shape)
        departed = grid - self.reference_fill.blended_grid(xs, ys, grid)
        return np.moveaxis(departed, 0, -1)

    def std(self, posterior_std, distance, local_scale=None, lag=None, departure=None):
        """The calibrated std from the posterior std (..., T), or None when
        it is not a feature, the distance (...), the local scale (...), for
        a model that fills its holes the distance to the data unscaled by
        the hole's size (``lag``, default ``distance``), and for one with a
        reference fill the predictions' :meth:`departure` (..., T)."""
        scale = np.sqrt(self.ratio(distance))
        base = np.ones_like(scale) if posterior_std is None else posterior_std
        local = np.ones(scale.shape[:-1]) if local_scale is None else local_scale
        base = base * np.asarray(local)[..., None]
        if self.variogram_std is not None:
            grown = _grown(
                base,
                local,
                distance if lag is None else lag,
                self.near,
                (self.variogram_lags, self.variogram_std),
                self.std_reference,
            )
        else:
            grown = _powered(
                base, distance, self.near, self.std_power, self.std_reference
            )
        if departure is None:
            return grown * scale
        return self.with_departure(grown * scale, departure)

    @staticmethod
    def with_departure(std, departure):
        """The std (..., T) of :meth:`std` without a departure, with the
        predictions' :meth:`departure` (..., T) added in quadrature."""
        return np.hypot(std, departure)

    def warn_if_beyond(self, coverage):
        """Warn, as from the caller's caller, where ``coverage`` asks for a
        conformal rank beyond a class's number of residuals: its interval is
        then that of the largest (see :meth:`quantile`), short of it."""
        fewest = min(self.n_scores)
        if math.ceil((fewest + 1) * coverage) > fewest:
            warnings.warn(
                f"coverage={coverage} needs at least "
                f"{math.ceil(coverage / (1 - coverage))} held-out residuals of a "
                f"kind; this calibration has {fewest}, so the interval is that of "
                "the largest and may cover less. Calibrate on more rows, or ask "
                "for a lower coverage.",
                UserWarning,
                stacklevel=3,
            )

    def quantile(self, coverage):
        """The conformal quantile of each class at ``coverage``, (2, T): the
        ``ceil((n + 1) coverage)``-th smallest score of the class (its
        largest when that is beyond n); for the far class at least the
        largest, over the held-out blocks, of each block's own quantile at
        ``coverage``. A hole's errors move together (its rows are not
        exchangeable with other holes' rows), and a hole larger than the
        blocks is harder than they are: the conformal quantile over blocks
        (the ``ceil((B + 1) coverage)``-th of B), which covers a hole like
        the blocks, left the 90% interval covering 70% of the DEM's 4.2 km
        hole and 77.6% of a synthetic terrain's 160 m hole (TiledRMR); the
        hardest block's covered 85.1% and 99.8% (bench_uncertainty.py)."""
        quantiles = []
        for sorted_scores, n in zip(self.scores, self.n_scores, strict=True):
            quantiles.append(_conformal_quantile(sorted_scores, n, coverage))
        quantiles = np.array(quantiles)
        if self.block_quantiles is not None:
            per_block = np.stack(
                [
                    [
                        np.interp(coverage, BLOCK_LEVELS, block[:, t])
                        for t in range(block.shape[1])
                    ]
                    for block in self.block_quantiles
                ]
            )
            quantiles[1] = np.maximum(quantiles[1], per_block.max(axis=0))
        return quantiles

    def half_width(self, std, distance, coverage):
        """Half the width of the interval at ``coverage``: the class's
        quantile times the calibrated std (..., T)."""
        quantile = self.quantile(coverage)
        far = (np.asarray(distance) > self.near)[..., None]
        # A zero std is a certain prediction, whatever the quantile.
        return np.where(std > 0, np.where(far, quantile[1], quantile[0]) * std, 0.0)


def fit_calibration(
    residuals,
    posterior_std,
    distance,
    near,
    gap=None,
    local_scale=None,
    field=None,
    block=None,
    hole_near=None,
    variogram=None,
    lag=None,
    departure=None,
    reference_fill=None,
):
    """The :class:`UncertaintyCalibration` of held-out residuals.

    Parameters
    ----------
    residuals : ndarray of shape (n, T)
        Held-out residuals (truth minus prediction).
    posterior_std : ndarray of shape (n, T) or None
        The held-out models' posterior std at the rows; None fits the
        distance alone.
    distance : ndarray of shape (n,)
        Distance of each row to its model's training points.
    near : float
        Rows at this distance or nearer are near the data (gaps); see
        :func:`near_distance`.
    gap : ndarray of bool of shape (n,), default=None
        Whether each row was held out at random (a gap) rather than with its
        spatial block. Near the data only gaps are scored: a block's rows
        that are near the data lie at its edge, with data on one side only.
        None takes every row as a gap.
    local_scale : ndarray of shape (n,), default=None
        The local scale of the residuals at the rows (see
        :func:`local_scale_field`); None is 1.
    field : tuple, default=None
        ``(scale_field, origin, cell)`` to keep, from which
        :meth:`UncertaintyCalibration.local_scale` reads the local scale.
    block : ndarray of int of shape (n,), default=None
        The spatial block of each row, for the far class's per-block
        quantiles; None gives none.
    hole_near : float, default=None
        Whether (and beyond which distance) ``distance`` is
        :func:`hole_scaled`, to keep for the distances of new points.
    variogram : tuple, default=None
        ``(lags, std)`` of :func:`terrain_variogram`, for a model that fills
        its holes: away from the data the base grows with it (see
        :func:`_grown`) instead of as a power of the posterior std.
    lag : ndarray of shape (n,), default=None
        With ``variogram``, each row's distance to its model's training
        points unscaled by the hole's size (the variogram's lag); None is
        ``distance``.
    departure : ndarray of shape (n, T), default=None
        Each held-out prediction's departure from its set's hole fill (see
        :meth:`UncertaintyCalibration.departure`), for a model that predicts
        its holes with its own features: the table is fitted on what it
        leaves of the squared residual, and the std adds it in quadrature.
    reference_fill : HoleFill, default=None
        The fill of all the training rows, kept for new points' departures.

    Returns
    -------
    calibration : UncertaintyCalibration
    """
    residuals = np.asarray(residuals, dtype=np.float64)
    distance = np.asarray(distance, dtype=np.float64)
    lag = distance if lag is None else np.asarray(lag, dtype=np.float64)
    local_scale = np.ones(len(distance)) if local_scale is None else local_scale
    kept = np.ones(len(distance), dtype=bool)
    if gap is not None:
        kept = np.asarray(gap) | (distance > near)
    departure = np.zeros_like(residuals) if departure is None else departure
    residuals, distance, lag, local_scale, departure = (
        residuals[kept],
        distance[kept],
        lag[kept],
        local_scale[kept],
        np.asarray(departure, dtype=np.float64)[kept],
    )
    # What the departure from the fill leaves of each squared residual: a
    # model's features that go astray in a hole do so by about that much.
    remaining = np.sqrt(np.maximum(residuals**2 - departure**2, 0.0))
    block = None if block is None else np.asarray(block)[kept]
    base = np.ones_like(residuals) if posterior_std is None else posterior_std[kept]
    # A posterior std below rounding of the residuals (an exactly fitted
    # constant target) counts as that much: the squared scores stay finite.
    rounding = np.finfo(np.float64).eps * np.sqrt(np.mean(residuals**2, axis=0))
    base = np.maximum(base * local_scale[:, None], np.maximum(rounding, 1e-300))
    far_rows = distance > near
    if variogram is None:
        std_power, std_reference = _std_power(remaining, base, far_rows, block)
        base = _powered(base, distance, near, std_power, std_reference)
    else:
        std_power, std_reference = None, None
        if far_rows.any():
            # In the residuals' units: the tiles' posterior std in a filled
            # hole says nothing of the fill's error (the DEM walk-through's
            # far rows: a posterior std of 1,314 m, errors of 25 to 116 m).
            scaled = residuals[far_rows] / local_scale[far_rows, None]
            variogram = _held_out_growth(variogram, scaled, lag[far_rows])
            growth = _variogram_at(variogram, lag[far_rows]) / _variogram_at(
                variogram, near
            )
            std_reference = np.sqrt(np.mean((scaled / growth) ** 2, axis=0))
        base = _grown(base, local_scale, lag, near, variogram, std_reference)
    z2 = (remaining / base) ** 2
    bins = _distance_bins(distance, near)
    knots = np.array([distance[rows].mean() for rows in bins])
    counts = np.array([rows.size for rows in bins], dtype=np.float64)
    means = np.array([z2[rows].mean(axis=0) for rows in bins])
    far = knots > near
    ratios = _non_decreasing_by_class(means, counts, far)
    if far.any():
        ratios[far] *= _block_factor(z2, distance > near, block)
        ratios = _non_decreasing_by_class(ratios, counts, far)
    ratios = np.maximum(ratios, np.finfo(np.float64).tiny)
    power = np.array([_tail_power(knots, ratios[:, t]) for t in range(z2.shape[1])])
    width = np.hypot(base * np.sqrt(_ratio(knots, ratios, power, distance)), departure)
    # An exact prediction of a zero std (a constant target) needs no width;
    # an error there, no multiple of it.
    scores = np.divide(
        np.abs(residuals),
        width,
        out=np.where(residuals == 0, 0.0, np.inf),
        where=width > 0,
    )
    classes = [distance <= near, distance > near]
    if classes[1].sum() < 20 or classes[0].sum() < 20:
        classes = [np.ones(len(distance), dtype=bool)] * 2
    scale_field, origin, cell = (None, None, 0.0) if field is None else field
    return UncertaintyCalibration(
        knots,
        ratios,
        power,
        near,
        tuple(_order_statistics(scores[rows]) for rows in classes),
        tuple(int(rows.sum()) for rows in classes),
        posterior_std is not None,
        float(np.max(distance)) if len(distance) else 0.0,
        scale_field,
        origin,
        cell,
        _block_quantiles(scores, distance > near, block),
        hole_near,
        std_power,
        std_reference,
        *((None, None) if variogram is None else variogram),
        reference_fill,
    )


def _block_factor(z2, far, block):
    """How much more the ``BLOCK_SHARE`` quantile, over held-out blocks of
    ``MIN_BLOCK_ROWS`` far rows or more, of each block's mean squared score
    is than the mean over all far rows, (T,), at least 1: a hole's errors
    move together, so its std is calibrated against the worse blocks, not
    the average one."""
    means = [z2[rows].mean(axis=0) for rows in _far_blocks(far, block)]
    if len(means) < 3:
        return np.ones(z2.shape[1])
    pooled = z2[far].mean(axis=0)
    worse = np.quantile(np.array(means), BLOCK_SHARE, axis=0)
    # No far residual at all (a constant target): nothing to scale.
    factor = np.divide(worse, pooled, out=np.ones_like(pooled), where=pooled > 0)
    return np.maximum(factor, 1.0)


def _std_power(residuals, base, far, block):
    """``(power, reference)``, each (T,): the slope of the held-out blocks'
    log RMS residual on their log geometric-mean ``base`` (the posterior std
    times the local scale) over their far rows, clipped to
    ``[1, _MAX_STD_POWER]``, and that geometric mean over all far rows;
    ``(None, None)`` for fewer than ``MIN_POWER_BLOCKS`` blocks of
    ``MIN_BLOCK_ROWS`` far rows or more."""
    blocks = _far_blocks(far, block)
    if len(blocks) < MIN_POWER_BLOCKS:
        return None, None
    with np.errstate(divide="ignore"):  # a block of no residual: no slope
        log_rms = np.log([np.sqrt(np.mean(residuals[b] ** 2, axis=0)) for b in blocks])
    log_base = np.array([np.log(base[rows]).mean(axis=0) for rows in blocks])
    power = _slopes(log_base, log_rms, np.ones(len(blocks)))
    reference = np.exp(np.log(base[far]).mean(axis=0))
    return np.clip(power, 1.0, _MAX_STD_POWER), reference


def _powered(base, distance, near, power, reference):
    """``base`` (..., T) beyond ``near``: ``reference * (base /
    reference)**g``, the exponent g rising linearly from 1 at ``near`` to
    ``power`` at twice ``near`` (``base`` itself when ``power`` is None)."""
    beyond = None if power is None else _beyond_near(base, distance, near)
    if beyond is None:
        return base
    base, _, far, ramp = beyond
    exponent = 1.0 + (np.asarray(power) - 1.0) * ramp
    powered = base.copy()
    powered[far] = reference * (base[far] / reference) ** exponent
    return powered


def _beyond_near(base, distance, near):
    """``(base, d, far, ramp)``: ``base`` (..., T) as floats, ``distance``
    broadcast to its points, which of them are beyond ``near`` and, for
    those, a ramp (n_far, 1) from 0 at ``near`` to 1 at twice it; None when
    none is beyond (only the far points change: on a grid, mostly few)."""
    base = np.asarray(base, dtype=np.float64)
    d = np.broadcast_to(np.asarray(distance, dtype=np.float64), base.shape[:-1])
    far = d > near
    if not far.any():
        return None
    ramp = np.clip((d[far] - near) / max(near, np.finfo(np.float64).tiny), 0.0, 1.0)
    return base, d, far, ramp[:, None]


def _grown(base, local_scale, lag, near, variogram, reference):
    """``base`` (..., T) at distances ``lag`` beyond ``near`` moved,
    geometrically, from itself at ``near`` to ``reference * local_scale *
    v(lag) / v(near)`` at twice ``near`` and beyond, v the square root of
    the semivariogram ``variogram`` (``base`` itself when ``reference`` is
    None). The lag is the distance to the data, not scaled by the hole's
    size: the terrain varies over it alike in a small hole and a large one."""
    beyond = None if reference is None else _beyond_near(base, lag, near)
    if beyond is None:
        return base
    base, d, far, ramp = beyond
    local = np.broadcast_to(np.asarray(local_scale, dtype=np.float64), d.shape)
    growth = _variogram_at(variogram, d[far]) / _variogram_at(variogram, near)
    target = reference * local[far][:, None] * growth
    grown = base.copy()
    grown[far] = base[far] ** (1.0 - ramp) * target**ramp
    return grown


def _held_out_growth(variogram, residuals, distance):
    """The variogram's std to the power with which the held-out far rows'
    RMS ``residuals`` (n, T) grow with it over their ``distance`` bins
    (weighted least squares of the logs), within [0, 1]: a fill from every
    side of a hole does better than the nearest point's value the
    variogram measures, and by how much depends on the terrain."""
    lags, std = variogram
    bins = _distance_bins(distance, 0.0)
    if len(bins) < 2:
        return variogram
    counts = np.array([rows.size for rows in bins], dtype=np.float64)
    log_v = np.log(_variogram_at(variogram, [distance[rows].mean() for rows in bins]))
    log_rms = 0.5 * np.log(
        np.maximum([np.mean(residuals[rows] ** 2, axis=0) for rows in bins], 1e-300)
    )
    power = _slopes(log_v, log_rms, counts)
    return lags, std ** np.clip(power, 0.0, 1.0)


def _slopes(x, y, weights):
    """The weighted least-squares slope of each column of ``y`` on that
    of ``x`` (both (n, T)), (T,); 1 where x does not vary or y is not
    finite."""
    slopes = np.ones(x.shape[1])
    for t in range(x.shape[1]):
        dx = x[:, t] - np.average(x[:, t], weights=weights)
        if np.sum(weights * dx**2) > 0 and np.all(np.isfinite(y[:, t])):
            dy = y[:, t] - np.average(y[:, t], weights=weights)
            slopes[t] = np.sum(weights * dx * dy) / np.sum(weights * dx**2)
    return slopes


def _variogram_at(variogram, distance):
    """The variogram's std at ``distance`` (...), (..., T): linear between
    its lags, constant beyond them."""
    lags, std = variogram
    d = np.asarray(distance, dtype=np.float64)
    values = np.stack([np.interp(d, lags, std[:, t]) for t in range(std.shape[1])], -1)
    return np.maximum(values, np.finfo(np.float64).tiny)


def variogram_rows(n_samples, seed):
    """The rows :func:`terrain_variogram` is estimated on: a seeded random
    ``VARIOGRAM_ROWS`` of ``n_samples`` (all of them when fewer), sorted."""
    if n_samples <= VARIOGRAM_ROWS:
        return np.arange(n_samples)
    rng = np.random.RandomState(seed)
    return np.sort(rng.choice(n_samples, VARIOGRAM_ROWS, replace=False))


def terrain_variogram(X, Y, sample_weight):
    """The square root of the empirical semivariogram of targets Y (n, T)
    over positions X (n, 2), rows of positive weight: ``(lags, std)``, the
    mean lag of each of ``VARIOGRAM_BINS`` log-spaced bins of at least
    ``MIN_VARIOGRAM_PAIRS`` pairs (n_lags,) and ``sqrt(mean((z_i - z_j)**2)
    / 2)`` there (n_lags, T), non-decreasing over the lags (an interpolant's
    error does not fall with the distance to the data) and at least a
    thousandth of its largest value; None with fewer than two such bins or
    a constant target."""
    kept = np.asarray(sample_weight) > 0
    X, Y = np.asarray(X, np.float64)[kept], np.asarray(Y, np.float64)[kept]
    if len(X) < 3:
        return None
    lag = pdist(X)
    positive = lag > 0
    if np.count_nonzero(positive) < 2 * MIN_VARIOGRAM_PAIRS:
        return None
    lag = lag[positive]
    edges = np.geomspace(lag.min(), lag.max() * (1 + 1e-12), VARIOGRAM_BINS + 1)
    bins = np.digitize(lag, edges) - 1
    counts = np.bincount(bins, minlength=VARIOGRAM_BINS)
    filled = np.flatnonzero(counts >= MIN_VARIOGRAM_PAIRS)
    if filled.size < 2:
        return None
    lags = (np.bincount(bins, lag, VARIOGRAM_BINS) / np.maximum(counts, 1))[filled]
    std = np.empty((filled.size, Y.shape[1]))
    for t in range(Y.shape[1]):
        half_squares = 0.5 * pdist(Y[:, t : t + 1], "sqeuclidean")[positive]
        semivariance = np.bincount(bins, half_squares, VARIOGRAM_BINS)[filled]
        std[:, t] = np.sqrt(semivariance / counts[filled])
    std = np.maximum.accumulate(std, axis=0)
    # At least a thousandth of its largest value: targets equal over the
    # shortest lags (quantised elevations, flat ground) must not make the
    # growth from there unbounded; constant targets have no growth.
    largest = std[-1]
    if not np.all(largest > 0):
        return None
    return lags, np.maximum(std, 1e-3 * largest)


def _block_quantiles(scores, far, block):
    """Each block's quantiles at ``BLOCK_LEVELS`` of its far rows' scores,
    (n_blocks, n_levels, T), for the blocks of ``MIN_BLOCK_ROWS`` far rows
    or more; None for fewer than 3 such blocks."""
    tables = [
        np.quantile(scores[rows], BLOCK_LEVELS, axis=0)
        for rows in _far_blocks(far, block)
    ]
    return np.stack(tables) if len(tables) >= 3 else None


def _far_blocks(far, block):
    """The rows (boolean masks) of each held-out block with ``MIN_BLOCK_ROWS``
    far rows or more, in the blocks' order; none when ``block`` is None."""
    if block is None:
        return []
    masks = (far & (block == label) for label in np.unique(block[far]))
    return [rows for rows in masks if np.count_nonzero(rows) >= MIN_BLOCK_ROWS]


def _ratio(knots, ratios, power, distance):
    """The variance ratio of the table ``knots``, ``ratios`` and its tail
    ``power`` at ``distance`` (any shape), (..., T)."""
    d = np.asarray(distance, dtype=np.float64)
    flat = d.ravel()
    out = np.empty((flat.size, ratios.shape[1]))
    last = knots[-1]
    beyond = flat > last
    for t in range(ratios.shape[1]):
        out[:, t] = np.interp(flat, knots, ratios[:, t])
        if beyond.any() and last > 0:
            out[beyond, t] = ratios[-1, t] * (flat[beyond] / last) ** power[t]
    return out.reshape(*d.shape, -1)


def near_distance(gap_distances):
    """The distance within which a point is "near" the data, as the gaps
    are: the ``NEAR_QUANTILE`` quantile of the gaps' distances (0 without
    gaps)."""
    if len(gap_distances) == 0:
        return 0.0
    return float(np.quantile(gap_distances, NEAR_QUANTILE))


def _distance_bins(distance, near):
    """Rows by distance: quantile bins of the rows near the data, then of the
    rest, each of ``ROWS_PER_BIN`` rows or more (at most ``MAX_BINS`` of
    each)."""
    order = np.argsort(distance, kind="stable")
    n_near = int(np.count_nonzero(distance <= near))
    bins = []
    for part in (order[:n_near], order[n_near:]):
        if part.size:
            n_bins = min(MAX_BINS, max(part.size // ROWS_PER_BIN, 1))
            bins += [rows for rows in np.array_split(part, n_bins) if rows.size]
    return bins


def _non_decreasing_by_class(ratios, counts, far):
    """Each column of ``ratios`` (n_bins, T) fitted non-decreasing over the
    near bins and over the far ones (``far``), apart: a hole filled by a
    smooth surface can be better, relative to the posterior std, than the
    gaps are (TiledRMR's fill: pooled with them, the DEM's gaps' mean std
    fell from 0.84 to 0.57 of their RMSE)."""
    out = np.empty_like(ratios)
    for part in (~far, far):
        if part.any():
            out[part] = np.column_stack(
                [
                    _non_decreasing(ratios[part, t], counts[part])
                    for t in range(ratios.shape[1])
                ]
            )
    return out


def _non_decreasing(values, weights):
    """The weighted least-squares non-decreasing fit (pool adjacent
    violators)."""
    blocks = []  # [mean, weight, count]
    for value, weight in zip(values, weights, strict=True):
        blocks.append([value, weight, 1])
        while len(blocks) > 1 and blocks[-2][0] > blocks[-1][0]:
            v2, w2, c2 = blocks.pop()
            v1, w1, c1 = blocks.pop()
            blocks.append([(v1 * w1 + v2 * w2) / (w1 + w2), w1 + w2, c1 + c2])
    return np.concatenate([[v] * c for v, _, c in blocks])


def _tail_power(knots, ratios):
    """The slope of log ratio over log distance on the far half of the
    knots (at least two, of positive distance), within [0, _MAX_POWER]."""
    positive = np.flatnonzero(knots > 0)
    tail = positive[len(positive) // 2 :]
    if tail.size < 2:
        return _DEFAULT_POWER
    slope = np.polyfit(np.log(knots[tail]), np.log(ratios[tail]), 1)[0]
    return float(np.clip(slope, 0.0, _MAX_POWER))


def _conformal_quantile(sorted_scores, n, coverage):
    """The ``ceil((n + 1) coverage)``-th smallest of ``n`` scores (the
    largest when that is beyond n), from their sorted order statistics
    ``sorted_scores`` (all n, or evenly spaced ones), (T,)."""
    rank = min(math.ceil((n + 1) * coverage), n)
    position = (rank - 1) * (len(sorted_scores) - 1) / max(n - 1, 1)
    return sorted_scores[int(round(position))]


def _order_statistics(scores):
    """The sorted scores (n, T), thinned to ``MAX_SCORES`` evenly spaced
    order statistics."""
    ordered = np.sort(scores, axis=0)
    if len(ordered) <= MAX_SCORES:
        return ordered
    return ordered[np.linspace(0, len(ordered) - 1, MAX_SCORES).round().astype(int)]
