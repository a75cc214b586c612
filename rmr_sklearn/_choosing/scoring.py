"""Grid scoring from sufficient statistics: scores of fitted models on rows
known only by their statistics, and the scores of a whole (n_components,
alpha) grid per split.

A validation fold is scored without its features (DESIGN.md section 3): the
squared error of a linear model on the rows summed in ``stats`` is a
quadratic form of those statistics.
"""

import itertools
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from scipy.stats import rankdata

from rmr_sklearn._parallel import single_threaded_blas
from rmr_sklearn._solve import residual_sum_of_squares, ridge_path

__all__ = [
    "SCORERS",
    "best_candidate",
    "gap_rmse",
    "grid_positions",
    "per_candidate",
    "score_splits",
    "search_results",
]


def _neg_mean_squared_error(sse, stats):
    return -np.mean(sse / stats.sum_w, axis=-1)


def _neg_root_mean_squared_error(sse, stats):
    return -np.mean(np.sqrt(sse / stats.sum_w), axis=-1)


def _r2(sse, stats):
    total = np.maximum(stats.yy - stats.sum_y**2 / stats.sum_w, 0.0)
    # As sklearn.metrics.r2_score(force_finite=True) for a constant target.
    r2 = np.where(sse == 0.0, 1.0, 0.0)
    np.subtract(1.0, sse / np.where(total > 0, total, 1.0), out=r2, where=total > 0)
    return np.mean(r2, axis=-1)


# Scores computed from the statistics of the scored rows: each takes the
# per-target weighted SSE of one or many models, shape (..., T), and those
# statistics, and averages over targets as scikit-learn's metrics do
# (multioutput="uniform_average").
SCORERS = {
    "neg_mean_squared_error": _neg_mean_squared_error,
    "neg_root_mean_squared_error": _neg_root_mean_squared_error,
    "r2": _r2,
}


def _score_split(k, train, test, grid, scoring, fit_intercept, return_train):
    """Scores of every (penalty weights, n_components, alpha) of ``grid`` on
    one split, each of shape (n_weights, n_m, n_alpha); and the split's
    singular ``(m, alpha)`` systems."""
    for name, stats in (("training", train), ("test", test)):
        if not stats.sum_w > 0:
            raise ValueError(
                f"The {name} rows of split {k} have zero total sample weight, so "
                "its scores are undefined; use other splits or weights."
            )
    n_components, alphas, penalty_weights = grid
    singular = []
    position_m = {m: i for i, m in enumerate(n_components)}
    position_alpha = {alpha: i for i, alpha in enumerate(alphas)}
    shape = (len(penalty_weights), len(n_components), len(alphas), train.n_targets)
    coefs = np.zeros((max(n_components), *shape))
    intercepts = np.zeros(shape)
    for i_weights, weights in enumerate(penalty_weights):
        path = ridge_path(
            train,
            alphas,
            n_components,
            fit_intercept=fit_intercept,
            singular=singular,
            penalty_weights=weights,
        )
        # Every candidate of the split, zero-padded to the largest m, is
        # scored at once: one matrix product with the fold's Gram.
        for m, alpha, coef, intercept in path:
            at = i_weights, position_m[m], position_alpha[alpha]
            coefs[(slice(m), *at)] = coef
            intercepts[at] = intercept
    score = SCORERS[scoring]
    test_score = score(residual_sum_of_squares(test, coefs, intercepts), test)
    train_score = None
    if return_train:
        train_score = score(residual_sum_of_squares(train, coefs, intercepts), train)
    return test_score, train_score, singular


def score_splits(split_stats, grid, *, scoring, fit_intercept, return_train, n_threads):
    """Score a grid of ridge models on every split from the splits' statistics.

    The many small factorisations are faster with one BLAS thread each
    (threaded BLAS spends more time waking its threads than computing at these
    sizes, badly so on a loaded machine), so splits are spread over
    ``n_threads`` threads instead, at most ``n_threads`` splits in memory at
    once.

    Parameters
    ----------
    split_stats : iterable of (SufficientStats, SufficientStats)
        Training and test statistics of each split, produced lazily.
    grid : (list of int, list of float, list of ndarray or None)
        Sorted distinct n_components, distinct alphas, and the penalty
        weights to solve with (``[None]`` for a scalar penalty).
    scoring : str
        Key of :data:`SCORERS`.
    fit_intercept, return_train : bool
    n_threads : int

    Returns
    -------
    test_scores : ndarray of shape (n_splits, n_weights, n_m, n_alpha)
    train_scores : ndarray of the same shape, or None
    singular : list of (m, alpha)
        The systems solved by the minimum-norm fallback.
    """
    splits = enumerate(split_stats)
    results = []
    with single_threaded_blas(), ThreadPoolExecutor(max(1, n_threads)) as pool:
        while batch := list(itertools.islice(splits, max(1, n_threads))):
            futures = [
                pool.submit(
                    _score_split,
                    k,
                    train,
                    test,
                    grid,
                    scoring,
                    fit_intercept,
                    return_train,
                )
                for k, (train, test) in batch
            ]
            del batch
            results += [future.result() for future in futures]
    test_scores, train_scores, singular = zip(*results, strict=True)
    return (
        np.stack(test_scores),
        np.stack(train_scores) if return_train else None,
        [system for systems in singular for system in systems],
    )


