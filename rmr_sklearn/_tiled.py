"""TiledRMR: random mapping models on overlapping tiles, blended without seams.

One model of M features resolves detail down to about the data's extent over
sqrt(M) (in 2-d); a dense survey holds far finer detail than M can afford,
since the cost grows as M² per row and M³ per solve. Tiles make the capacity
grow with the area instead: each tile is an :class:`RMRegressor` fitted on the
rows of its support, and the prediction is the tiles' models blended by
weights that sum to one and have continuous first derivatives
(:class:`~rmr_sklearn._tiling.Tiling`). How the design was chosen, by
measurement, is in ``docs/tiles.rst`` and ``benchmarks/bench_tiles.py``.
"""

import warnings
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted

from rmr_sklearn._base import (
    PredictsRows,
    RMRBase,
    TrainingData,
    engine_parameters,
)
from rmr_sklearn._calibration import held_out_predictions, held_out_references
from rmr_sklearn._choosing.penalty import penalty_weights_of
from rmr_sklearn._compat import (
    HasMethods,
    Interval,
    StrOptions,
    fit_context,
    validate_params,
)
from rmr_sklearn._domain import Domain, OutsideDomainWarning, bounding_box
from rmr_sklearn._engine import sufficient_stats
from rmr_sklearn._mapping import (
    MAPPING_DEFAULTS,
    block_sizes,
    feature_map_of,
    fitted_mapping,
    weighted_mean_and_scale,
)
from rmr_sklearn._parallel import map_in_threads, single_threaded_blas, thread_count
from rmr_sklearn._progress import report_step
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn._stats import gram_bytes
from rmr_sklearn._tiling import Tiling

__all__ = ["TILE_COMPONENTS", "TiledRMR"]

# The default tile model: measured on the jacksboro DEM at one coefficient per
# three training points, 500 features per tile beat 320, 650 and 850 (see
# docs/tiles.rst).
TILE_COMPONENTS = 500
# Tiles are sized to hold this many training points per coefficient, and a
# tile with fewer rows in its support uses fewer features: one per this many
# rows ...
_POINTS_PER_COEFFICIENT = 3
# ... but at least this many; with fewer rows, the coarse model's prediction.
_MIN_FEATURES = 32
# The statistics the tiles keep take at most this much memory: it caps the
# number of tiles of a large survey.
_MAX_STATS_BYTES = 2**30
# A tile's weight scale and "auto" penalty are chosen on a sample of its
# rows, at most this many per feature: the rows whose hash of their position
# is smallest, the same for numpy and dask data; all rows when fewer.
_SAMPLE_ROWS_PER_FEATURE = 8
_MAX_SEED = np.iinfo(np.int32).max
# An "auto" weight scale is searched on this many of the fullest tiles, and
# their median serves all.
_PROBE_TILES = 3
# Only 1 to 3 coordinate columns are tiled; more are fitted as one tile.
_MAX_TILED_COLUMNS = 3


@dataclass
class _Tile:
    """A tile of one fit: its support, the rows there (numpy data; None for
    dask, whose rows are found chunk by chunk), how many rows have weight and
    their total, and the positions of the sample its choices are made on."""

    index: tuple
    support: np.ndarray
    rows: np.ndarray | None
    n_rows: int
    sum_w: float
    sample: np.ndarray


