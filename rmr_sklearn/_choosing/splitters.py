"""Splitters: K folds of blocks of the coordinates, the checked splits of any
cv, and the fold labels of splits that partition the rows.

Nearby points of a terrain are alike, so random folds score a model on points
whose neighbours it was trained on: they reward interpolating scales, the
worst at filling holes. Block folds hold out whole regions instead. This is
the splitter of verde's ``verde.BlockKFold`` (Roberts et al., 2017),
re-implemented so that verde is not needed; its folds partition the rows, so
:class:`RMRegressorCV` scores them all from one pass.
"""

import itertools
from numbers import Integral

import numpy as np
from sklearn.model_selection import BaseCrossValidator, KFold, check_cv
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_array

__all__ = ["BlockKFold", "checked_splits", "fold_labels", "gap_labels"]

# The random folds of the gap score (RMRegressorCV's gap_tolerance).
_GAP_SPLITS = 5


class BlockKFold(BaseCrossValidator):
    """K-fold cross-validation over spatial blocks of the coordinates.

    The rows are grouped into blocks of a grid over X's columns (of side
    ``spacing``, or ``shape`` blocks per column over X's extent); the blocks
    are shuffled and dealt into ``n_splits`` folds, each fold in turn the test
    set. The folds partition the rows (with ``test_blocks="interior"``, the
    rows of the blocks that are never held out are in every training set).

    Read more in the :ref:`User Guide <holes>`.

    Parameters
    ----------
    spacing : float or array-like of shape (n_features,), default=None
        Side of the blocks, in X's units, per column or one for all. Give
        ``spacing`` or ``shape``.
    shape : int or array-like of int of shape (n_features,), default=None
        Number of blocks along each column over X's extent.
    n_splits : int, default=5
        Number of folds, at least 2.
    shuffle : bool, default=True
        Shuffle the blocks before dealing them. Without it the folds are runs
        of adjacent blocks in the grid's order, which amounts to ``n_splits``
        large blocks, the same for every ``random_state``.
        (verde's default is False, for symmetry with scikit-learn's KFold.)
    random_state : int, RandomState instance or None, default=None
        Seeds the shuffle.
    balance : bool, default=True
        Make the folds hold about as many rows: shuffled blocks are dealt
        larger first, each to the fold with the fewest rows so far; unshuffled
        runs are cut where the rows reach each fold's share (see Notes).
        Otherwise each fold gets as many blocks.
    test_blocks : {"all", "interior"}, default="all"
        Which blocks are held out. ``"all"``, as verde does. ``"interior"``:
        only blocks whose neighbouring blocks (the 3**d - 1 around them, for
        1 to 3 columns) all hold rows; the others are in every training set.
        A held-out interior block has data on every side, as a hole in the
        data has, where a block at the data's edge scores extrapolation:
        choose ``"interior"`` to select models that fill holes.

    See Also
    --------
    sklearn.model_selection.KFold : Random folds.
    sklearn.model_selection.GroupKFold : Folds of given groups.
    RMRegressorCV : Takes these folds on its one-pass path.

    Notes
    -----
    Compared with ``verde.BlockKFold``: the same blocks for the same spacing
    (verde orders a 2-d ``spacing`` as (north, east), this class as X's
    columns), runs of adjacent blocks without a shuffle, and it works for any
    number of columns.

    Balancing differs with a shuffle. verde cuts the shuffled blocks into
    runs of about equal row counts: every cut can be off by up to a block,
    and the folds' row counts spread by 1 to 14% of the rows (5 folds of 25
    to 130 blocks of uniform and clustered points, mean over 10 seeds). This
    class deals the shuffled blocks greedily, larger first, which leaves the
    smallest blocks to even out the folds: 0.03 to 1.5% on the same blocks.
    Larger first means by size class, powers of two of the blocks' row
    counts, in the shuffled order within a class. Strictly by size the folds
    balance a little better (0 to 0.2%), but the order is then that of the
    sizes alone: on blocks of distinct sizes, as on real surveys, every seed
    gave the same folds. Without a shuffle there is no order to keep but the
    grid's, and the folds are runs, as verde's, each cut at the block
    boundary nearest to its share of the rows (verde's at or below it).

    References
    ----------
    .. [1] Roberts, D. R., et al. "Cross-validation strategies for data with
       temporal, spatial, hierarchical, or phylogenetic structure." Ecography
       40 (2017): 913-929.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import BlockKFold
    >>> X = np.array([[x, y] for x in range(4) for y in range(4)], dtype=float)
    >>> folds = BlockKFold(spacing=2.0, n_splits=4, random_state=0)
    >>> tests = [sorted(test.tolist()) for _, test in folds.split(X)]
    >>> sorted(len(test) for test in tests)
    [4, 4, 4, 4]
    >>> sorted(tests)[0]
    [0, 1, 4, 5]
    """

    def __init__(
        self,
        spacing=None,
        shape=None,
        n_splits=5,
        *,
        shuffle=True,
        random_state=None,
        balance=True,
        test_blocks="all",
    ):
        self.spacing = spacing
        self.shape = shape
        self.n_splits = n_splits
        self.shuffle = shuffle
        self.random_state = random_state
        self.balance = balance
        self.test_blocks = test_blocks

    def block_labels(self, X):
        """The block of each row: an integer label, equal for rows in the
        same block.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Coordinates. A dask array is labelled chunk by chunk: only its
            labels come to the client.

        Returns
        -------
        labels : ndarray of shape (n_samples,)
        """
        return self._blocks(X)[1]

    def _blocks(self, X):
        """The occupied blocks' integer grid coordinates (unique, sorted
        lexicographically, as ``np.unique(cells, axis=0)`` sorts them) and
        each row's index into them."""
        low, side, n_cells, X = self._grid(X)
        if np.prod(n_cells.astype(np.float64)) >= 2.0**62:
            # Too many cells for one int64 key per row (many columns of
            # narrow blocks): label the rows' cells themselves.
            cells = _cells_of(np.asarray(X), low, side, n_cells)
            blocks, labels = np.unique(cells, axis=0, return_inverse=True)
            return blocks, labels.ravel()
        if hasattr(X, "map_blocks"):
            keys = X.map_blocks(
                _keys_of, low, side, n_cells, drop_axis=1, dtype=np.int64
            ).compute()
        else:
            keys = _keys_of(X, low, side, n_cells)
        unique, labels = np.unique(keys, return_inverse=True)
        blocks = np.column_stack(np.unravel_index(unique, tuple(n_cells)))
        return blocks.astype(np.int64), labels.ravel()

    def _grid(self, X):
        """``(low, side, n_cells, X)``: the grid's origin, its blocks' side
        and its number of blocks per column, and X checked (a dask array
        stays one; its bounds are computed chunk by chunk)."""
        if (self.spacing is None) == (self.shape is None):
            given = "neither" if self.spacing is None else "both"
            raise ValueError(
                f"BlockKFold needs the blocks' size, and got {given}: give "
                "spacing (their side, in X's units) or shape (blocks per "
                "column), not both."
            )
        if hasattr(X, "map_blocks") and hasattr(X, "compute"):
            from rmr_sklearn._dask import dask_box

            # Chunk by chunk: dask's own min and max fail on an empty chunk.
            X = X.astype(np.float64).rechunk({1: -1})
            low, high = dask_box(X, None).T
            if not (np.isfinite(low).all() and np.isfinite(high).all()):
                raise ValueError("Input X contains NaN or infinity.")
        else:
            X = check_array(X, dtype=np.float64)
            low, high = X.min(axis=0), X.max(axis=0)
        if self.spacing is not None:
            side = np.broadcast_to(
                np.asarray(self.spacing, dtype=np.float64), low.shape
            )
            if not np.all(side > 0):
                raise ValueError(f"spacing must be positive; got {self.spacing}.")
            n_cells = np.floor((high - low) / side).astype(np.int64) + 1
        else:
            counts = np.broadcast_to(np.asarray(self.shape), low.shape)
            if not all(isinstance(c, Integral) and c > 0 for c in counts):
                raise ValueError(
                    f"shape must hold positive integers; got {self.shape}."
                )
            side = np.where(high > low, (high - low) / counts, 1.0)
            n_cells = np.asarray(counts, dtype=np.int64)
        return low, side, n_cells, X

    def _testable_blocks(self, blocks):
        """Which of the occupied ``blocks`` (unique cells, sorted as
        ``np.unique`` sorts them) may be test blocks."""
        if self.test_blocks == "all":
            return np.ones(len(blocks), dtype=bool)
        if self.test_blocks != "interior":
            raise ValueError(
                f"test_blocks must be 'all' or 'interior'; got {self.test_blocks!r}."
            )
        n_features = blocks.shape[1]
        if n_features > 3:
            raise ValueError(
                "test_blocks='interior' looks at every block's 3**d - 1 "
                f"neighbours, for 1 to 3 coordinate columns; X has {n_features}."
            )
        occupied = {tuple(cell) for cell in blocks.tolist()}
        offsets = [
            offset
            for offset in itertools.product((-1, 0, 1), repeat=n_features)
            if any(offset)
        ]
        return np.array(
            [
                all(
                    tuple(c + o for c, o in zip(cell, offset, strict=True)) in occupied
                    for offset in offsets
                )
                for cell in blocks.tolist()
            ],
            dtype=bool,
        )

    def _iter_test_indices(self, X=None, y=None, groups=None):
        if not (isinstance(self.n_splits, Integral) and self.n_splits >= 2):
            raise ValueError(f"n_splits must be an integer >= 2; got {self.n_splits}.")
        blocks, labels = self._blocks(X)
        sizes = np.bincount(labels)
        testable = self._testable_blocks(blocks)
        n_blocks = int(testable.sum())
        if n_blocks < self.n_splits:
            kind = "blocks" if self.test_blocks == "all" else "interior blocks"
            raise ValueError(
                f"There are {n_blocks} {kind} for n_splits={self.n_splits} folds: "
                "use smaller blocks (spacing, shape) or fewer folds."
            )
        order = np.flatnonzero(testable)
        if self.shuffle:
            order = check_random_state(self.random_state).permutation(order)
        # Blocks that are never tested (fold n_splits) are in every training set.
        fold_of_block = np.full(len(blocks), self.n_splits, dtype=np.intp)
        if not self.balance:
            folds = np.array_split(order, self.n_splits)
        elif self.shuffle:
            folds = _deal_by_size(order, sizes[order], self.n_splits)
        else:
            folds = _runs_of_equal_rows(order, sizes[order], self.n_splits)
        for fold, members in enumerate(folds):
            fold_of_block[members] = fold
        fold_of_row = fold_of_block[labels]
        for fold in range(self.n_splits):
            yield np.flatnonzero(fold_of_row == fold)

    def get_n_splits(self, X=None, y=None, groups=None):
        """The number of folds.

        Parameters
        ----------
        X, y, groups : object
            Ignored.

        Returns
        -------
        n_splits : int
        """
        return self.n_splits