def grid_positions(grid):
    """The candidates of ``grid`` in ParameterGrid order: each one's
    parameters and its position ``(i_scale, i_penalty, i_m, i_alpha)`` in the
    score arrays of the distinct values (n_components sorted; alphas and
    block penalties in first-seen order; ``i_penalty`` 0 without a
    ``"block_penalty"`` key)."""
    names = sorted(grid)  # ParameterGrid order: keys sorted, last fastest
    position = {
        "n_components": {m: i for i, m in enumerate(sorted(set(grid["n_components"])))},
        "alpha": {a: i for i, a in enumerate(dict.fromkeys(grid["alpha"]))},
        "block_penalty": {
            b: i for i, b in enumerate(dict.fromkeys(grid.get("block_penalty", [])))
        },
    }
    for candidate in itertools.product(*(enumerate(grid[name]) for name in names)):
        params = {
            name: value for name, (_, value) in zip(names, candidate, strict=True)
        }
        yield (
            params,
            (
                candidate[names.index("weight_scale")][0],
                position["block_penalty"].get(params.get("block_penalty"), 0),
                position["n_components"][params["n_components"]],
                position["alpha"][params["alpha"]],
            ),
        )


def per_candidate(positions, scores):
    """Scores of the distinct values, ``scores[k, scale, penalty, m, alpha]``,
    laid out per split and candidate: shape (n_splits, n_candidates), the
    candidates at ``positions`` (from :func:`grid_positions`)."""
    return np.stack([scores[(slice(None), *at)] for at in positions], axis=1)


def gap_rmse(grid, gap_scores):
    """Each candidate's root mean squared error over the gap folds, in
    ParameterGrid order, from their ``neg_mean_squared_error`` scores laid out
    as :func:`grid_positions` says."""
    positions = [at for _, at in grid_positions(grid)]
    return np.sqrt(-per_candidate(positions, gap_scores).mean(axis=0))


def best_candidate(mean_test_score, gap_rmse=None, gap_tolerance=None):
    """Index of the chosen candidate.

    The highest mean test score, the first in ParameterGrid order among ties
    (non-finite means rank last), as GridSearchCV chooses; with a
    ``gap_tolerance``, only among the candidates whose RMSE at the gaps,
    ``gap_rmse``, is within a factor ``1 + gap_tolerance`` of the smallest.
    """
    mean = np.where(np.isfinite(mean_test_score), mean_test_score, -np.inf)
    if gap_tolerance is not None:
        gap_rmse = np.where(np.isfinite(gap_rmse), gap_rmse, np.inf)
        eligible = gap_rmse <= (1.0 + gap_tolerance) * gap_rmse.min()
        mean = np.where(eligible, mean, -np.inf)
    return int(np.argmax(mean))


def search_results(grid, test_scores, train_scores):
    """``cv_results_`` in ParameterGrid order, as GridSearchCV lays it out.

    Parameters
    ----------
    grid : dict
        ``{"alpha": [...], "n_components": [...], "weight_scale": [...]}``
        (and ``"block_penalty"`` for multi-scale mappings), each in the order
        the user gave (duplicates allowed).
    test_scores, train_scores : ndarray of shape \
            (n_splits, n_weight_scales, n_penalties, n_distinct_m, \
            n_distinct_alpha)
        Scores of the distinct values, as :func:`grid_positions` lays them
        out; ``train_scores`` may be None.
    """
    params, positions = zip(*grid_positions(grid), strict=True)
    results = {"params": list(params)}
    for name in sorted(grid):
        values = [p[name] for p in params]
        if isinstance(values[0], tuple):
            # Block structures and per-block values, one object per candidate.
            column = np.empty(len(values), dtype=object)
            column[:] = values
        else:
            column = np.array(values)
        results[f"param_{name}"] = np.ma.MaskedArray(column, mask=False)

    for kind, scores in (("test", test_scores), ("train", train_scores)):
        if scores is None:
            continue
        per_split = per_candidate(positions, scores)
        for k, split_scores in enumerate(per_split):
            results[f"split{k}_{kind}_score"] = split_scores
        mean = per_split.mean(axis=0)
        results[f"mean_{kind}_score"] = mean
        results[f"std_{kind}_score"] = per_split.std(axis=0)
        if kind == "test":
            # As GridSearchCV: non-finite means rank last.
            finite = np.where(np.isfinite(mean), mean, -np.inf)
            results["rank_test_score"] = rankdata(-finite, method="min").astype(
                np.int32
            )
    return results
