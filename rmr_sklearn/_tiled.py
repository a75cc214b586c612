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

import functools
import warnings
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, MultiOutputMixin, RegressorMixin, clone
from sklearn.utils import check_random_state
from sklearn.utils.validation import check_is_fitted

from rmr_sklearn._base import RMRBase, engine_parameters
from rmr_sklearn._compat import (
    HasMethods,
    Interval,
    StrOptions,
    fit_context,
    validate_params,
)
from rmr_sklearn._domain import FAR_OUTSIDE, Domain, merge_boxes
from rmr_sklearn._hole_fill import fill_holes
from rmr_sklearn._mapping import (
    MAPPING_DEFAULTS,
    block_sizes,
    bounds_mean_and_scale,
    feature_map_of,
    fitted_mapping,
    scale_from_variance,
)
from rmr_sklearn._progress import report_step
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn._stats import gram_bytes
from rmr_sklearn._tile_rows import (
    Tile,
    TileBuild,
    TilePlan,
    TileRows,
    TileStream,
    add_tile_stats,
    batch_rows,
    batch_tiles,
    bottom_rows,
    chunk_tile_stats,
    counts_within,
    offsets,
    positive_rows,
    rows_stats,
    sample_data,
    search_sample,
    target_columns,
    tile_data,
)
from rmr_sklearn._tiled_blend import BlendsTiles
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


def _tiles_step(n_built, n_continued):
    """The progress step of a batch's tiles: those fitted, those continued."""
    parts = [f"fitting {n_built} tiles"] if n_built else []
    if n_continued:
        more = "more" if n_built else "tiles"
        parts.append(f"adding the batch to {n_continued} {more}")
    return ", ".join(parts)


def _with_flat_columns_widened(box):
    """``box`` with each column the rows do not vary in (points on a line, a
    constant third column) widened to the box of a unit-variance column about
    its value, ``2 sqrt(3)`` wide: a tile's support must have min < max, and
    such a column standardises with scale 1, as in a one-model fit
    (:func:`~rmr_sklearn._mapping.scale_from_variance`)."""
    centre = box.mean(axis=1)
    scale = scale_from_variance(centre, (box[:, 1] - box[:, 0]) ** 2 / 12.0)
    flat = scale == 1.0
    widened = box.copy()
    widened[flat] = centre[flat, None] + np.sqrt(3.0) * np.array([-1.0, 1.0])
    return widened


