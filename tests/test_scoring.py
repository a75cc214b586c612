"""Tests of model selection from statistics: fold scoring, partitions, grids."""

import numpy as np
import pytest
from sklearn.metrics import mean_squared_error, r2_score
from sklearn.model_selection import KFold, LeaveOneGroupOut, ShuffleSplit

from rmr_sklearn._choosing.scoring import SCORERS, score_splits
from rmr_sklearn._choosing.splitters import fold_labels
from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of
from rmr_sklearn._solve import residual_sum_of_squares, solve_ridge
from rmr_sklearn._stats import accumulate_group_stats, accumulate_stats


@pytest.fixture
def problem():
    rng = np.random.RandomState(0)
    X = rng.uniform(-1, 1, size=(200, 2))
    Y = np.column_stack([np.sin(3 * X[:, 0]) + X[:, 1], X[:, 0] * X[:, 1]]) + 50.0
    mapping = RandomMappingFeatures(30, weight_scale=2.0, random_state=0).fit(X)
    return X, Y, feature_map_of(mapping), rng.uniform(0, 2, size=200)


def _stats(X, Y, featurize, weights, **offsets):
    offsets.setdefault("y_offset", Y.mean(axis=0))
    offsets.setdefault("s_offset", featurize(X[:1])[0])
    return accumulate_stats(X, Y, featurize, sample_weight=weights, **offsets)


@pytest.mark.parametrize("scoring", sorted(SCORERS))
def test_scorers_equal_sklearn_metrics(problem, scoring):
    X, Y, featurize, _ = problem
    stats = _stats(X, Y, featurize, None)
    coef, intercept = solve_ridge(stats, 1.0)
    prediction = featurize(X) @ coef + intercept
    score = SCORERS[scoring](residual_sum_of_squares(stats, coef, intercept), stats)
    expected = {
        "neg_mean_squared_error": -mean_squared_error(Y, prediction),
        "neg_root_mean_squared_error": -np.mean(
            np.sqrt(((Y - prediction) ** 2).mean(axis=0))
        ),
        "r2": r2_score(Y, prediction),
    }[scoring]
    assert score == pytest.approx(expected, rel=1e-9)


def test_fold_labels_recognise_partitions():
    X = np.zeros((30, 1))
    groups = np.arange(30) % 4
    for cv in (KFold(5), KFold(3, shuffle=True, random_state=0), LeaveOneGroupOut()):
        splits = list(
            cv.split(X, groups=groups if cv.__class__ is LeaveOneGroupOut else None)
        )
        labels = fold_labels(splits, 30)
        for k, (_, test) in enumerate(splits):
            assert set(np.flatnonzero(labels == k)) == set(test)
    assert (
        fold_labels(list(ShuffleSplit(3, test_size=0.5, random_state=0).split(X)), 30)
        is None
    )
    # Rows in no test set are in every training set: a partition too.
    rows = np.arange(30)
    partial = [(rows[10:], rows[:10]), (np.r_[rows[:10], rows[20:]], rows[10:20])]
    assert (fold_labels(partial, 30)[20:] == 2).all()


def test_score_splits_equal_fold_by_fold_solves(problem):
    X, Y, featurize, weights = problem
    labels = np.arange(200) % 3
    offsets = {"y_offset": Y.mean(axis=0), "s_offset": featurize(X[:1])[0]}
    folds = accumulate_group_stats(
        X, Y, featurize, labels, 3, sample_weight=weights, **offsets
    )
    total = folds[0] + folds[1] + folds[2]
    # A scalar penalty, and per-feature weights (a block penalty).
    weighted = np.repeat([1.0, 50.0], [10, 20])
    grid = ([5, 30], [1e-3, 1.0], [None, weighted])
    scores, train_scores, singular = score_splits(
        ((total - fold, fold) for fold in folds),
        grid,
        scoring="r2",
        fit_intercept=True,
        return_train=True,
        n_threads=2,
    )
    assert scores.shape == train_scores.shape == (3, 2, 2, 2) and not singular
    for k in range(3):
        train, test = labels != k, labels == k
        stats = _stats(X[train], Y[train], featurize, weights[train], **offsets)
        for p, penalty_weights in enumerate(grid[2]):
            for i, m in enumerate(grid[0]):
                for j, alpha in enumerate(grid[1]):
                    coef, intercept = solve_ridge(
                        stats.leading(m),
                        alpha,
                        penalty_weights=(
                            None if penalty_weights is None else penalty_weights[:m]
                        ),
                    )
                    prediction = featurize(X[test])[:, :m] @ coef + intercept
                    expected = r2_score(
                        Y[test], prediction, sample_weight=weights[test]
                    )
                    assert scores[k, p, i, j] == pytest.approx(expected, rel=1e-8)
