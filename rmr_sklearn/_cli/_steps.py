"""The steps that several commands take: checking paths, reading points,
loading a model, building the regressor."""

import os
import tempfile
from pathlib import Path

import numpy as np
from sklearn.exceptions import NotFittedError
from sklearn.utils.validation import check_is_fitted

from rmr_sklearn._base import RMRBase
from rmr_sklearn._cli._errors import UsageError
from rmr_sklearn._mapping import MAPPING_DEFAULTS
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn._tiled import TILE_COMPONENTS
from rmr_sklearn.io import load_model, read_points

_GLOBAL_COMPONENTS = MAPPING_DEFAULTS["n_components"]

MODEL_SUFFIXES = (".skops", ".pkl", ".pickle")
_PICKLE_SUFFIXES = (".pkl", ".pickle")
_TEXT_POINT_SUFFIXES = (".xyz", ".txt", ".csv")


def regressor(args, **params):
    """The model of a command's model options: an RMRegressor of
    ``--n-components``, ``--weight-scale`` and ``--alpha`` (its threads, seed
    and ``params``), or with ``--tiled`` a TiledRMR of such models, Halton
    draws and 500 features each by default."""
    if not getattr(args, "tiled", False):
        return RMRegressor(
            n_components=_n_components(args, _GLOBAL_COMPONENTS),
            weight_scale=args.weight_scale,
            alpha=args.alpha,
            n_jobs=args.n_jobs,
            random_state=args.seed,
            **params,
        )
    from rmr_sklearn._tiled import TiledRMR

    tile = RMRegressor(
        n_components=_n_components(args, TILE_COMPONENTS),
        weight_scale=args.weight_scale,
        alpha=args.alpha,
        **{"sampling": "halton", **params},
    )
    return TiledRMR(
        tile,
        tile_size="auto" if args.tile_size is None else args.tile_size,
        n_jobs=args.n_jobs,
        random_state=args.seed,
    )


def check_model_options(args):
    """Refuse options that the model the command fits would ignore."""
    tiled, fill_holes = args.tiled, getattr(args, "fill_holes", False)
    if tiled and fill_holes:
        raise UsageError(
            "--fill-holes fits one RMRegressorCV over the whole domain and "
            "--tiled a TiledRMR: choose one (drop --tiled, or --fill-holes)."
        )
    if args.tile_size is not None and not tiled:
        raise UsageError(
            "--tile-size sets the tiles of a --tiled model; add --tiled, or drop "
            "--tile-size."
        )
    if getattr(args, "block_size", None) is not None and not fill_holes:
        raise UsageError(
            "--block-size sets the spatial blocks of --fill-holes; add "
            "--fill-holes, or drop --block-size."
        )


def _n_components(args, default):
    """``--n-components``, or ``default`` when it is not given."""
    return default if args.n_components is None else args.n_components


def predicting_models(model):
    """The RMRegressors that predict for a TiledRMR: its tiles' own, or, when
    no tile had points enough for one, its coarse model alone."""
    own = [tile for tile in model.tiles_ if tile is not None]
    return own or [model.coarse_]


def model_summary(model):
    """One line naming a fitted model and what it chose."""
    if hasattr(model, "tiling_"):
        shape = " x ".join(str(n) for n in model.tiling_.shape)
        scales = {round(tile.weight_scale_, 4) for tile in predicting_models(model)}
        whose = "" if model.n_tiles_ else " (the coarse model's)"
        return (
            f"TiledRMR: {shape} tiles, {model.n_tiles_} with a model of their own, "
            f"{model.n_coefficients_} coefficients, weight_scale "
            f"{', '.join(f'{s:.4g}' for s in sorted(scales))}{whose}"
        )
    return (
        f"RMRegressor(n_components={model.mapping_.weights_.shape[0]}, "
        f"weight_scale={model.weight_scale_:.4g}, alpha={model.alpha_:.4g})"
    )