def _cells_of(X, low, side, n_cells):
    """The integer grid coordinates of each row's block; the largest
    coordinate of a column closes its last block."""
    cells = np.floor((X - low) / side).astype(np.int64)
    return np.clip(cells, 0, n_cells - 1)


def _keys_of(X, low, side, n_cells):
    """One int64 per row naming its block, in the order of the blocks'
    coordinates (C order), so that sorting keys sorts blocks."""
    cells = _cells_of(X, low, side, n_cells)
    return np.ravel_multi_index(tuple(cells.T), tuple(n_cells)).astype(np.int64)


def _deal_by_size(blocks, sizes, n_splits):
    """Deal ``blocks`` (shuffled) into ``n_splits`` folds of about equal row
    counts: the larger first, each to the fold with the fewest rows so far.

    The blocks are taken by size class (a power of two of their row counts),
    in their given order within a class. A strict largest-first order would be
    that of the sizes alone: with blocks of distinct sizes, whatever the
    shuffle, the same folds.
    """
    size_class = np.frexp(sizes)[1]  # floor(log2(size)) + 1, exactly
    rows = np.zeros(n_splits)
    fold_of = np.empty(len(blocks), dtype=np.intp)
    for index in np.argsort(-size_class, kind="stable"):
        fold = int(np.argmin(rows))
        fold_of[index] = fold
        rows[fold] += sizes[index]
    return [blocks[fold_of == fold] for fold in range(n_splits)]