class TiledRMR(PredictsRows, RMRBase, MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Random Mapping Regression on overlapping tiles, blended without seams.

    The bounding box of the training coordinates is cut into tiles; each tile
    is an :class:`RMRegressor` fitted on the rows of its support (the tile
    widened by ``overlap`` on each side), with its own weight scale and
    penalty, and the prediction at x is ``Σ_t w_t(x) f_t(x)``: the tiles'
    predictions blended by weights that are positive only on their tile's
    support, sum to one everywhere and have continuous first derivatives
    (``cos²`` ramps across each overlap). So the model's capacity grows with
    the area: n_tiles times a tile's features, where one model's cost grows
    as the square of its features.

    A tile whose support holds too few rows for its features uses fewer (the
    same density of coefficients as a full tile), and with very few, the
    coarse model's prediction: an RMRegressor of the tiles' size fitted on
    all rows, which also fills holes larger than a tile.

    Read more in the :ref:`User Guide <tiles>`.

    Parameters
    ----------
    estimator : RMRegressor, default=None
        The model of each tile; None means
        ``RMRegressor(n_components=500, sampling="halton")``.
        Its ``input_bounds`` and ``random_state`` are replaced per tile (by the
        tile's support, and a seed drawn from ``random_state``), and an
        ``n_components`` too large for a tile's rows is lowered for that tile.
        Closed-form solvers only.
    tile_size : float, array-like of shape (n_features,) or "auto", \
            default="auto"
        Side of the tiles (before the overlap), in X's units, one for all
        columns or one per column. "auto" makes tiles that hold about three
        training points per coefficient of their model (e.g. 1,500 points for
        500 features): as many tiles as the occupied area needs for one
        coefficient per three training points, at most as many as ~1 GiB of
        kept statistics allow. One tile covers data of fewer points.
    overlap : float in [0, 0.5], default=0.03
        How far the supports of neighbouring tiles overlap: this share of a
        tile's side on each side of their common edge. Larger overlaps blend
        more smoothly but spread each tile's features over more area; on the
        DEM 0.03 was the most accurate of 0.03 to 0.25 (6.0 m against 6.4 m
        at 0.05 and 7.2 m at 0.1), with no seam (``benchmarks/bench_tiles.py``).
    n_jobs : int, default=None
        Tiles fitted and evaluated on this many threads (each tile's engine
        runs on one). None means 1 unless in a :obj:`joblib.parallel_config`
        context, -1 means all cores.
    random_state : int, RandomState instance or None, default=None
        Seeds the tiles' mappings (one integer seed drawn per tile) and the
        coarse model's.

    Attributes
    ----------
    tiling_ : Tiling
        The tiles: ``tiling_.shape`` tiles along each column, their cuts
        (``tiling_.edges``) and overlaps.
    tiles_ : list of RMRegressor or None
        The model of each tile, in the order of ``tiling_.indices()`` (the
        last column fastest); None for a tile that uses the coarse model.
    coarse_ : RMRegressor or None
        The model of all rows, for tiles with too few rows (and the whole
        model of data too small for a tile); None when every tile has a
        model of its own.
    n_tiles_ : int
        Tiles with a model of their own.
    n_coefficients_ : int
        Coefficients of all the models, the coarse one included.
    domain_ : ndarray of shape (n_features, 2)
        The training data's bounding box.
    n_features_in_ : int
        Number of features seen during ``fit``.
    feature_names_in_ : ndarray of shape (n_features,)
        Names of features seen during ``fit``, defined only when X has feature
        names that are all strings.

    See Also
    --------
    RMRegressor : One model over the whole domain.
    RMRegressorCV : Search of one model's hyperparameters.

    Notes
    -----
    Each tile's statistics are summed over the rows of its support (a row is
    summed by at most ``2**d`` tiles, about ``(1 + 2 overlap)**d`` on
    average), with the tile's own mapping, standardised by the tile's
    support. An "auto" weight scale is searched on the three fullest tiles
    and their median serves all; an "auto" penalty is each tile's own,
    chosen from its rows as :class:`RMRegressor` chooses it. Numpy input
    only: no ``partial_fit`` or dask input yet.

    Examples
    --------
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor, TiledRMR
    >>> rng = np.random.RandomState(0)
    >>> X = rng.uniform(0, 10, size=(3000, 2))
    >>> y = np.sin(3 * X[:, 0]) * np.cos(2 * X[:, 1])
    >>> tile = RMRegressor(n_components=200, random_state=0)
    >>> model = TiledRMR(tile, tile_size=5.0, random_state=0).fit(X, y)
    >>> model.tiling_.shape
    (2, 2)
    >>> bool(model.score(X, y) > 0.99)
    True
    """

    _parameter_constraints: dict = {
        "estimator": [HasMethods(["fit", "predict"]), None],
        "tile_size": [
            Interval(Real, 0, None, closed="neither"),
            "array-like",
            StrOptions({"auto"}),
        ],
        "overlap": [Interval(Real, 0, 0.5, closed="both")],
        "n_jobs": [Integral, None],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        estimator=None,
        *,
        tile_size="auto",
        overlap=0.03,
        n_jobs=None,
        random_state=None,
    ):
        self.estimator = estimator
        self.tile_size = tile_size
        self.overlap = overlap
        self.n_jobs = n_jobs
        self.random_state = random_state

    # -- what the base needs --------------------------------------------------

    def _get_estimator(self):
        if self.estimator is None:
            return RMRegressor(n_components=TILE_COMPONENTS, sampling="halton")
        return self.estimator

    def _mapping_parameters(self):
        params = self._get_estimator().get_params()
        return {
            **{name: params[name] for name in MAPPING_DEFAULTS},
            "random_state": self.random_state,
        }

    def _mapping_for(self, data, params, **overrides):
        # The tiles' models predict the validated arrays of this estimator,
        # which has the column names: theirs have none.
        return fitted_mapping(
            {**params, **overrides}, self.n_features_in_, data.x_mean, data.x_scale
        )

    def _engine_parameters(self):
        # Each tile's engine runs on one thread; the tiles share n_jobs.
        return {**engine_parameters(self._get_estimator()), "n_jobs": 1}

    def _checked_estimator(self):
        estimator = self._get_estimator()
        if not isinstance(estimator, RMRegressor):
            raise TypeError(
                "TiledRMR fits an RMRegressor on each tile; its estimator must be "
                f"one, got {type(estimator).__name__}."
            )
        if estimator.solver == "sgd":
            raise ValueError(
                "TiledRMR sums each tile's statistics, which solver='sgd' does not "
                "compute; use a closed-form solver (e.g. solver='auto')."
            )
        validate_params(estimator)
        return estimator

    # -- the tiles ------------------------------------------------------------

    def _tiling_for(self, box, n_rows, coverage, n_components):
        """The tiles over the training box (see ``tile_size``)."""
        width = box[:, 1] - box[:, 0]
        n_features = box.shape[0]
        if n_features > _MAX_TILED_COLUMNS:
            return Tiling.over(box, [1] * n_features, self.overlap)
        if isinstance(self.tile_size, str):
            # As many tiles as one coefficient per few points needs, and
            # memory allows, over the part of the box that holds data.
            n_tiles = n_rows / (_POINTS_PER_COEFFICIENT * n_components)
            n_tiles = max(
                1.0, min(n_tiles, _MAX_STATS_BYTES / gram_bytes(n_components))
            )
            extent = np.where(width > 0, width, 0.0)
            occupied = float(np.prod(extent[extent > 0]))
            if coverage is not None:
                occupied *= float(coverage.occupied().mean())
            side = np.full(
                n_features,
                (occupied / n_tiles) ** (1 / max(1, np.count_nonzero(extent))),
            )
        else:
            side = np.broadcast_to(
                np.asarray(self.tile_size, dtype=np.float64), width.shape
            )
            if side.shape != width.shape or not np.all(side > 0):
                raise ValueError(
                    f"tile_size must be one positive side or one per column of X "
                    f"({n_features}); got {self.tile_size!r}."
                )
        counts = [
            max(1, int(round(w / s))) if w > 0 and s > 0 else 1
            for w, s in zip(width, side, strict=True)
        ]
        if isinstance(self.tile_size, str):
            counts = _counts_within(width, side, n_tiles)
        elif np.prod(np.asarray(counts, dtype=np.float64)) > max(
            1, n_rows / (_POINTS_PER_COEFFICIENT * _MIN_FEATURES)
        ):
            raise ValueError(
                f"tile_size={self.tile_size!r} cuts the data's box into "
                f"{' x '.join(map(str, counts))} tiles for {n_rows} rows: fewer "
                f"than {_POINTS_PER_COEFFICIENT * _MIN_FEATURES} points a tile, "
                "too few for a model of each. Use a larger tile_size, or 'auto'."
            )
        return Tiling.over(box, counts, self.overlap)

    def _tiles_of(self, data, tiling, seed, sample_size):
        """Every tile with rows in its support, and its sample."""
        tiles = []
        for index, rows, _ in tiling.tiles_of(data.X):
            weights = data.sample_weight[rows]
            tiles.append(
                _Tile(
                    index,
                    tiling.support(index),
                    rows,
                    int(np.count_nonzero(weights)),
                    float(weights.sum()),
                    _bottom_rows(rows, seed, sample_size),
                )
            )
        return tiles

    def _tile_parameters(self, estimator, tile, seed):
        """The mapping parameters of a tile: its features (fewer for a
        sparse tile), standardised by its support; None for a tile too
        sparse for a model of its own."""
        n_components = estimator.n_components
        if isinstance(n_components, Integral):
            n_components = min(n_components, tile.n_rows // _POINTS_PER_COEFFICIENT)
            if n_components < _MIN_FEATURES:
                return None
        elif tile.n_rows < _POINTS_PER_COEFFICIENT * sum(block_sizes(n_components)):
            return None
        return {
            **self._mapping_parameters(),
            "n_components": n_components,
            "input_bounds": tile.support,
            "random_state": seed,
        }

    def _shared_scale(self, estimator, data, tiles, seeds):
        """The weight scale of every tile: the estimator's, or for "auto" the
        median of the scales searched on the fullest tiles (at most
        ``_PROBE_TILES``), each search given the budget of the tiles it
        serves. Tiles of one size standardised by their supports share their
        best scale (on the DEM's 64 tiles, within a sqrt(2) step: 0.75 to 0.8
        n_components**(1/d)), and one search at full size chooses it better
        than one per tile on a share of its rows and features."""
        if estimator.weight_scale != "auto" or not tiles:
            return estimator.weight_scale
        fullest = sorted(tiles, key=lambda tile: -tile.n_rows)[:_PROBE_TILES]
        scales = []
        for tile in fullest:
            params = self._tile_parameters(estimator, tile, seeds[tile.index])
            if params is None:
                continue
            scales.append(
                self._weight_scale_for(
                    _sample_data(data, tile),
                    params,
                    estimator.fit_intercept,
                    fits_served=len(tiles),
                )
            )
        return float(np.median(scales)) if scales else "auto"

    def _fit_tile(self, estimator, data, tile, seed, weight_scale):
        """A tile's model from the rows of its support (numpy data)."""
        params = self._tile_parameters(estimator, tile, seed)
        if params is None:
            return None
        sample = _sample_data(data, tile)
        if weight_scale == "auto":
            weight_scale = self._weight_scale_for(
                sample, params, estimator.fit_intercept
            )
        mapping = self._mapping_for(sample, params, weight_scale=weight_scale)
        X, Y, sample_weight = data.rows(tile.rows)
        y_offset, s_offset = self._references(sample, mapping)
        (stats,) = sufficient_stats(
            feature_map_of(mapping),
            X,
            Y,
            sample_weight,
            y_offset=y_offset,
            s_offset=s_offset,
            **self._engine_parameters(),
        )
        return self._tile_model(
            estimator,
            params["n_components"],
            mapping,
            stats,
            tile,
            seed,
            data.single_target,
            sample,
        )

    def _tile_model(
        self, estimator, n_components, mapping, stats, tile, seed, single_target, sample
    ):
        """The tile's RMRegressor, solved from its statistics through the
        hook; an "auto" penalty cross-validated on its rows when they are
        few (all in the sample), else by GCV."""
        model = clone(estimator).set_params(
            n_components=n_components,
            input_bounds=tile.support,
            random_state=seed,
            n_jobs=1,
        )
        rows = {}
        if tile.n_rows == sample.n_samples:
            Y = sample.Y[:, 0] if single_target else sample.Y
            rows = {"X": sample.X, "y": Y, "sample_weight": sample.sample_weight}
        return model.fit_mapped(
            mapping,
            stats,
            domain=Domain(sample.box),
            single_target=single_target,
            **rows,
        )

    def _in_parallel(self, function, arguments):
        """``function(*args)`` for each of ``arguments``, tiles on threads,
        BLAS on one thread in each."""
        # A tile's matrices are small: BLAS threads cost more than they give
        # (a 2000 x 2000 Cholesky took 16 times longer on two BLAS threads
        # than on one, on the busy 2 cores; the DEM's 64 tiles fitted in 9.7 s
        # instead of 44 s), so
        # BLAS has one thread even when the tiles run one after another.
        n_threads = thread_count(self.n_jobs, len(arguments))
        with single_threaded_blas():
            return map_in_threads(lambda args: function(*args), arguments, n_threads)

    # -- public API -----------------------------------------------------------

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y, sample_weight=None):
        """Cut the data's bounding box into tiles and fit a model on each.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training coordinates (float32 input is mapped in float32).
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Target values.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the samples.

        Returns
        -------
        self : object
            Fitted estimator.
        """
        estimator = self._checked_estimator()
        data = self._validate_training(X, y, sample_weight, reset=True)
        params = self._fit_mapping_parameters()
        rng = check_random_state(params["random_state"])
        domain = self._domain_for(data)
        top = sum(block_sizes(estimator.n_components))
        tiling = self._tiling_for(
            data.box, np.count_nonzero(data.sample_weight), domain.coverage, top
        )
        sample_size = _SAMPLE_ROWS_PER_FEATURE * top
        tiles = self._tiles_of(data, tiling, int(rng.randint(_MAX_SEED)), sample_size)
        seeds = rng.randint(_MAX_SEED, size=tiling.n_tiles + 1)
        flat = {index: k for k, index in enumerate(tiling.indices())}
        tile_seeds = {tile.index: int(seeds[flat[tile.index]]) for tile in tiles}
        weight_scale = self._shared_scale(estimator, data, tiles, tile_seeds)
        report_step(f"fitting {len(tiles)} tiles")
        fitted = self._in_parallel(
            self._fit_tile,
            [
                (estimator, data, tile, tile_seeds[tile.index], weight_scale)
                for tile in tiles
            ],
        )
        models = [None] * tiling.n_tiles
        for tile, model in zip(tiles, fitted, strict=True):
            models[flat[tile.index]] = model
        coarse = None
        if any(model is None for model in models):
            # Also the whole model of data too small for one tile of its own.
            coarse = clone(estimator).set_params(random_state=int(seeds[-1]))
            X_all, Y_all, w_all = data.rows(slice(None))
            coarse.fit(X_all, Y_all[:, 0] if data.single_target else Y_all, w_all)
        self.tiling_ = tiling
        self.tiles_ = models
        self.coarse_ = coarse
        self._domain = domain
        self._target_shape_ = (data.single_target, data.Y.shape[1])
        self._calibration = None
        return self

    @property
    def n_tiles_(self):
        """Tiles with a model of their own."""
        check_is_fitted(self)
        return sum(model is not None for model in self.tiles_)

    @property
    def n_coefficients_(self):
        """Coefficients of all the models, the coarse one included."""
        check_is_fitted(self)
        models = [m for m in (*self.tiles_, self.coarse_) if m is not None]
        return int(sum(np.size(model.coef_) for model in models))

    @property
    def domain_(self):
        """The training data's bounding box, shape (n_features, 2)."""
        check_is_fitted(self)
        return self._domain.box

    def compact(self):
        """Drop what only continuing the fit needs, from every model.

        Returns
        -------
        self : object
            The same estimator, compact.
        """
        check_is_fitted(self)
        for model in (*self.tiles_, self.coarse_):
            if model is not None:
                model.compact()
        return self

    # -- what prediction needs (PredictsRows) -------------------------------

    def _target_shape(self):
        return self._target_shape_

    def _training_domain(self):
        return self._domain

    def _models(self):
        """Each tile's model, the coarse one for those without their own."""
        return [self.coarse_ if model is None else model for model in self.tiles_]

    def _row_predictors(self, return_std):
        def predict_mean(X):
            return self._blend(X, return_std=False)[0]

        def predict_std(X):
            return np.sqrt(self._blend(X, return_std=True)[1])

        return predict_mean, predict_std if return_std else None

    def _blend(self, X, *, return_std):
        """``Σ_t w_t f_t`` at validated rows, (n, T), and with ``return_std``
        the blended predictive variance ``Σ_t w_t σ_t²``."""
        _, n_targets = self._target_shape_
        mean = np.zeros((X.shape[0], n_targets))
        variance = np.zeros_like(mean) if return_std else None
        per_tile = [
            (model, rows, w)
            for model, (_, rows, w) in zip(
                self._models(), self._all_tiles(X), strict=True
            )
            if rows.size
        ]
        with warnings.catch_warnings():
            # The tiles' models predict near their edges, inside the domain.
            warnings.simplefilter("ignore", OutsideDomainWarning)
            results = self._in_parallel(
                _predict_tile,
                [(model, X[rows], return_std) for model, rows, _ in per_tile],
            )
        for (_, rows, w), (tile_mean, tile_std) in zip(per_tile, results, strict=True):
            mean[rows] += w[:, None] * tile_mean
            if return_std:
                variance[rows] += w[:, None] * tile_std**2
        return mean.astype(X.dtype, copy=False), variance

    def _all_tiles(self, X):
        """``(index, rows, weights)`` of every tile, rows possibly none."""
        found = {index: (rows, w) for index, rows, w in self.tiling_.tiles_of(X)}
        empty = (np.empty(0, dtype=np.intp), np.empty(0))
        return [(index, *found.get(index, empty)) for index in self.tiling_.indices()]

    def _grid_values(self, xs, ys, return_std):
        _, n_targets = self._target_shape_
        grid = np.zeros((n_targets, ys.size, xs.size))
        variance = np.zeros_like(grid) if return_std else None
        wx = self.tiling_.axis_weights(0, xs)
        wy = self.tiling_.axis_weights(1, ys)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutsideDomainWarning)
            for model, (i, j) in zip(
                self._models(), self.tiling_.indices(), strict=True
            ):
                columns, rows = (
                    np.flatnonzero(wx[:, i] > 0),
                    np.flatnonzero(wy[:, j] > 0),
                )
                if not columns.size or not rows.size:
                    continue
                values = model.predict_grid(
                    xs[columns], ys[rows], return_std=return_std
                )
                values = values if return_std else (values, None)
                weight = wy[rows, j][:, None] * wx[columns, i][None, :]
                block = np.ix_(np.arange(n_targets), rows, columns)
                grid[block] += weight * values[0].reshape(
                    n_targets, rows.size, columns.size
                )
                if return_std:
                    variance[block] += (
                        weight
                        * values[1].reshape(n_targets, rows.size, columns.size) ** 2
                    )
        return grid, None if variance is None else np.sqrt(variance)

    # -- calibration (CalibratesPredictions) ---------------------------------

    def _uncertainty_calibration(self):
        return self.__dict__.get("_calibration")

    def _set_uncertainty_calibration(self, calibration):
        self._calibration = calibration

    def _held_out_predictions(self, data, plan, rows):
        """Each held-out set's tiled model at its rows, as :meth:`predict`
        blends the tiles' models: every model (a tile's, or the coarse one
        for the tiles without) sums the statistics of its training rows per
        group of ``plan`` in one labelled pass, and solves each held-out
        set's model from its totals minus the groups the set leaves out,
        with its own penalty; the posterior variances are blended likewise."""
        # The tiled fit holds its rows in memory; so does its calibration.
        X, Y, weight = data.rows(slice(None))
        # A compact model has no statistics: no posterior (stats_ says why).
        with_posterior = all(
            hasattr(model, "stats_")
            for model in (*self.tiles_, self.coarse_)
            if model is not None
        )
        per_set = [self._all_tiles(X_set) for X_set in rows]
        jobs, served = [], []
        supports = {
            index: tile_rows for index, tile_rows, _ in self.tiling_.tiles_of(X)
        }
        for t, (index, model) in enumerate(
            zip(self.tiling_.indices(), self.tiles_, strict=True)
        ):
            at = [tiles[t][1] for tiles in per_set]
            if model is not None and any(r.size for r in at):
                served.append((t,))
                jobs.append((model, supports[index], at))
        # The coarse model, at the rows of every tile without a model.
        coarse_tiles = [t for t, model in enumerate(self.tiles_) if model is None]
        if coarse_tiles:
            at = [
                np.unique(np.concatenate([tiles[t][1] for t in coarse_tiles]))
                for tiles in per_set
            ]
            served.append(tuple(coarse_tiles))
            jobs.append((self.coarse_, slice(None), at))
        results = self._in_parallel(
            _held_out_of_model,
            [
                (
                    model,
                    (X[train], Y[train], weight[train], plan.labels[train]),
                    plan,
                    [X_set[r] for X_set, r in zip(rows, at, strict=True)],
                    with_posterior,
                    self._engine_parameters(),
                )
                for model, train, at in jobs
            ],
        )
        _, n_targets = self._target_shape_
        means = [np.zeros((len(X_set), n_targets)) for X_set in rows]
        variances = [np.zeros_like(mean) for mean in means]
        for tiles, (_, _, at), (predictions, stds) in zip(
            served, jobs, results, strict=True
        ):
            for k, tiles_of_set in enumerate(per_set):
                for t in tiles:
                    _, tile_rows, w = tiles_of_set[t]
                    position = np.searchsorted(at[k], tile_rows)
                    means[k][tile_rows] += w[:, None] * predictions[k][position]
                    if with_posterior:
                        variances[k][tile_rows] += w[:, None] * stds[k][position] ** 2
        return means, [np.sqrt(v) for v in variances] if with_posterior else None


