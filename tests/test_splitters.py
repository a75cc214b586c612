"""Tests of the spatial block folds."""

import numpy as np
import pytest

from rmr_sklearn import BlockKFold, RMRegressorCV
from rmr_sklearn._choosing.splitters import fold_labels


@pytest.fixture
def points():
    return np.random.RandomState(0).uniform(0, 1000, size=(3000, 2))


def test_blocks_are_the_cells_of_a_grid(points):
    labels = BlockKFold(spacing=250.0).block_labels(points)
    cells = np.floor((points - points.min(axis=0)) / 250).astype(int)
    for label in np.unique(labels):
        assert len(np.unique(cells[labels == label], axis=0)) == 1
    assert np.unique(labels).size == 16
    by_shape = BlockKFold(shape=(4, 2)).block_labels(points)
    assert np.unique(by_shape).size == 8


def test_folds_partition_the_rows_by_whole_blocks(points):
    folds = BlockKFold(spacing=100.0, n_splits=5, random_state=0)
    splits = list(folds.split(points))
    assert len(splits) == folds.get_n_splits() == 5
    labels = folds.block_labels(points)
    assert fold_labels(splits, len(points)) is not None  # a partition
    for train, test in splits:
        assert not set(labels[train]) & set(labels[test])
    sizes = [len(test) for _, test in splits]
    assert max(sizes) - min(sizes) < 0.05 * len(points)  # balanced
    unbalanced = BlockKFold(spacing=100.0, balance=False, random_state=0)
    per_fold = [np.unique(labels[test]).size for _, test in unbalanced.split(points)]
    assert max(per_fold) - min(per_fold) <= 1


def test_shuffle_and_seed(points):
    tests = [
        [t.tolist() for _, t in BlockKFold(spacing=200.0, random_state=s).split(points)]
        for s in (0, 0, 1)
    ]
    assert tests[0] == tests[1] and tests[0] != tests[2]


@pytest.fixture
def survey():
    """An 8 x 8 grid of 100 m blocks, each of a different row count (on real
    surveys, with hundreds of rows a block, equal counts are rare)."""
    rng = np.random.RandomState(0)
    counts = 40 + 5 * rng.permutation(64)
    cells = [(i, j) for i in range(8) for j in range(8)]
    return np.concatenate(
        [
            100 * (np.add(cell, rng.uniform(0, 1, (count, 2))))
            for cell, count in zip(cells, counts, strict=True)
        ]
    )


def fold_of_rows(folds, X):
    return fold_labels(list(folds.split(X)), len(X))


def partition(labels):
    """The folds' rows, whatever the folds' order."""
    return frozenset(frozenset(np.flatnonzero(labels == f)) for f in np.unique(labels))


def test_balanced_folds_follow_the_shuffle_on_blocks_of_distinct_sizes(survey):
    # A strict largest-first deal orders the blocks by their sizes alone: with
    # distinct sizes every seed, and no shuffle, gave the same folds.
    sizes = np.bincount(BlockKFold(spacing=100.0).block_labels(survey))
    assert len(sizes) == len(np.unique(sizes)) == 64
    partitions = set()
    for seed in range(10):
        labels = fold_of_rows(BlockKFold(spacing=100.0, random_state=seed), survey)
        rows = np.bincount(labels)
        assert rows.max() - rows.min() <= 0.01 * len(survey)  # balanced
        partitions.add(partition(labels))
    assert len(partitions) == 10
    labels = fold_of_rows(BlockKFold(spacing=100.0, shuffle=False), survey)
    again = BlockKFold(spacing=100.0, shuffle=False, random_state=3)
    assert np.array_equal(labels, fold_of_rows(again, survey))  # deterministic
    assert partition(labels) not in partitions
    # Without the shuffle, runs of adjacent blocks in the grid's order (strips
    # along the first column), each within a block of a fifth of the rows.
    cells = np.floor((survey - survey.min(axis=0)) / 100.0)
    grid_order = np.lexsort((cells[:, 1], cells[:, 0]))
    assert np.all(np.diff(labels[grid_order]) >= 0)
    assert np.abs(np.bincount(labels) - len(survey) / 5).max() <= sizes.max() / 2


