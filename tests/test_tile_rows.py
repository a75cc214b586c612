import functools

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from rmr_sklearn._tile_rows import (
    Tile,
    TileBuild,
    TileRows,
    bottom_rows,
    chunk_tiles,
    counts_within,
    merge_tiles,
    sample_data,
    search_sample,
    tiles_of_rows,
)
from rmr_sklearn._tiling import Tiling


@pytest.fixture
def rows():
    rng = np.random.RandomState(0)
    X = rng.uniform(0, 10, size=(900, 2))
    weights = rng.choice([0.0, 1.0, 2.5], size=900)
    return Tiling.over(np.array([[0, 10], [0, 10]]), [3, 2], 0.1), X, weights


def test_chunks_merged_are_the_whole_batch(rows):
    # What the dask path relies on: chunk summaries merged pairwise give the
    # counts, weights, boxes and hash-smallest samples of the whole batch.
    tiling, X, weights = rows
    seed, size = 7, 40
    whole = tiles_of_rows(tiling, seed, size, X, weights, 100)
    found = functools.partial(tiles_of_rows, tiling, seed, size)
    parts = [
        chunk_tiles(found, 100, X[a:b], None, weights[a:b], a)
        for a, b in [(0, 250), (250, 260), (260, 900)]
    ]
    merged = merge_tiles(
        seed, size, merge_tiles(seed, size, parts[0], parts[1]), parts[2]
    )
    assert sorted(merged) == sorted(whole)
    for index, (rows_, fit_weights, n_rows, sum_w, box, sample) in whole.items():
        _, _, n_merged, w_merged, box_merged, sample_merged = merged[index]
        assert n_merged == n_rows == np.count_nonzero(weights[rows_])
        assert_allclose(w_merged, sum_w)
        assert_allclose(sum_w, fit_weights.sum())
        assert_array_equal(box_merged, box)
        assert_array_equal(sample_merged, sample)
        assert sample.size == min(size, n_rows)


def test_a_tile_fits_its_rows_weighted_by_its_blending_weight(rows):
    tiling, X, weights = rows
    found = tiles_of_rows(tiling, 7, 40, X, weights, 0)
    per_row = np.zeros(len(X))
    for index, (rows_, fit_weights, *_) in found.items():
        blend = np.ones(len(rows_))
        for axis, position in enumerate(index):
            blend *= tiling.axis_weights(axis, X[rows_, axis])[:, position]
        assert_allclose(fit_weights, weights[rows_] * blend)
        per_row[rows_] += fit_weights
    # Over the tiles, a row's weights add up to its sample weight.
    assert_allclose(per_row, weights)


def test_the_scale_search_starts_from_the_rows_own_weight(rows):
    # The fit and the search score the blended weights; the search's total
    # weight (its start) is the rows' own.
    tiling, X, weights = rows
    found = tiles_of_rows(tiling, 7, 1000, X, weights, 0)
    index = (1, 0)
    tile_rows, fit_weights, *summary = found[index]
    tile = Tile(index, tiling.support(index), tile_rows, fit_weights, *summary)
    Y = X[tile_rows, :1]
    kept = TileRows(X[tile_rows], Y, fit_weights, tile_rows)
    build = TileBuild(tile, kept, kept, 0, tile, True)
    fitted, searched = sample_data(build), search_sample(build, tiling)
    assert_allclose(fitted.sample_weight, fit_weights)
    assert_allclose(searched.sample_weight, fit_weights)
    assert fitted.sum_w == pytest.approx(fit_weights.sum())
    assert searched.sum_w == pytest.approx(weights[tile_rows].sum())
    assert searched.sum_w > 1.05 * fitted.sum_w


def test_bottom_rows_do_not_depend_on_the_order_of_the_rows():
    rows = np.arange(1000, 1500)
    picked = bottom_rows(rows, 3, 20)
    shuffled = np.random.RandomState(1).permutation(rows)
    assert_array_equal(bottom_rows(shuffled, 3, 20), picked)
    # A superset's smallest hashes include a subset's only where they are
    # among the smallest of the superset: the sample of all rows is the
    # sample of the samples.
    halves = np.concatenate(
        [bottom_rows(rows[:250], 3, 20), bottom_rows(rows[250:], 3, 20)]
    )
    assert_array_equal(bottom_rows(np.sort(halves), 3, 20), picked)
    assert bottom_rows(rows[:5], 3, 20).size == 5


@pytest.mark.parametrize(
    "width, side, budget", [([10.0, 4.0], [2.0, 2.0], 12), ([10.0, 0.0], [3.0, 1.0], 5)]
)
def test_counts_within_keep_to_the_budget(width, side, budget):
    counts = counts_within(np.array(width), np.array(side), budget)
    assert np.prod(counts) <= budget
    assert all(c >= 1 for c in counts)
    # A column without extent is one tile.
    assert counts[1] == (1 if width[1] == 0 else counts[1])
