"""The weight scale: ``weight_scale="auto"``, a rule and a search.

The rule (:func:`rule_scale`) gives a scale from the data's size alone; the
search (:func:`search_scale`) moves from it on a grid sqrt(2) apart, each
scale scored by the penalty criterion of :mod:`~rmr_sklearn._choosing.penalty`
on the data's own rows. On large data it scores a smaller problem of the same
kind (:func:`plan_search`): fewer features, or a share of the rows with that
share of the features, and scales its choice up to the fit's size. A walk
stops on a plateau; where its best model misses detail the data resolve (it
predicts held-out rows worse than their nearest row does,
:func:`neighbour_score`), the search looks on past it.

Uniform weights have a ceiling (:func:`scale_ceiling`): above about
0.85 M**(1/d) on inputs spread over their standardised range, M frequencies
drawn in ``[-s, s]**d`` leave gaps wider than the data's extent resolves, and
the model cannot fit even its training rows (measured on DEM windows and a
3-d function: test RMSE x5-x10 past 0.9 M**(1/d)). The criterion then picks
a huge penalty and the model is flat; a search that starts or walks there
returns nonsense (a DEM window chose 62.6 with alpha 6e5: 139 m RMSE
against 7.8 m at 22), so the search never scores a scale above the ceiling
of the problem it scores.
"""

from dataclasses import dataclass

import numpy as np
from sklearn.neighbors import NearestNeighbors

from rmr_sklearn._choosing.costs import (
    EIGH_COST,
    SINE_COST,
    fit_cost,
    loo_cost,
    walk_cost,
)
from rmr_sklearn._parallel import map_in_threads

__all__ = [
    "SearchPlan",
    "neighbour_score",
    "plan_search",
    "rule_scale",
    "scale_ceiling",
    "search_scale",
]

# Scale search: candidates sqrt(2) apart, and a candidate must lower the score
# by this much (relative) to count as better, so that flat curves stop early
# (1%: far below a leave-one-out score's noise, about 6% on 500 rows; 0.5%
# walked on to 8 scales of a smooth 2-d sine for a 0.75% lower score).
_SCALE_STEP = np.sqrt(2.0)
_MAX_STEPS = 24
_IMPROVEMENT = 1e-2
# Above a plateau the search looks this many steps on (a factor 2.8), at
# most _FAR_LOOKS times in a row without finding a better scale (a plateau of
# up to a factor 8), while the model misses detail (see search_scale).
_FAR_STEPS = 3
_FAR_LOOKS = 2

# The starting point of the scale search, s = c * n**(2a / max(d, 2)) * 2 / d,
# capped at cap * M**(1/d). In d = 2 it is c * n**a, fitted to the best scales
# of the suite (9 data sets, and planet, the DEM and a synthetic terrain at 5
# subsample sizes and 4 values of M), where the best scale grows as sqrt(M)
# (the cap). In other dimensions the detail n rows resolve grows as n**(1/d)
# and the frequencies' norm as s * sqrt(d): the best leave-one-out scale of 16
# data sets in d = 3..10 (friedman1-3, sums of sines, an additive function,
# 300 and 1,000 rows, M = 1000) was within a factor 4 of the uniform rule
# (median 1.2), where the d**-4 rule before it started 8 to 30 times too low
# in d >= 8; in d = 1 (4 functions, 100-1,000 rows) sqrt(n) growth fitted,
# n growth started 10-200 times too high. The search moves from there.
_SCALE_RULES = {
    "uniform": (0.354, 0.5, 0.7),
    "normal": (0.0744, 2.0 / 3.0, 0.5),
    "student_t": (0.0744, 2.0 / 3.0, 0.5),
}

# The ceiling of uniform weights, c * M**(1/d) on inputs whose standardised
# range is that of a uniform column (2 sqrt(3)); a wider range lowers it.
_CEILING = 0.85
_UNIFORM_RANGE = 2.0 * np.sqrt(3.0)


def rule_scale(n_samples, n_features, n_components, distribution):
    """A weight scale from the data's size alone (standardised inputs)."""
    c, a, cap = _SCALE_RULES[distribution]
    d = max(1, n_features)
    growth = max(n_samples, 1) ** (2.0 * a / max(d, 2))
    return float(min(c * growth * 2.0 / d, cap * n_components ** (1.0 / d)))