def _counts_within(width, side, n_tiles):
    """Tiles per column of sides about ``side`` whose number is at most
    ``n_tiles`` (the coefficient budget): the floor of each count, then one
    more along the column of the longest tiles while the budget allows."""
    counts = np.array(
        [max(1, int(w // s)) if w > 0 else 1 for w, s in zip(width, side, strict=True)]
    )
    while np.prod(counts) > max(n_tiles, 1):
        # Scattered data covers less of the box than its occupied cells say.
        counts[int(np.argmax(counts))] -= 1
    while True:
        longest = int(np.argmax(np.where(width > 0, width / counts, 0.0)))
        grown = counts.copy()
        grown[longest] += 1
        if width[longest] <= 0 or np.prod(grown) > n_tiles:
            return [int(c) for c in counts]
        counts = grown


def _held_out_of_model(model, training, plan, rows, with_posterior, engine):
    """``(predictions, stds)`` of each held-out set's model of a fitted
    RMRegressor at its rows ``rows``: its training rows ``training``,
    ``(X, Y, sample_weight, labels)``, summed per group of ``plan`` under
    its mapping, and each set's model solved from them with its penalty
    (see :func:`~rmr_sklearn._calibration.held_out_predictions`)."""
    X, Y, sample_weight, labels = training
    feature_map = feature_map_of(model.mapping_)
    y_offset, s_offset = held_out_references(
        model.solver,
        model.stats_ if with_posterior else None,
        model.intercept_,
        feature_map.n_components,
        plan,
    )
    group_stats = sufficient_stats(
        feature_map,
        X,
        Y,
        sample_weight,
        labels,
        y_offset=y_offset,
        s_offset=s_offset,
        n_groups=plan.n_groups,
        **engine,
    )
    settings = {
        "alpha": model.alpha_,
        "solver": model.solver,
        "fit_intercept": model.fit_intercept,
        "penalty_weights": penalty_weights_of(model.get_params(deep=False)),
    }
    return held_out_predictions(
        feature_map, group_stats, plan, rows, settings, with_posterior
    )


def _predict_tile(model, X, return_std):
    """A tile's (mean, std) at its rows, each (n, T)."""
    result = model.predict(X, return_std=return_std)
    mean, std = result if return_std else (result, None)
    mean = mean.reshape(X.shape[0], -1)
    return mean, None if std is None else std.reshape(X.shape[0], -1)


def _sample_data(data, tile):
    """The training data of a tile's sample, with its moments; its weight is
    the tile's (weights count as repeated rows, as everywhere)."""
    X, Y, sample_weight = data.rows(tile.sample)
    sample = TrainingData(X, Y, sample_weight, data.single_target, is_dask=False)
    sample.x_mean, sample.x_scale = weighted_mean_and_scale(X, sample_weight)
    sample.y_mean = np.average(Y, axis=0, weights=sample_weight)
    sample.sum_w = tile.sum_w
    sample.box = bounding_box(X)
    return sample


def _bottom_rows(rows, seed, size):
    """The ``size`` rows of ``rows`` whose hash of their position is smallest
    (all of them when they are fewer): a sample that does not depend on how
    the rows are chunked."""
    if rows.size <= size:
        return rows
    return np.sort(rows[np.argsort(_row_hash(rows, seed), kind="stable")[:size]])


def _row_hash(rows, seed):
    """A seeded hash of row positions (splitmix64)."""
    with np.errstate(over="ignore"):
        z = rows.astype(np.uint64) + np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        return z ^ (z >> np.uint64(31))
