import numpy as np
import pytest

from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of
from rmr_sklearn._stats import (
    SufficientStats,
    accumulate_group_stats,
    accumulate_stats,
    block_rows,
    check_gram_fits_memory,
)


def summed(X, Y, featurize, y_offset=None, s_offset=None, **kwargs):
    """accumulate_stats with zero references unless given."""
    n_components = featurize(X[:1]).shape[1]
    return accumulate_stats(
        X,
        Y,
        featurize,
        y_offset=np.zeros(Y.shape[1]) if y_offset is None else y_offset,
        s_offset=np.zeros(n_components) if s_offset is None else s_offset,
        **kwargs,
    )


@pytest.fixture
def problem():
    rng = np.random.RandomState(0)
    X = rng.uniform(-2, 2, size=(1000, 2))
    Y = np.column_stack([np.sin(X[:, 0]), X[:, 1] ** 2]) + 300.0
    weights = rng.uniform(0, 3, size=1000)
    mapping = RandomMappingFeatures(40, weight_scale=2.0, random_state=0).fit(X)
    return X, Y, weights, feature_map_of(mapping)


def test_stats_equal_the_materialised_sums(problem):
    X, Y, weights, mapping = problem
    offset = Y.mean(axis=0)
    S = mapping(X)
    s_offset = S[:5].mean(axis=0)
    stats = summed(
        X,
        Y,
        mapping,
        sample_weight=weights,
        y_offset=offset,
        s_offset=s_offset,
        batch_size=97,
    )
    S = S - s_offset
    Yc = Y - offset
    assert stats.n_samples == 1000
    np.testing.assert_allclose(stats.sum_w, weights.sum())
    np.testing.assert_allclose(stats.sum_s, weights @ S)
    np.testing.assert_allclose(stats.gram, S.T @ (weights[:, None] * S))
    np.testing.assert_allclose(stats.cross, S.T @ (weights[:, None] * Yc))
    np.testing.assert_allclose(stats.sum_y, weights @ Yc)
    np.testing.assert_allclose(stats.yy, weights @ Yc**2)


@pytest.mark.parametrize("n_jobs", [1, 2, 3])
@pytest.mark.parametrize("batch_size", [None, 1, 64, 1000, 5000])
def test_stats_do_not_depend_on_blocks_or_threads(problem, n_jobs, batch_size):
    X, Y, weights, mapping = problem
    reference = summed(X, Y, mapping, sample_weight=weights)
    stats = summed(
        X,
        Y,
        mapping,
        sample_weight=weights,
        batch_size=batch_size,
        n_jobs=n_jobs,
    )
    np.testing.assert_allclose(stats.gram, reference.gram, rtol=1e-12)
    np.testing.assert_allclose(stats.cross, reference.cross, rtol=1e-12)
    np.testing.assert_allclose(stats.sum_s, reference.sum_s, rtol=1e-12, atol=1e-9)


def test_stats_are_additive_and_subtractive(problem):
    X, Y, _, mapping = problem
    offset = np.array([1.0, 2.0])
    whole = summed(X, Y, mapping, y_offset=offset)
    first = summed(X[:300], Y[:300], mapping, y_offset=offset)
    rest = summed(X[300:], Y[300:], mapping, y_offset=offset)
    total = first + rest
    assert total.n_samples == 1000
    np.testing.assert_allclose(total.gram, whole.gram, rtol=1e-12)
    np.testing.assert_allclose((whole - first).cross, rest.cross, rtol=1e-9, atol=1e-9)
    accumulated = SufficientStats.zeros(offset, np.zeros(40)).iadd(first).iadd(rest)
    np.testing.assert_allclose(accumulated.yy, whole.yy, rtol=1e-12)


def test_combining_mismatched_stats_is_refused(problem):
    X, Y, _, mapping = problem
    a = summed(X, Y, mapping, y_offset=np.zeros(2))
    b = summed(X, Y, mapping, y_offset=np.ones(2))
    c = summed(X, Y, mapping, s_offset=np.ones(40))
    for other in (b, c):
        with pytest.raises(ValueError, match="different references"):
            a + other
    with pytest.raises(ValueError, match="different shapes"):
        a + SufficientStats.zeros(np.zeros(2), np.zeros(10))


def test_leading_block_is_the_smaller_mapping(problem):
    X, Y, _, mapping = problem
    small = feature_map_of(
        RandomMappingFeatures(15, weight_scale=2.0, random_state=0).fit(X)
    )
    big_stats = summed(X, Y, mapping, s_offset=np.arange(40.0))
    small_stats = summed(X, Y, small, s_offset=np.arange(15.0))
    np.testing.assert_allclose(big_stats.leading(15).gram, small_stats.gram, rtol=1e-12)
    np.testing.assert_allclose(
        big_stats.leading(15).cross, small_stats.cross, rtol=1e-12
    )


def test_float32_features_are_summed_in_float64(problem):
    X, Y, _, mapping = problem
    stats = summed(X.astype(np.float32), Y, mapping)
    assert stats.gram.dtype == np.float64 and stats.cross.dtype == np.float64
    reference = summed(X, Y, mapping)
    np.testing.assert_allclose(stats.gram, reference.gram, rtol=1e-5, atol=1e-3)