def scale_ceiling(n_components, distribution, standardised_range):
    """The largest weight scale worth scoring for ``n_components`` features
    (see the module docstring), None for weights without one (normal,
    Student's t: their frequencies thin out gradually).

    Parameters
    ----------
    n_components : int
    distribution : str
    standardised_range : ndarray of shape (n_features,)
        Each input column's range over its standard deviation.
    """
    if distribution != "uniform":
        return None
    spread = np.asarray(standardised_range, dtype=np.float64)
    spread = np.where(spread > 0, spread, _UNIFORM_RANGE)
    d = spread.size
    typical = float(np.exp(np.mean(np.log(spread))))
    return _CEILING * n_components ** (1.0 / d) * _UNIFORM_RANGE / typical


def search_scale(score, start, ceiling=None, n_threads=1, missing_detail=None):
    """The weight scale, on a grid sqrt(2) apart through ``start``, that
    minimises ``score(scale, neighbour)``: ``start`` and its neighbours, then
    steps in the direction that improves until one does not, never above
    ``ceiling`` (see :func:`scale_ceiling`). When the ceiling bars the
    step up from the best scale, the half step below the ceiling is scored
    too: the best scale of uniform weights is often just under it (0.75 to
    0.8 M**(1/d) on the DEM's tiles, where the grid through the rule's
    0.7 M**(1/d) has no point).

    ``neighbour`` is the scale scored before whose value lies nearest
    (None for the first), so that ``score`` may start from what it found
    there (a penalty). With ``n_threads`` > 1 the scales the walk may need
    next are scored together on that many threads (``score`` must be
    thread-safe; the scales of one batch do not see each other); the walk
    and its result are those of one thread, a few scales more are scored.

    A walk stops on a plateau, and a signal whose finer detail only a
    higher scale's features reach has one below that scale: a 1-d series
    of two sines, the second 3 to 7.3 times the frequency of the first, lost
    the second (test RMSE 9.8 to 23.5 times the best fixed scale's,
    ``benchmarks/bench_series.py``), the scores flat over the steps
    between. So while ``missing_detail(score)`` says the best scale's model
    misses detail the data resolve, the scale ``_FAR_STEPS`` steps above
    the last one looked at is scored too (up to ``_FAR_LOOKS`` in a row,
    and the ceiling), and the walk goes on from the first that is better.

    Returns
    -------
    scale : float
    tried : dict
        Every scale scored, with its score.
    """
    tried = {}

    def scale_at(k):
        return float(start * _SCALE_STEP**k)

    def allowed(k):
        return ceiling is None or scale_at(k) <= ceiling * (1 + 1e-9)

    def neighbour(scale):
        if not tried:
            return None
        return min(tried, key=lambda known: abs(np.log(known / scale)))

    def at(k, *ahead):
        """The score at step k; when it is not known, the steps ``ahead``
        (those the walk takes next if it goes on) are scored with it."""
        if not allowed(k):
            return np.inf
        if scale_at(k) not in tried:
            batch = [scale_at(j) for j in (k, *ahead) if allowed(j)][:n_threads]
            batch = [(scale, neighbour(scale)) for scale in batch if scale not in tried]
            values = map_in_threads(lambda pair: score(*pair), batch, len(batch))
            tried.update(zip((scale for scale, _ in batch), values, strict=True))
        return tried[scale_at(k)]

    def better(k, than):
        return at(k) < at(than) * (1 - _IMPROVEMENT) or (
            at(k) < at(than) and not np.isfinite(at(than))
        )

    def walk(origin):
        best_k = origin
        for direction in (1, -1):
            k = origin
            while abs(k) < _MAX_STEPS:
                k += direction
                at(k, *[k + step * direction for step in range(1, n_threads)])
                if better(k, best_k):
                    best_k = k
                else:
                    break
            if best_k != origin:
                break
        return best_k

    at(0, 1, -1)
    best_k = walk(0)
    far, looks = best_k + _FAR_STEPS, 0
    while (
        missing_detail is not None
        and looks < _FAR_LOOKS
        and far < _MAX_STEPS
        and allowed(far)
        and missing_detail(at(best_k))
    ):
        if better(far, best_k):
            best_k, looks = walk(far), 0
            far = best_k
        else:
            looks += 1
        far += _FAR_STEPS
    if not np.isfinite(at(best_k + 1)) and np.isfinite(at(best_k + 0.5)):
        if at(best_k + 0.5) < at(best_k) * (1 - _IMPROVEMENT):
            best_k += 0.5
    return float(start * _SCALE_STEP**best_k), tried


