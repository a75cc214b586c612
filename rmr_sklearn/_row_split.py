"""A split of training rows by their content, in which a weight counts as
repeated rows.

A row's member is chosen from a seeded 64-bit hash of its values (x, y), not
from its position: copies of a row hash alike and go to the same subset, so
weighting a row by k gives the subsets that k copies of it give, and a row
of zero weight moves no other row (scikit-learn's sample-weight convention).
The distinct rows of positive weight, in the order of their hashes (a
pseudo-random order that the seed fixes), are cut into contiguous blocks of
near-equal size, so no subset is empty while there are at least as many
distinct rows as subsets. A hash needs only its own row, so it is computed
chunk by chunk for dask arrays, with the same values as for numpy.
"""

import numpy as np

__all__ = ["distinct_ranks", "row_hashes", "subset_labels", "weighted_row_hashes"]

# splitmix64's constants (Steele, Lea and Flood, 2014).
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)


def _mix(z):
    """splitmix64's finaliser, a bijection of uint64, elementwise."""
    z = (z ^ (z >> np.uint64(30))) * _MIX_1
    z = (z ^ (z >> np.uint64(27))) * _MIX_2
    return z ^ (z >> np.uint64(31))


def row_hashes(X, Y, seed):
    """A seeded 64-bit hash of each row's values ``(X[i], Y[i])``.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_features), float32 or float64
        Validated (finite) inputs; float32 values hash as the float64 values
        they equal exactly.
    Y : ndarray of shape (n_samples, n_targets), float64
        Validated targets.
    seed : int
        Non-negative; different seeds give unrelated hashes.

    Returns
    -------
    hashes : ndarray of shape (n_samples,), uint64
        Equal for rows of equal values (-0.0 and 0.0 are equal).
    """
    hashes = _mix(np.full(X.shape[0], seed, dtype=np.uint64) + _GOLDEN)
    for columns in (X, Y):
        for j in range(columns.shape[1]):
            # + 0.0 makes -0.0 the +0.0 it equals, so that both hash alike.
            values = np.ascontiguousarray(columns[:, j], dtype=np.float64) + 0.0
            hashes = _mix(hashes ^ values.view(np.uint64))
    return hashes


def weighted_row_hashes(seed, X, Y, sample_weight):
    """``(row_hashes(X, Y, seed), sample_weight > 0)`` of validated rows:
    what the split needs of each row (of each chunk, for dask)."""
    return row_hashes(X, Y, seed), sample_weight > 0


def distinct_ranks(hashes, positive):
    """The rank of each row's hash among the distinct hashes of the rows of
    positive weight (the distinct rows the split deals out), in one sort.

    Parameters
    ----------
    hashes : ndarray of shape (n_samples,), uint64
        From :func:`row_hashes`.
    positive : ndarray of shape (n_samples,), bool
        Whether each row's weight is positive.

    Returns
    -------
    ranks : ndarray of shape (n_samples,), int64
        How many distinct hashes of positive rows are smaller than the row's:
        copies of a row share it, and a row of zero weight gets the rank its
        hash would take.
    n_distinct : int
        The number of distinct hashes of positive rows.
    """
    order = np.argsort(hashes)
    ordered = hashes[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    counted = np.logical_or.reduceat(positive[order], starts).astype(np.int64)
    before = np.cumsum(counted) - counted
    ranks = np.empty(len(hashes), dtype=np.int64)
    ranks[order] = np.repeat(before, np.diff(np.r_[starts, len(hashes)]))
    return ranks, int(counted.sum())


def subset_labels(ranks, n_distinct, n_subsets):
    """The subset of each row, in ``[0, n_subsets)``: the ``n_distinct``
    distinct rows of positive weight cut in the order of their ranks (from
    :func:`distinct_ranks`) into ``n_subsets`` contiguous blocks whose sizes
    differ by at most one; a row of zero weight goes to the block its rank
    falls in.

    Returns
    -------
    labels : ndarray of shape (n_samples,)
        Of the smallest unsigned integer type that holds ``n_subsets - 1``
        (one byte per row up to 256 subsets).
    """
    labels = np.minimum(ranks * n_subsets // n_distinct, n_subsets - 1)
    return labels.astype(np.min_scalar_type(n_subsets - 1))