@pytest.mark.parametrize(
    "params, match",
    [
        ({}, "got neither: give spacing .* or shape"),
        ({"spacing": 1.0, "shape": 2}, "got both: .* not both"),
        ({"spacing": -1.0}, "spacing must be positive"),
        ({"shape": 2.5}, "shape must hold positive integers"),
        ({"spacing": 600.0, "n_splits": 5}, "4 blocks for n_splits=5"),
        ({"spacing": 100.0, "n_splits": 1}, "n_splits must be an integer >= 2"),
        ({"spacing": 300.0, "test_blocks": "interior"}, "4 interior blocks"),
        ({"spacing": 100.0, "test_blocks": "inner"}, "'all' or 'interior'"),
    ],
)
def test_bad_blocks_are_named(points, params, match):
    with pytest.raises(ValueError, match=match):
        list(BlockKFold(**params).split(points))


def test_rmregressorcv_takes_block_folds_in_one_pass(points):
    y = np.sin(points[:, 0] / 150) + np.cos(points[:, 1] / 90)
    search = RMRegressorCV(
        n_components=[50, 100],
        alphas=[1e-2, 1.0],
        weight_scales=[2.0, 4.0],
        cv=BlockKFold(spacing=200.0, random_state=0),
        random_state=0,
    ).fit(points, y)
    assert search.n_splits_ == 5 and search.best_score_ > -0.1


def test_interior_test_blocks_have_data_on_every_side(points):
    # A hole in the data: its blocks, and those around it, are not interior.
    X = points[np.any(np.abs(points - 500) > 150, axis=1)]
    folds = BlockKFold(spacing=100.0, random_state=0, test_blocks="interior")
    splits = list(folds.split(X))
    cells = np.floor((X - X.min(axis=0)) / 100).astype(int)
    occupied = {tuple(c) for c in cells}
    tested = np.concatenate([test for _, test in splits])
    for row in tested:
        cx, cy = cells[row]
        neighbours = [(cx + i, cy + j) for i in (-1, 0, 1) for j in (-1, 0, 1)]
        assert all(cell in occupied for cell in neighbours)
    # Edge blocks and the blocks beside the hole are never tested, so they
    # train every fold; the tests still partition what is tested.
    never = np.setdiff1d(np.arange(len(X)), tested)
    assert never.size and np.all(
        np.isin(cells[never], [0, 9]).any(axis=1)
        | (np.abs(X[never] - 500) < 300).all(axis=1)
    )
    labels = fold_labels(splits, len(X))
    assert labels is not None and np.all(labels[never] == folds.get_n_splits())
    # In 1-d too.
    line = np.linspace(0, 10, 101)[:, None]
    tested_1d = [
        t for _, t in BlockKFold(1.0, n_splits=2, test_blocks="interior").split(line)
    ]
    assert line[np.concatenate(tested_1d)].min() >= 1.0


def test_dask_coordinates_are_labelled_chunk_by_chunk(points, monkeypatch):
    # Bug 13: the splitter called check_array on a dask X, which pulled the
    # whole array onto the client. Block labels must come from the chunks.
    da = pytest.importorskip("dask.array")
    y = np.sin(points[:, 0] / 150) + np.cos(points[:, 1] / 90)
    folds = BlockKFold(spacing=200.0, random_state=0)
    expected_splits = list(folds.split(points))
    expected = RMRegressorCV(
        n_components=[50],
        alphas=[1e-2],
        weight_scales=[2.0, 4.0],
        cv=folds,
        random_state=0,
    ).fit(points, y)

    def whole_array_refused(self, *args, **kwargs):
        raise AssertionError("the whole dask array was converted to numpy")

    monkeypatch.setattr(da.Array, "__array__", whole_array_refused)
    X = da.from_array(points, chunks=(700, 2))
    np.testing.assert_array_equal(folds.block_labels(X), folds.block_labels(points))
    for (train, test), (train_np, test_np) in zip(
        folds.split(X), expected_splits, strict=True
    ):
        np.testing.assert_array_equal(test, test_np)
        np.testing.assert_array_equal(train, train_np)
    search = RMRegressorCV(
        n_components=[50],
        alphas=[1e-2],
        weight_scales=[2.0, 4.0],
        cv=folds,
        random_state=0,
    ).fit(X, da.from_array(y, chunks=700))
    assert search.best_params_ == expected.best_params_
    np.testing.assert_allclose(search.coef_, expected.coef_, rtol=1e-8, atol=1e-10)