# Rows whose nearest neighbour predicts them in neighbour_score, at most.
_NEIGHBOUR_ROWS = 500


def neighbour_score(X, Y, sample_weight, seed=0):
    """The score of predicting each row by its nearest other row, on the
    scale of the search's scores (held-out squared error over the targets'
    weighted variance, mean over targets), from at most
    ``_NEIGHBOUR_ROWS`` seeded rows of positive weight: a model that
    predicts held-out rows worse than that misses detail the data resolve
    (see :func:`search_scale`).

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features)
        Coordinates, standardised as the mapping standardises them.
    Y : ndarray of shape (n_samples, n_targets)
    sample_weight : ndarray of shape (n_samples,)
    seed : int, default=0
    """
    keep = sample_weight > 0
    X, Y, sample_weight = X[keep], Y[keep], sample_weight[keep]
    if len(X) < 2:
        return np.inf
    rows = np.arange(len(X))
    if len(rows) > _NEIGHBOUR_ROWS:
        rng = np.random.RandomState(seed)
        rows = np.sort(rng.choice(len(X), _NEIGHBOUR_ROWS, replace=False))
    nearest = NearestNeighbors(n_neighbors=2).fit(X).kneighbors(X[rows])[1]
    # A row's own index comes second where a copy of it is as near.
    other = np.where(nearest[:, 0] == rows, nearest[:, 1], nearest[:, 0])
    errors = np.average((Y[rows] - Y[other]) ** 2, axis=0, weights=sample_weight[rows])
    centred = Y - np.average(Y, axis=0, weights=sample_weight)
    totals = np.average(centred**2, axis=0, weights=sample_weight)
    return float(np.mean(errors / np.where(totals > 0, totals, 1.0)))


# Scales a search typically scores, and the share of the fit it may cost.
_TYPICAL_CANDIDATES = 5
_SEARCH_BUDGET = 0.75
_MIN_SEARCH_FEATURES = 128
# Features are halved alone only down to this many (250 features of 500 rows
# chose scales that lost up to 0.02 R²: friedman1, 5-d sines).
_MIN_ALONE_FEATURES = 500
# Fewer rows make cross-validation scores too noisy to rank scales by.
_MIN_SEARCH_ROWS = 500
# Rows and features shrink together by this factor where a halving would
# go below the floor of rows.
_SHRINK_STEP = 2.0**0.25


def search_cost(n_samples, n_components, cv_max_rows, pass_speedup=1.0):
    """The cost of a typical search (five scales) on ``n_samples`` rows of
    ``n_components`` features: leave-one-out on materialised features (at
    most ``cv_max_rows`` rows; the first scale by an eigendecomposition, the
    others by a walk from a neighbour's penalty), else a statistics pass and
    GCV per scale."""
    if n_samples <= cv_max_rows:
        sines = n_samples * n_components * SINE_COST
        first = loo_cost(n_samples, n_components)
        others = walk_cost(n_samples, n_components)
        return _TYPICAL_CANDIDATES * sines + first + (_TYPICAL_CANDIDATES - 1) * others
    return _TYPICAL_CANDIDATES * (
        n_samples * n_components * (n_components + SINE_COST) / pass_speedup
        + EIGH_COST * n_components**3
    )


@dataclass(frozen=True)
class SearchPlan:
    """The problem a weight-scale search scores: ``n_samples`` rows (a random
    subset when fewer than the data's) with ``n_components`` features, from
    scale ``start`` and never above ``ceiling``; its best scale times
    ``rescale`` is the fit's."""

    n_samples: int
    n_components: int
    start: float
    ceiling: float | None
    rescale: float

    def is_whole(self, n_samples, n_components):
        """Whether the plan scores the fit's own problem."""
        return (self.n_samples, self.n_components) == (n_samples, n_components)