def hole_filler(args, points):
    """``rmr fit --fill-holes``: the user guide's recipe for filling holes,
    an RMRegressorCV over a coarse and a fine block of features scored on
    spatial blocks held out whole (``--block-size``), among the candidates
    within ``gap_tolerance`` of the best at random gaps."""
    from rmr_sklearn._choosing.splitters import BlockKFold
    from rmr_sklearn._cv import RMRegressorCV

    block = args.block_size
    if block is None:
        block = float(np.ptp(points.X, axis=0).max()) / 8
    n_components = _n_components(args, _GLOBAL_COMPONENTS)
    coarse = max(1, n_components // 4)
    return RMRegressorCV(
        n_components=[(coarse, n_components - coarse)],
        weight_distribution="normal",
        cv=BlockKFold(spacing=block, test_blocks="interior", random_state=args.seed),
        algorithm=args.algorithm,
        n_jobs=args.n_jobs,
        random_state=args.seed,
    )


def point_spacing(X, *, n_queries=10_000, seed=0):
    """The median distance from a point of X to its nearest neighbour, from
    at most ``n_queries`` of them."""
    from scipy.spatial import cKDTree

    rng = np.random.RandomState(seed)
    queries = X if len(X) <= n_queries else X[rng.choice(len(X), n_queries, False)]
    distance = cKDTree(X).query(queries, k=2)[0][:, 1]
    distance = distance[distance > 0]  # repeated points
    return float(np.median(distance)) if distance.size else None


def check_suffix(path, suffixes, what):
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        raise UsageError(
            f"{str(path)!r} has the extension {suffix or '(none)'!r}; {what} must "
            f"end in {', '.join(suffixes[:-1])} or {suffixes[-1]}."
        )


def check_outputs(outputs, inputs, *, force):
    """Refuse, before any work, to write into a missing folder or one that
    takes no new file, over one of the command's inputs, or over an existing
    file without ``force`` (``--force``)."""
    for output in outputs:
        folder = Path(output).resolve().parent
        if not folder.is_dir():
            raise UsageError(
                f"cannot write {str(output)!r}: there is no folder {str(folder)!r}."
            )
        _check_writable(output, folder)
        for source in inputs:
            if _same_file(output, source):
                raise UsageError(
                    f"{str(output)!r} is the input {str(source)!r}: writing it "
                    "would destroy what the command reads; choose another output."
                )
        if os.path.lexists(output) and not force:
            raise UsageError(
                f"{str(output)!r} exists; pass --force to replace it, or choose "
                "another output."
            )


def _check_writable(output, folder):
    """Whether ``folder`` takes a new file, as the safe write of ``output``
    needs (a temporary file beside it, then renamed): found before a long
    fit rather than after it."""
    try:
        descriptor, probe = tempfile.mkstemp(prefix=".rmr-", dir=folder)
    except OSError as exc:
        raise UsageError(
            f"cannot write {str(output)!r}: the folder {str(folder)!r} takes no "
            f"new file ({exc.strerror}); choose another output folder."
        ) from None
    os.close(descriptor)
    os.unlink(probe)


def _same_file(a, b):
    try:
        return os.path.samefile(a, b)  # also through links
    except OSError:  # one of them is not there (yet)
        return os.path.realpath(a) == os.path.realpath(b)


def read(args, path, *, z_optional=False):
    """The point file ``path``, read with the command's reading options; a
    text file without z too with ``z_optional`` (its z NaN)."""
    kwargs = {"drop_nan": args.drop_nan}
    is_text = Path(path).suffix.lower() in _TEXT_POINT_SUFFIXES
    if args.columns is not None:
        if not is_text:
            raise UsageError(
                "--columns applies to text point files "
                f"({', '.join(_TEXT_POINT_SUFFIXES)}); {path!r} is not one."
            )
        kwargs["columns"] = args.columns  # how many, the reader checks
    if z_optional and is_text:
        kwargs["z_optional"] = True
    return read_points(path, **kwargs)


def load(path, *, allow_pickle):
    """A fitted rmr_sklearn model from a model file; a pickle only when
    ``allow_pickle`` (``--allow-pickle``)."""
    check_suffix(path, MODEL_SUFFIXES, "a model file")
    if Path(path).suffix.lower() in _PICKLE_SUFFIXES and not allow_pickle:
        raise UsageError(
            f"{path} is a pickle, and loading a pickle runs code from the file; "
            "pass --allow-pickle if you trust its source, or use a .skops model "
            "(skops' safe format: rmr fit POINTS -o MODEL.skops)."
        )
    model = load_model(path)
    if not isinstance(model, RMRBase):
        raise UsageError(
            f"{path} holds a {type(model).__name__}, not an rmr_sklearn model "
            "(RMRegressor, RMRegressorCV, BaggedRMR or TiledRMR)."
        )
    try:
        check_is_fitted(model)
    except NotFittedError:
        raise UsageError(f"{path} holds an unfitted {type(model).__name__}.") from None
    return model


def is_compact(model):
    """Whether ``model`` is a closed-form model whose statistics compact()
    dropped (for a tiled model: a tile's)."""
    if hasattr(model, "tiles_"):
        return any(is_compact(tile) for tile in model.tiles_ if tile is not None)
    if getattr(model, "solver", None) == "sgd":
        return False
    return not hasattr(model, "stats_")  # a property that raises when dropped


def check_std(model, path):
    """Refuse --std for a model that cannot give one: a compact model, unless
    a calibration made after compact() gives it from the distance alone
    (asked of it at one point, the domain's centre)."""
    if not is_compact(model):
        return
    centre = np.asarray(model.domain_, dtype=np.float64).mean(axis=1)[None, :]
    try:
        model.predict(centre, return_std=True)
    except ValueError:
        raise UsageError(
            f"{path} is a compact model (rmr fit's default): it has none of the "
            "statistics that --std needs; refit it with rmr fit --keep-stats "
            "(or --calibrate)."
        ) from None


def std_kind(model):
    """What the std of ``model`` is, for the summaries of --std and info."""
    if getattr(model, "is_calibrated", False):
        return "calibrated out of sample (rmr fit --calibrate)"
    return (
        "the posterior's, not calibrated: in holes it grows far less than the "
        "error (rmr fit --calibrate calibrates it)"
    )


def set_threads(model, n_jobs):
    if "n_jobs" in model.get_params():
        model.set_params(n_jobs=n_jobs)