class TiledRMR(BlendsTiles, RMRBase, MultiOutputMixin, RegressorMixin, BaseEstimator):
    """Random Mapping Regression on overlapping tiles, blended without seams.

    The bounding box of the training coordinates is cut into tiles; each tile
    is an :class:`RMRegressor` fitted on the rows of its support (the tile
    widened by ``overlap`` on each side), each row weighted by the tile's
    blending weight there, with its own penalty, and the prediction at x is
    ``Σ_t w_t(x) f_t(x)``: the tiles' predictions blended by weights that
    are positive only on their tile's support, sum to one everywhere and
    have continuous first derivatives (``cos²`` ramps across each overlap).
    So the model's capacity grows with the area: n_tiles times a tile's
    features, where one model's cost grows as the square of its features.

    A tile whose support holds too few rows for its features uses fewer (the
    same density of coefficients as a full tile), and with very few, the
    coarse model's prediction: an RMRegressor of the tiles' size fitted on
    all rows. For 2-d coordinates, far from the training points (in holes,
    and beyond the data's edges) a biharmonic surface through the data
    takes over from the tiles (``hole_fill``).

    Read more in the :ref:`User Guide <tiles>`.

    Parameters
    ----------
    estimator : RMRegressor, default=None
        The model of each tile; None means
        ``RMRegressor(n_components=500, sampling="halton")``.
        Its ``input_bounds``, when given, is the box the tiles cut (else the
        data's bounding box): known before the data, it fixes the tiling of a
        stream (``partial_fit``) and makes ``fit`` tile the same box. Per
        tile, ``input_bounds`` and ``random_state`` are replaced (by the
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
    overlap : float in [0, 0.5], default=0.08
        How far the supports of neighbouring tiles overlap: this share of a
        tile's side on each side of their common edge. Larger overlaps blend
        more smoothly but spread each tile's features over more area. On the
        DEM 0.08 left no tile edge in a hillshade of ``predict_grid``, at
        6.17 m RMSE (linear griddata: 6.27 m); 0.03 was more accurate
        (5.90 m) with lines along the tile edges, 0.1 less (6.34 m)
        (``benchmarks/bench_tiles.py``).
    hole_fill : {"biharmonic"} or None, default="biharmonic"
        For 2-d coordinates, how points far from the training data are
        predicted. "biharmonic": by the surface of least squared Laplacian
        through the training rows, anchored per cell of the coverage raster
        (cells of about a point spacing), which takes over from the tiles
        between 0.75 and 2 point spacings from the nearest training point (a
        smooth step). Inside a hole the tiles' random features follow no
        data: in ``benchmarks/bench_hole_fill.py`` the fill took the DEM's
        holes from 65.8, 270 and 318 m RMSE to 29.3, 39.9 and 174 m, and
        lost where the tiles carried the terrain's structure into a hole
        (6.57 to 16.1 m). None: the tiles predict everywhere. Inputs that are
        not 2-d have no fill.
    n_jobs : int, default=None
        Tiles fitted and evaluated on this many threads (each tile's engine
        runs on one). None means as many as BLAS has (the cores, or the
        limit of ``threadpoolctl.threadpool_limits`` or ``OMP_NUM_THREADS``),
        or a :obj:`joblib.parallel_config` context's n_jobs where that is
        more; -1 means all cores. A tile's result does not depend on it.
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
    hole_fill_ : HoleFill or None
        The fill far from the data (``hole_fill``): its values on a raster,
        the cells holding data and the distances where it takes over; None
        without a fill (``hole_fill=None``, inputs not 2-d, or data in every
        cell of the coverage raster).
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
    average), weighted by the tile's blending weight (so a row's weights
    over the tiles add up to its sample weight; the blend's squared error is
    at most the weighted sum of the tiles' that they minimise), with the
    tile's own mapping, standardised by the tile's support. An "auto" weight
    scale is searched on the three fullest tiles (from their rows' own total
    weight) and their median serves all; an "auto" penalty is each tile's
    own, chosen from its rows as :class:`RMRegressor` chooses it.

    ``partial_fit`` is exact: the first batch fixes the tiling (over the
    estimator's ``input_bounds``, else the batch's box; with
    ``tile_size="auto"`` from the batch's number of rows, so give a
    ``tile_size`` to a long stream) and the seeds; each batch's rows go to
    the tiles they touch. A tile keeps its rows while it has fewer than
    ``3 * n_components`` (at most that many rows a tile) and is built again
    from them at each batch, as ``fit`` builds it; once full, its mapping
    and "auto" weight scale are those of the batch that filled it, and it
    continues from its statistics (an "auto" penalty chosen again by GCV).
    So with ``input_bounds`` and a numeric ``weight_scale`` and ``alpha``,
    batches give the model of one ``fit`` on all of them, to rounding. The
    shared "auto" weight scale is fixed by the first batch that fills a
    tile. Rows outside a tiling fixed by the first batch are fitted by the
    edge tiles (whose weights reach to infinity), with a warning. The hole
    fill's cell sums are added batch by batch too, on the coverage raster of
    the batches so far (when a batch widens the box, each cell's sums move
    to the new raster's cell holding its centre, as its coverage does); the
    first batch decides whether there is a fill.

    Dask arrays are fitted chunk by chunk on the workers: each chunk's rows
    are routed to their tiles, whose counts, boxes and samples (the same
    rows as for numpy) and then statistics are tree-summed; only the
    samples and the M x M sums reach the client. The model equals the numpy
    one to rounding.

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

    A stream, its tiling fixed up front by the tile model's ``input_bounds``:

    >>> tile = RMRegressor(
    ...     n_components=200, input_bounds=[[0, 10], [0, 10]], random_state=0
    ... )
    >>> stream = TiledRMR(tile, tile_size=5.0, random_state=0)
    >>> for batch in np.array_split(np.arange(3000), 3):
    ...     stream = stream.partial_fit(X[batch], y[batch])
    >>> bool(stream.score(X, y) > 0.99)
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
        "hole_fill": [StrOptions({"biharmonic"}), None],
        "n_jobs": [Integral, None],
        "random_state": ["random_state"],
    }

    def __init__(
        self,
        estimator=None,
        *,
        tile_size="auto",
        overlap=0.08,
        hole_fill="biharmonic",
        n_jobs=None,
        random_state=None,
    ):
        self.estimator = estimator
        self.tile_size = tile_size
        self.overlap = overlap
        self.hole_fill = hole_fill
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

    def _tiling_box(self, estimator, data):
        """The box the tiles cut: the estimator's ``input_bounds`` when
        given (known before the data, as a stream needs), else the data's."""
        if estimator.input_bounds is None:
            return _with_flat_columns_widened(data.box)
        bounds_mean_and_scale(estimator.input_bounds, self.n_features_in_)
        return np.asarray(estimator.input_bounds, dtype=np.float64)

    def _raster_box(self, box):
        # With input_bounds, the coverage raster (and the hole fill solved on
        # it) is laid over them from the first batch, as the tiles are, so
        # that a stream's fill is one fit's: relaid over each batch's merged
        # box, 6 batches differed from one fit by 0.0102 (of a range of 4.1).
        bounds = self._get_estimator().input_bounds
        if bounds is None:
            return box
        return merge_boxes(np.asarray(bounds, dtype=np.float64), box)

    def _tiling_for(self, box, data_box, n_rows, coverage, n_components):
        """The tiles over ``box`` (see ``tile_size``), for data of box
        ``data_box`` and ``coverage`` with ``n_rows`` weighted rows; a
        ``tile_size`` too small for them is refused unless ``n_rows`` is
        None (a stream's first batch: later ones may fill the tiles)."""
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
            data_width = data_box[:, 1] - data_box[:, 0]
            extent = np.where(width > 0, np.minimum(width, data_width), 0.0)
            occupied = float(np.prod(extent[extent > 0]))
            if coverage is not None:
                occupied *= float(coverage.occupied().mean())
            side = np.full(
                n_features,
                (occupied / n_tiles) ** (1 / max(1, np.count_nonzero(extent))),
            )
            return Tiling.over(box, counts_within(width, side, n_tiles), self.overlap)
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
        if n_rows is not None and np.prod(np.asarray(counts, dtype=np.float64)) > max(
            1, n_rows / (_POINTS_PER_COEFFICIENT * _MIN_FEATURES)
        ):
            raise ValueError(
                f"tile_size={self.tile_size!r} cuts the data's box into "
                f"{' x '.join(map(str, counts))} tiles for {n_rows} rows: fewer "
                f"than {_POINTS_PER_COEFFICIENT * _MIN_FEATURES} points a tile, "
                "too few for a model of each. Use a larger tile_size, or 'auto'."
            )
        return Tiling.over(box, counts, self.overlap)

    def _start(self, estimator, data, *, known_rows):
        """What the first batch fixes: the tiling (``known_rows``: the
        batch is all the data, whose number of rows may refuse a
        ``tile_size``), the seeds, the training domain."""
        params = self._fit_mapping_parameters()
        rng = check_random_state(params["random_state"])
        domain = self._domain_for(data)
        n_rows = int(round(positive_rows(data)))
        tiling = self._tiling_for(
            self._tiling_box(estimator, data),
            data.box,
            n_rows if known_rows or isinstance(self.tile_size, str) else None,
            domain.coverage,
            sum(block_sizes(estimator.n_components)),
        )
        hash_seed = int(rng.randint(_MAX_SEED))
        seeds = rng.randint(_MAX_SEED, size=tiling.n_tiles + 1)
        self.tiling_ = tiling
        self.tiles_ = [None] * tiling.n_tiles
        self.coarse_ = None
        self._domain = domain
        self._cell_sums = None
        self.hole_fill_ = None
        self._target_shape_ = (data.single_target, target_columns(data))
        none = TileRows.none(self.n_features_in_, target_columns(data), data.X.dtype)
        self._stream = TileStream(0, hash_seed, seeds, "auto", [none] * tiling.n_tiles)

    def _batch_stats(self, data, requests):
        """The statistics of the batch's rows in each tile of ``requests``
        (a list of ``(tile, feature_map, y_offset, s_offset)``), by tile
        index: numpy rows on threads, dask rows chunk by chunk."""
        if not requests:
            return {}
        engine = self._engine_parameters()
        if not data.is_dask:
            stats = self._in_parallel(
                rows_stats,
                [(*tile_data(data, tile), rest, engine) for tile, *rest in requests],
            )
            return {
                tile.index: s for (tile, *_), s in zip(requests, stats, strict=True)
            }
        from rmr_sklearn._dask import dask_reduce

        # Each chunk's part holds the statistics of each requested tile its
        # rows touch, n_touched x (M² + M (T + 1)) doubles: 2 MB a tile at
        # M = 500, so a chunk of rows spread over the whole box of 64 tiles
        # sends 128 MB to the tree sum (spatially sorted chunks touch few).
        wanted = {tile.index: tuple(rest) for tile, *rest in requests}
        return dask_reduce(
            data.X,
            data.Y,
            data.sample_weight,
            self._chunk_validator(),
            functools.partial(chunk_tile_stats, self.tiling_, wanted, engine),
            add_tile_stats,
        )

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

    def _shared_scale(self, estimator, builds):
        """The weight scale of the tiles built from this batch: the
        estimator's; for "auto" the one fixed by an earlier batch, else the
        median of the scales searched on the fullest tiles built (at most
        ``_PROBE_TILES``), each search given the budget of the tiles it
        serves, fixed for later batches once searched on a tile of its full
        features. Tiles of one size standardised by their supports share
        their best scale (on the DEM's 64 tiles, within a sqrt(2) step: 0.75
        to 0.8 n_components**(1/d)), and one search at full size chooses it
        better than one per tile on a share of its rows and features."""
        stream = self._stream
        if estimator.weight_scale != "auto" or stream.weight_scale != "auto":
            return (
                stream.weight_scale
                if estimator.weight_scale == "auto"
                else estimator.weight_scale
            )
        fullest = sorted(builds, key=lambda build: -build.tile.n_rows)[:_PROBE_TILES]
        scales, full = [], False
        for number, build in enumerate(fullest, start=1):
            params = self._tile_parameters(estimator, build.tile, build.seed)
            if params is None:
                continue
            full = full or params["n_components"] == estimator.n_components
            scales.append(
                self._weight_scale_for(
                    search_sample(build, self.tiling_),
                    params,
                    estimator.fit_intercept,
                    fits_served=len(builds),
                    step=f"choosing the weight scale on the fullest tiles "
                    f"({number} of {len(fullest)})",
                )
            )
        if not scales:
            return "auto"
        scale = float(np.median(scales))
        if full:
            stream.weight_scale = scale
        return scale

    def _plan_tile(self, estimator, build, weight_scale):
        """A tile's mapping, the sample its choices are made on and the
        statistics of its rows known in numpy; None for a tile too sparse
        for a model of its own."""
        params = self._tile_parameters(estimator, build.tile, build.seed)
        if params is None:
            return None
        sample = sample_data(build)
        if weight_scale == "auto":
            weight_scale = self._weight_scale_for(
                search_sample(build, self.tiling_), params, estimator.fit_intercept
            )
        mapping = self._mapping_for(sample, params, weight_scale=weight_scale)
        references = self._references(sample, mapping)
        summed, stats = build.summed, None
        if summed.n_rows:
            stats = rows_stats(
                summed.X,
                summed.Y,
                summed.sample_weight,
                (feature_map_of(mapping), *references),
                self._engine_parameters(),
            )
        return TilePlan(
            build, params["n_components"], mapping, references, sample, stats
        )

    def _tile_model(self, estimator, plan, batch_stats, single_target):
        """The tile's RMRegressor, solved from its statistics through the
        hook; an "auto" penalty cross-validated on its rows when they are
        few (all in the sample), else by GCV."""
        build, sample = plan.build, plan.sample
        parts = [part for part in (plan.stats, batch_stats) if part is not None]
        stats = parts[0] if len(parts) == 1 else parts[0] + parts[1]
        model = clone(estimator).set_params(
            n_components=plan.n_components,
            input_bounds=build.tile.support,
            random_state=build.seed,
            n_jobs=1,
        )
        rows = {}
        if build.tile.n_rows == sample.n_samples:
            Y = sample.Y[:, 0] if single_target else sample.Y
            rows = {"X": sample.X, "y": Y, "sample_weight": sample.sample_weight}
        return model.fit_mapped(
            plan.mapping,
            stats,
            domain=Domain(sample.box),
            single_target=single_target,
            **rows,
        )

    def _add_batch(self, estimator, data, *, first_fit):
        """Add a batch to the tiles: each tile it touches is continued from
        its statistics (a tile of its full features), or built again from
        its rows kept so far and the batch's (a tile still short of rows,
        whose features grow with them, as ``fit`` gives them); then the
        coarse model, while some tile has none of its own."""
        stream, flat = self._stream, self._flat_indices()
        sample_size = _SAMPLE_ROWS_PER_FEATURE * sum(
            block_sizes(estimator.n_components)
        )
        tiles = batch_tiles(
            self.tiling_, self._stream, data, sample_size, self._chunk_validator()
        )
        building = [t for t in tiles if stream.kept[flat[t.index]] is not None]
        continuing = [t for t in tiles if stream.kept[flat[t.index]] is None]
        fetched = batch_rows(self.tiling_, self._stream.n_seen, data, building)
        builds = []
        for tile in building:
            k = flat[tile.index]
            kept = stream.kept[k]
            rows = kept.joined(fetched[tile.index])
            whole = Tile(
                tile.index,
                tile.support,
                None,
                None,
                kept.n_rows + tile.n_rows,
                kept.sum_w + tile.sum_w,
                tile.box if not kept.n_rows else merge_boxes(kept.box, tile.box),
                bottom_rows(rows.positions, stream.hash_seed, sample_size),
            )
            # The batch's rows are all known unless a dask tile has more
            # than its sample: those are summed chunk by chunk.
            known = fetched[tile.index].n_rows == tile.n_rows
            builds.append(
                TileBuild(
                    whole,
                    rows,
                    rows if known else kept,
                    int(stream.seeds[k]),
                    tile,
                    data.single_target,
                )
            )
        weight_scale = self._shared_scale(estimator, builds)
        report_step(_tiles_step(len(builds), len(continuing)))
        plans = self._in_parallel(
            self._plan_tile,
            [(estimator, build, weight_scale) for build in builds],
        )
        requests = [
            (tile, feature_map_of(model.mapping_), *offsets(model.stats_))
            for tile in continuing
            for model in [self.tiles_[flat[tile.index]]]
        ]
        for build, plan in zip(builds, plans, strict=True):
            if plan is not None and build.summed is not build.rows:
                requests.append(
                    (build.batch, feature_map_of(plan.mapping), *plan.references)
                )
        batch_stats = self._batch_stats(data, requests)
        single_target = data.single_target
        self._in_parallel(
            self._continue_tile,
            [(tile, batch_stats[tile.index], single_target) for tile in continuing],
        )
        models = self._in_parallel(
            self._tile_model,
            [
                (estimator, plan, batch_stats.get(plan.build.tile.index), single_target)
                for plan in plans
                if plan is not None
            ],
        )
        built = iter(models)
        for build, plan in zip(builds, plans, strict=True):
            k = flat[build.tile.index]
            if plan is not None:
                self.tiles_[k] = next(built)
            full = plan is not None and plan.n_components == estimator.n_components
            # A tile of its full features continues from its statistics; one
            # short of rows keeps them (fewer than 3 n_components) to be built
            # again with the next rows, as fit would build it.
            stream.kept[k] = None if full else build.rows
        self._add_to_coarse(estimator, data, first_fit=first_fit)
        stream.n_seen += data.n_samples
        # The calibration was of the model before this batch.
        self._calibration = None

    def _continue_tile(self, tile, batch_stats, single_target):
        """A tile of its full features, solved again with the batch's
        statistics added to its own (through the hook)."""
        model = self.tiles_[self._flat_indices()[tile.index]]
        model.fit_mapped(
            model.mapping_,
            model.stats_ + batch_stats,
            domain=Domain(merge_boxes(model.domain_, tile.box)),
            single_target=single_target,
        )

    def _add_to_coarse(self, estimator, data, *, first_fit):
        """The coarse model of all rows, kept while a tile has no model of
        its own (once every tile has one, no tile ever loses it)."""
        if all(model is not None for model in self.tiles_):
            self.coarse_ = None
            return
        X, Y, sample_weight = data.X, data.Y, data.sample_weight
        if not data.is_dask and data.single_target:
            Y = Y[:, 0]
        if self.coarse_ is None:
            # Only a first batch can leave a tile without a model.
            seed = int(self._stream.seeds[-1])
            coarse = clone(estimator).set_params(random_state=seed)
            self.coarse_ = (
                coarse.fit(X, Y, sample_weight)
                if first_fit
                else coarse.partial_fit(X, Y, sample_weight)
            )
        else:
            self.coarse_.partial_fit(X, Y, sample_weight)

    def _add_to_fill(self, data, *, first_batch):
        """Add a batch's cell sums (on the training domain's coverage raster,
        which it has joined) and solve the hole fill again. A fit's first
        batch decides whether there is a fill."""
        coverage = self._domain.coverage
        if coverage is None or (self.hole_fill is None and first_batch):
            return
        if not first_batch and self._cell_sums is None:
            return
        (sums,) = self._coverage_cell_sums(data, coverage)
        if self._cell_sums is not None:
            sums = self._cell_sums.on(coverage) + sums
        self._cell_sums = sums
        self.hole_fill_ = fill_holes(sums)

    def _flat_indices(self):
        return {index: k for k, index in enumerate(self.tiling_.indices())}

    # -- public API -----------------------------------------------------------

    @fit_context(prefer_skip_nested_validation=True)
    def fit(self, X, y, sample_weight=None):
        """Cut the data's bounding box into tiles and fit a model on each.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            Training coordinates (float32 input is mapped in float32). A
            dask array's tiles are summed chunk by chunk on the workers.
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Target values (a dask array for a dask X, or numpy).
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the samples. A row of zero weight is as
            absent (scikit-learn's convention): it is left out, of the
            automatic choices and of ``domain_`` too.

        Returns
        -------
        self : object
            Fitted estimator.
        """
        estimator = self._checked_estimator()
        data = self._validate_training(
            X, y, sample_weight, reset=True, drop_zero_weight=True
        )
        self._start(estimator, data, known_rows=True)
        self._add_batch(estimator, data, first_fit=True)
        self._add_to_fill(data, first_batch=True)
        return self

    @fit_context(prefer_skip_nested_validation=True)
    def partial_fit(self, X, y, sample_weight=None):
        """Add one batch of data to the tiles it touches, exactly.

        The first call (or ``fit``) fixes the tiling: over the estimator's
        ``input_bounds`` when given, else over the first batch's bounding
        box (and for ``tile_size="auto"`` from its number of rows). Each
        later batch's rows go to the tiles whose support they touch (rows
        outside the tiling to its edge tiles, which reach to infinity, with
        a warning), and only those tiles are solved again. A tile of its
        full features continues from its statistics, its mapping and
        "auto" weight scale those of the batch that filled it, an "auto"
        penalty chosen again by GCV; a tile with fewer than
        ``3 * n_components`` rows so far keeps them and is built again from
        them, as ``fit`` builds it; the coarse model is updated while some
        tile has no model of its own.

        Parameters
        ----------
        X : array-like or dask array of shape (n_samples, n_features)
            A batch of coordinates.
        y : array-like of shape (n_samples,) or (n_samples, n_targets)
            Its targets.
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the batch's samples; a row of zero weight
            is left out, as in ``fit``.

        Returns
        -------
        self : object
            Updated estimator.
        """
        estimator = self._checked_estimator()
        first_call = not hasattr(self, "tiling_")
        if not first_call and self._stream is None:
            raise ValueError(
                "This TiledRMR was compacted: its tiles dropped the statistics "
                "and rows that partial_fit adds to, so it cannot continue the "
                "fit exactly. Call partial_fit before compact(), or fit it "
                "again on all the data."
            )
        data = self._validate_training(
            X, y, sample_weight, reset=first_call, drop_zero_weight=True
        )
        if first_call:
            self._start(estimator, data, known_rows=False)
            self._add_batch(estimator, data, first_fit=False)
            self._add_to_fill(data, first_batch=True)
            return self
        domain = self._checked_continuation(data)
        self._add_batch(estimator, data, first_fit=False)
        self._domain = domain
        self._add_to_fill(data, first_batch=False)
        return self

    def _checked_continuation(self, data):
        """The training domain with a batch that continues the fit, or the
        error that it cannot; a warning for rows outside the tiling."""
        single_target, n_targets = self._target_shape_
        if (data.single_target, target_columns(data)) != (single_target, n_targets):
            fitted = "1-d y" if single_target else f"y of {n_targets} columns"
            columns = target_columns(data)
            given = "1-d y" if data.single_target else f"y of {columns} columns"
            raise ValueError(
                f"This TiledRMR was fitted with {fitted} but partial_fit got "
                f"{given}; pass y of the same shape as in the first fit."
            )
        domain = self._domain_for(data, previous=self._domain)
        low = np.array([edges[0] for edges in self.tiling_.edges])
        high = np.array([edges[-1] for edges in self.tiling_.edges])
        # A random batch's box differs from the first's by a hair: only rows
        # well out (as predictions far outside the domain) are worth a word.
        margin = FAR_OUTSIDE * (high - low)
        outside = (data.box[:, 0] < low - margin) | (data.box[:, 1] > high + margin)
        if np.any(outside):
            warnings.warn(
                f"This partial_fit batch has rows outside the tiles that the "
                f"first batch fixed, in column(s) {np.flatnonzero(outside).tolist()}; "
                "the edge tiles fit them, with features spread over their own "
                "support only. Pass input_bounds (the extent of all the data) "
                "to the estimator to fix the tiles up front.",
                UserWarning,
                stacklevel=4,
            )
        return domain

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

    def _tiles_compact(self):
        return self._stream is None

    def compact(self):
        """Drop what only continuing the fit needs, from every model: the
        tiles' statistics and the rows kept for the tiles short of rows.

        Returns
        -------
        self : object
            The same estimator, compact.
        """
        check_is_fitted(self)
        self._warn_if_compact_breaks_calibration()
        for model in (*self.tiles_, self.coarse_):
            if model is not None:
                model.compact()
        # The rows kept for the tiles short of rows go too, and the hole
        # fill's sums: partial_fit cannot continue a compact model.
        self._stream = None
        self._cell_sums = None
        return self