def _runs_of_equal_rows(blocks, sizes, n_splits):
    """Cut ``blocks`` (in order) into ``n_splits`` runs of about equal row
    counts: each cut at the block boundary nearest to its share of the rows
    (verde's ``partition_by_sum`` takes the boundary at or below it), and
    every run at least one block."""
    before = np.concatenate([[0], np.cumsum(sizes)])  # rows before each cut
    share = before[-1] * np.arange(1, n_splits) / n_splits
    cuts = np.searchsorted(before, share)  # before[cut - 1] < share <= before[cut]
    cuts -= share - before[cuts - 1] < before[cuts] - share
    for index in range(n_splits - 1):
        low = cuts[index - 1] + 1 if index else 1
        cuts[index] = min(max(cuts[index], low), len(blocks) - (n_splits - 1 - index))
    return np.split(blocks, cuts)


def checked_splits(cv, X, y, groups, seed):
    """The ``(train, test)`` index arrays of ``cv`` (None or an int: shuffled
    K folds seeded by ``seed``), or an error naming an empty side."""
    if cv is None or isinstance(cv, Integral):
        # Shuffled, unlike check_cv's KFold: unshuffled folds of rows
        # stored in spatial order (rasters, scan lines, tiles) are strips
        # of the terrain, and score extrapolation instead.
        cv = KFold(5 if cv is None else cv, shuffle=True, random_state=seed)
    cv = check_cv(cv, y, classifier=False)

    def indices(rows):
        rows = np.asarray(rows)
        return np.flatnonzero(rows) if rows.dtype == bool else rows.astype(np.intp)

    splits = [(indices(train), indices(test)) for train, test in cv.split(X, y, groups)]
    if not splits:
        raise ValueError("cv gave no splits; give at least one (train, test).")
    for k, (train, test) in enumerate(splits):
        if train.size == 0 or test.size == 0:
            which = "training" if train.size == 0 else "test"
            raise ValueError(
                f"Split {k} of cv has an empty {which} set; every split needs "
                "rows on both sides."
            )
    return splits


def fold_labels(splits, n_samples):
    """Test-fold label of every row when the splits partition the rows, else None.

    A partition: no row is in two test sets and every training set is exactly
    the complement of its test set (rows in no test set, label
    ``len(splits)``, are in every training set). Then one pass gives every
    fold's statistics and training statistics are total minus fold.
    """
    n_splits = len(splits)
    labels = np.full(n_samples, n_splits, dtype=np.intp)
    for k, (_, test) in enumerate(splits):
        if np.unique(test).size != test.size or np.any(labels[test] != n_splits):
            return None
        labels[test] = k
    for k, (train, _) in enumerate(splits):
        in_train = np.bincount(train, minlength=n_samples)
        if not np.array_equal(in_train, labels != k):
            return None
    return labels


def gap_labels(n_samples, seed):
    """The gap fold of every row: shuffled K folds, as the default cv's."""
    labels = np.empty(n_samples, dtype=np.intp)
    gap_folds = KFold(min(_GAP_SPLITS, n_samples), shuffle=True, random_state=seed)
    for g, (_, test) in enumerate(gap_folds.split(np.empty((n_samples, 1)))):
        labels[test] = g
    return labels