def plan_search(
    n_samples,
    n_components,
    n_features,
    distribution,
    *,
    total_weight,
    standardised_range,
    cv_max_rows,
    pass_speedup=1.0,
    fits_served=1.0,
):
    """The :class:`SearchPlan` whose typical search costs at most 0.75 of
    the fits it serves: ``fits_served`` fits of this size (one, or the tiles
    that share a scale) of a pass, ``pass_speedup`` times faster than a
    direct one on its backend, and the solve.

    The features go first, down to the rows' number: with fewer rows than
    features the best scale follows the rows (the rule's sqrt(n) branch), so
    it is searched at the fit's scale. Then rows and features halve together,
    keeping at least 500 rows (data of fewer than 1,000 rows with as many
    features go down to 500) and 128 features; then, with as many features
    as rows, both shrink in quarter octaves down to 500 rows, else the
    features alone down to 500. The cost of a scale's score counts a walk
    from its neighbour's penalty (see :func:`search_cost`). The best
    scale found is
    scaled up by ``(min(n, M) / min(n', M'))**(1/max(d, 2))``: the finest
    detail a model resolves grows as min(n, M)**(1/d) in d >= 2 dimensions
    (measured: x sqrt(2) per doubling of M in 2-d terrain); in 1-d, as the
    rule's start, as sqrt (a random walk's best scale grew 2.8 times from
    1,000 to 5,000 rows, that of a sine, two sines and a chirp not at all;
    ``benchmarks/bench_series.py``, where the 1-d power overshot to 2.3
    times the best RMSE).
    """
    fit = fit_cost(n_samples, n_components, pass_speedup)
    budget = _SEARCH_BUDGET * fits_served * fit

    def affordable(rows, features):
        return search_cost(rows, features, cv_max_rows, pass_speedup) <= budget

    rows, features = n_samples, n_components
    floor = max(_MIN_SEARCH_FEATURES, min(rows, n_components))
    while not affordable(rows, features) and features > floor:
        features = max(floor, features // 2)
    while (
        not affordable(rows, features)
        and features // 2 >= _MIN_SEARCH_FEATURES
        and (
            rows // 2 >= _MIN_SEARCH_ROWS
            # Data of fewer than 1,000 rows, with as many features, go down to
            # the floor of rows (999 rows: 500, as 1,000 do, not 999). Not
            # with fewer features (the scale chosen on 500 rows of 250 lost up
            # to 0.01 R²: friedman3, 5-d sines).
            or (rows == n_samples > _MIN_SEARCH_ROWS and features >= rows)
        )
    ):
        fewer = max(_MIN_SEARCH_ROWS, rows // 2)
        rows, features = fewer, max(_MIN_SEARCH_FEATURES, features * fewer // rows)
    # After a halving, with as many features as rows, both shrink further in
    # smaller steps: fewer features alone would score a problem of more rows
    # than features, whose best scale is not the fit's. A DEM sample of 1,999
    # rows searched on 999 of 500 features chose 0.71 M**(1/2) at M = 2000,
    # where rows and features are as many, and uniform weights fall off a
    # cliff past 0.65 M**(1/2) (test R² 0.53 against 0.88 at 0.5). Not to the
    # floor at once: 1,999 rows of friedman3 searched on 500 lost 0.02 R².
    while not affordable(rows, features) and features >= rows > _MIN_SEARCH_ROWS:
        fewer = max(_MIN_SEARCH_ROWS, int(rows / _SHRINK_STEP))
        rows, features = fewer, max(_MIN_SEARCH_FEATURES, features * fewer // rows)
    # Then the features alone, to no fewer than 500: the eigendecomposition
    # of 999 rows is of 500 x 500 in the primal (friedman2 and 3 at 2,000
    # rows chose the scales of their 999 x 999 searches).
    while not affordable(rows, features) and features > _MIN_ALONE_FEATURES:
        features = max(_MIN_ALONE_FEATURES, features // 2)
    share = rows / n_samples
    d = max(1, n_features)
    growth = 1.0 / max(d, 2)
    rescale = (min(n_samples, n_components) / min(rows, features)) ** growth
    ceiling = scale_ceiling(features, distribution, standardised_range)
    start = rule_scale(share * total_weight, d, features, distribution)
    if ceiling is not None:
        start = min(start, ceiling)
    return SearchPlan(rows, features, start, ceiling, rescale)