def test_oversized_gram_is_refused_before_allocating():
    with pytest.raises(MemoryError, match=r"n_components=10000000 needs about .* GiB"):
        check_gram_fits_memory(10_000_000)
    check_gram_fits_memory(100)


def test_block_rule_and_even_blocks_per_thread(problem):
    assert block_rows(1000, 8) == 4194
    X, Y, _, mapping = problem
    X = np.tile(X, (10, 1))
    Y = np.tile(Y, (10, 1))
    blocks = []

    def recording(block):
        blocks.append(block.shape[0])
        return mapping(block)

    # 10,000 rows of 3 features' worth of blocks: an even count for 2 threads.
    rows = block_rows(40, 8)
    summed(X, Y, recording, n_jobs=2)
    assert len(blocks) % 2 == 0 and max(blocks) <= rows


@pytest.mark.parametrize("n_jobs", [1, 2])
@pytest.mark.parametrize("batch_size", [None, 64])
def test_no_rows_have_zero_stats(problem, n_jobs, batch_size):
    # An empty row chunk of a dask array (after boolean indexing) is summed
    # like any other: its statistics are the zero of the sum.
    X, Y, weights, mapping = problem
    offsets = {"y_offset": Y.mean(axis=0), "s_offset": np.full(40, 0.5)}
    common = {"batch_size": batch_size, "n_jobs": n_jobs, **offsets}
    for sample_weight in (None, weights[:0]):
        stats = accumulate_stats(
            X[:0], Y[:0], mapping, sample_weight=sample_weight, **common
        )
        assert stats.n_samples == 0 and stats.sum_w == 0
        for name in ("sum_s", "gram", "cross", "sum_y", "yy"):
            assert not np.any(getattr(stats, name)), name
        np.testing.assert_array_equal(stats.s_offset, offsets["s_offset"])
    (group,) = accumulate_group_stats(
        X[:0], Y[:0], mapping, np.zeros(0, int), 1, **common
    )
    assert group.n_samples == 0 and not group.gram.any()


def test_progress_reports_every_row(problem):
    X, Y, _, mapping = problem
    done = []
    summed(X, Y, mapping, batch_size=64, n_jobs=2, progress=done.append)
    assert sum(done) == X.shape[0] and max(done) == 64


def test_group_stats_are_each_groups_stats_and_add_up(problem):
    X, Y, weights, mapping = problem
    groups = np.random.RandomState(1).randint(0, 3, size=X.shape[0])
    groups[groups == 1] = 3  # group 1 has no rows
    offsets = {"y_offset": Y.mean(axis=0), "s_offset": np.full(40, 0.5)}
    parts = accumulate_group_stats(
        X, Y, mapping, groups, 4, sample_weight=weights, **offsets
    )
    total = accumulate_stats(X, Y, mapping, sample_weight=weights, **offsets)
    assert parts[1].n_samples == 0 and not parts[1].gram.any()
    summed_parts = parts[0] + parts[1] + parts[2] + parts[3]
    assert summed_parts.n_samples == X.shape[0]
    np.testing.assert_allclose(summed_parts.gram, total.gram, rtol=1e-12)
    rows = groups == 3
    alone = accumulate_stats(
        X[rows], Y[rows], mapping, sample_weight=weights[rows], **offsets
    )
    np.testing.assert_allclose(parts[3].cross, alone.cross, rtol=1e-12)
    np.testing.assert_allclose(parts[3].yy, alone.yy, rtol=1e-12)


def _peak_memory(func):
    tracemalloc = pytest.importorskip("tracemalloc")
    tracemalloc.start()
    try:
        func()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.fixture
def wide():
    """2,000 rows at M=1500: one default block."""
    rng = np.random.RandomState(0)
    X, Y = rng.uniform(-1, 1, size=(2000, 2)), rng.normal(size=(2000, 1))
    return X, Y, feature_map_of(RandomMappingFeatures(1500, random_state=0).fit(X))


def test_threads_are_capped_by_blocks_so_memory_does_not_grow_with_n_jobs(wide):
    # Every thread holds an M x M accumulator: one block means one thread.
    X, Y, mapping = wide
    one = _peak_memory(lambda: summed(X, Y, mapping, n_jobs=1))
    many = _peak_memory(lambda: summed(X, Y, mapping, n_jobs=16))
    assert many < 1.1 * one


def test_blocks_sum_in_memory_that_does_not_grow_with_the_blocks(wide):
    # Many small blocks: an M x M accumulator, the block Gram every block
    # reuses and a block's features, whatever the number of blocks.
    X, Y, mapping = wide
    gram = 1500**2 * 8
    peak = _peak_memory(lambda: summed(X, Y, mapping, batch_size=250, n_jobs=1))
    assert peak < 2.6 * gram
    stats = summed(X, Y, mapping, batch_size=250)
    S = mapping(X)
    np.testing.assert_allclose(stats.gram, S.T @ S, rtol=1e-12, atol=1e-9)
