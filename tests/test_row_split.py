"""Tests of the content split: row hashes and the subsets they give."""

import numpy as np
from numpy.testing import assert_array_equal

from rmr_sklearn._row_split import distinct_ranks, row_hashes, subset_labels


def _rows(n_samples=500, seed=0):
    rng = np.random.RandomState(seed)
    return rng.normal(size=(n_samples, 3)), rng.normal(size=(n_samples, 2))


def test_hashes_are_of_the_values():
    X, Y = _rows()
    hashes = row_hashes(X, Y, seed=7)
    assert hashes.dtype == np.uint64
    assert len(np.unique(hashes)) == len(X)
    assert_array_equal(row_hashes(X[::-1], Y[::-1], seed=7), hashes[::-1])
    # Every column counts, targets included; the seed changes every hash.
    for columns in (X, Y):
        for j in range(columns.shape[1]):
            original = columns[0, j]
            columns[0, j] = np.nextafter(original, np.inf)
            assert row_hashes(X, Y, seed=7)[0] != hashes[0]
            columns[0, j] = original
    assert not np.any(row_hashes(X, Y, seed=8) == hashes)


def test_negative_zero_and_float32_hash_as_their_values():
    X, Y = _rows(4)
    X[:, 0] = [0.0, -0.0, 1.5, -1.5]
    hashes = row_hashes(X[:, :1], Y[:, :0], seed=0)
    assert hashes[0] == hashes[1]
    X32 = X.astype(np.float32)
    assert_array_equal(
        row_hashes(X32, Y, seed=3), row_hashes(X32.astype(np.float64), Y, seed=3)
    )


def test_labels_cut_distinct_rows_into_near_equal_blocks():
    X, Y = _rows(103)
    weight = np.ones(103)
    weight[:13] = 0.0
    copies = np.r_[np.arange(103), np.arange(20, 40)]
    hashes = row_hashes(X[copies], Y[copies], seed=1)
    ranks, n_distinct = distinct_ranks(hashes, weight[copies] > 0)
    assert n_distinct == 90
    assert_array_equal(ranks[103:], ranks[20:40])
    labels = subset_labels(ranks, n_distinct, 9)
    assert labels.dtype == np.uint8
    assert set(np.bincount(labels[13:103], minlength=9)) == {10}
    assert labels[:13].max() < 9
    # Without the rows of zero weight, the others keep their subsets.
    kept = subset_labels(*distinct_ranks(hashes[13:103], weight[13:] > 0), 9)
    assert_array_equal(kept, labels[13:103])
    assert subset_labels(ranks, n_distinct, 300).dtype == np.uint16
