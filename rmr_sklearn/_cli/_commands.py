"""The ``rmr`` command: fit terrain models on point files, save them, and
predict, grid and describe them.

::

    rmr fit POINTS -o MODEL            fit RMRegressor on an x y z file, save it
    rmr predict MODEL POINTS -o OUT    predictions at a file's points
    rmr grid MODEL --spacing S -o OUT  a raster (.tif, .asc, .npy, .png)
    rmr info MODEL                     what a saved model is
    rmr demo                           fit the jacksboro DEM, report accuracy

``python -m rmr_sklearn`` with no arguments runs the demo. Models are saved
with :func:`rmr_sklearn.io.save_model` (``.skops``, or ``.pkl``); ``rmr fit``
records what it read in the plain attribute ``point_cloud_`` of the model, a
dict of the file's ``path``, ``format``, ``crs``, ``n_points`` and
``n_dropped``, from which ``rmr grid`` takes the GeoTIFF's CRS.

A user error (a missing file, bad data, a bad option) is one line on stderr
and exit status 2; which exceptions are user errors is said in one place,
``_USER_ERRORS``. Anything else is a bug and shows its traceback.
"""

import argparse
import math
import os
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from rmr_sklearn import __version__
from rmr_sklearn._base import ENGINE_PARAMETER_CONSTRAINTS, RMRBase
from rmr_sklearn._compat import StrOptions
from rmr_sklearn._mapping import MAPPING_PARAMETER_CONSTRAINTS
from rmr_sklearn._parallel import reporting_progress
from rmr_sklearn._regressor import RMRegressor
from rmr_sklearn.io import load_model, read_points, save_model, write_grid, write_npy

__all__ = ["demo", "main"]

_MODEL_SUFFIXES = (".skops", ".pkl", ".pickle")
_GRID_SUFFIXES = (".tif", ".tiff", ".asc", ".npy", ".png")
_TABLE_SUFFIXES = (".xyz", ".txt", ".csv", ".npy")
_TEXT_POINT_SUFFIXES = (".xyz", ".txt", ".csv")
# A grid larger than this is almost surely a spacing typo (metres for km).
_MAX_GRID_CELLS = 100_000_000
# The progress bar shows only for fits that last longer than this (seconds).
_PROGRESS_DELAY = 0.5


class UsageError(Exception):
    """A mistake in the command line, found by argparse or by a command."""

    def __init__(self, message, prog=None):
        super().__init__(message)
        self.prog = prog


def _raised_in(*packages):
    """Whether an exception was raised by the code of ``packages`` (the
    innermost frame of its traceback is theirs)."""

    def test(exc):
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        module = "" if tb is None else tb.tb_frame.f_globals.get("__name__", "")
        return module.split(".", 1)[0] in packages

    return test


def _any(exc):
    return True


def _install_hint(exc):
    # Raised by our code to say what to install; an import statement that
    # fails (a bug) sets ``name``.
    return exc.name is None and _raised_in("rmr_sklearn")(exc)


# Which exceptions are the user's to fix (exit status 2, one line on stderr),
# by type and by who raised them. Anything else, such as a ValueError raised
# inside numpy, is a bug and keeps its traceback (exit status 1).
_USER_ERRORS = (
    (UsageError, _any),  # the command line
    (OSError, _any),  # a missing, unreadable or unwritable file or folder
    # bad data or parameters, as our readers, estimators and model loader and
    # scikit-learn's validation of the estimators' parameters word them
    (ValueError, _raised_in("rmr_sklearn", "sklearn")),
    (ImportError, _install_hint),  # an optional package our code needs
)

# The Python API's words in our messages, and the command's for them.
_OPTION_WORDS = {
    "drop_nan=True": "--drop-nan",
    "columns=(x, y, z)": "--columns X Y Z",
}


def _user_error(exc):
    """The one-line message of a user error, or None for a bug."""
    if not any(isinstance(exc, kind) and ours(exc) for kind, ours in _USER_ERRORS):
        return None
    if isinstance(exc, OSError) and exc.strerror and exc.filename:
        message = f"{exc.strerror}: {os.fspath(exc.filename)!r}"
    else:
        message = str(exc)
    for words, option in _OPTION_WORDS.items():
        message = message.replace(words, option)
    return " ".join(message.split()) or type(exc).__name__


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"rmr: warning: {' '.join(str(message).split())}", file=sys.stderr)


def main(argv=None):
    """Run the ``rmr`` command; returns its exit status.

    Parameters
    ----------
    argv : list of str, default=None
        The arguments, without the program's name; None reads ``sys.argv``.
        With none, or with options but no command, the command is ``demo``.

    Returns
    -------
    status : int
        0 on success, 2 for a user error (reported on one line of stderr).
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or (argv[0].startswith("-") and argv[0] not in _TOP_LEVEL_OPTIONS):
        argv = ["demo", *argv]
    prog = "rmr"
    with warnings.catch_warnings():
        warnings.showwarning = _show_warning
        try:
            args = _parser().parse_args(argv)
            prog = args.prog
            args.run(args)
        except KeyboardInterrupt:
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130
        except Exception as exc:
            message = _user_error(exc)
            if message is None:
                raise
            prog = getattr(exc, "prog", None) or prog
            print(f"{prog}: error: {message}", file=sys.stderr)
            return 2
    return 0


_TOP_LEVEL_OPTIONS = ("-h", "--help", "--version")


# -- the command line ---------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors raised as one-line UsageErrors."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)", prog=self.prog)


def _positive(text):
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def _number(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite; got {text!r}")
    return value


def _positive_or_auto(text):
    return text if text == "auto" else _positive(text)


def _non_negative_or_auto(text):
    if text == "auto":
        return text
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more; got {text!r}")
    return value


def _fraction(text):
    value = _number(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(
            f"must be a fraction strictly between 0 and 1; got {text!r}"
        )
    return value


def _column(text):
    return int(text) if text.isdigit() else text


def _choices(name):
    """The string values an estimator's mapping or engine parameter ``name``
    accepts."""
    constraints = {**MAPPING_PARAMETER_CONSTRAINTS, **ENGINE_PARAMETER_CONSTRAINTS}
    for constraint in constraints[name]:
        if isinstance(constraint, StrOptions):
            return sorted(constraint.options)
    raise KeyError(name)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default; where that is None, the help
    says in words what happens then, as "(default: ...)"."""

    def _get_help_string(self, action):
        if action.default is None and "(default: " in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def _parser():
    defaults = RMRegressor().get_params()
    formatter = _Formatter
    parser = _Parser(
        prog="rmr",
        description="Random mapping terrain models from point clouds: fit one on a "
        "point file, save it, and predict, grid or describe it.",
        epilog="With no command, rmr runs the demo. 'rmr COMMAND --help' shows a "
        "command's options.",
        formatter_class=formatter,
    )
    parser.add_argument(
        "--version", action="version", version=f"%(prog)s {__version__}"
    )
    commands = parser.add_subparsers(
        title="commands", metavar="COMMAND", required=True, parser_class=_Parser
    )

    def command(name, run, help, description):
        sub = commands.add_parser(
            name, help=help, description=description, formatter_class=formatter
        )
        sub.set_defaults(run=run, prog=f"rmr {name}")
        return sub

    def reading(sub):
        sub.add_argument(
            "--columns",
            nargs=3,
            metavar=("X", "Y", "Z"),
            type=_column,
            help="for text point files: the x, y and z columns, as 0-based "
            "positions or header names (default: the columns a header names x, "
            "y and z, else the first three)",
        )
        sub.add_argument(
            "--drop-nan",
            action="store_true",
            help="drop points with a NaN or missing x, y or z instead of refusing "
            "the file",
        )

    def threads(sub):
        sub.add_argument(
            "--n-jobs",
            metavar="N",
            type=int,
            default=-1,
            help="threads to use (-1: all cores)",
        )

    def model_options(sub):
        sub.add_argument(
            "--n-components",
            metavar="M",
            type=int,
            default=defaults["n_components"],
            help="mapping dimension M (the model holds about M numbers, its "
            "statistics M**2)",
        )
        sub.add_argument(
            "--weight-scale",
            metavar="SCALE",
            type=_positive_or_auto,
            default=defaults["weight_scale"],
            help="spread of the random weights, relative to standardised "
            "coordinates; 'auto' chooses it from the data",
        )
        sub.add_argument(
            "--alpha",
            type=_non_negative_or_auto,
            default=defaults["alpha"],
            help="ridge penalty; 'auto' chooses it by cross-validation",
        )

    def quiet(sub, what):
        sub.add_argument("-q", "--quiet", action="store_true", help=f"print no {what}")

    required = {"required": True, "default": argparse.SUPPRESS}

    fit = command(
        "fit",
        _fit,
        "fit a model on a point file and save it",
        "Fit RMRegressor on the points of an x y z text file (.xyz, .txt, .csv), "
        "a LAS or LAZ file or a PLY file, print a summary and save the model "
        "(.skops: skops' secure format; .pkl, .pickle: a pickle).",
    )
    fit.add_argument("points", help="the point file")
    fit.add_argument(
        "-o",
        "--output",
        metavar="MODEL",
        help="the model file to write: .skops, .pkl or .pickle (required)",
        **required,
    )
    reading(fit)
    model_options(fit)
    fit.add_argument(
        "--activation",
        choices=_choices("activation"),
        default=defaults["activation"],
        help="activation of the mapping",
    )
    fit.add_argument(
        "--weight-distribution",
        choices=_choices("weight_distribution"),
        default=defaults["weight_distribution"],
        help="distribution of the random weights",
    )
    fit.add_argument(
        "--algorithm",
        choices=_choices("algorithm"),
        default=defaults["algorithm"],
        help="how the statistics are summed: row blocks ('direct'), non-uniform "
        "FFTs ('nufft', needs finufft), or whichever is faster ('auto')",
    )
    threads(fit)
    fit.add_argument(
        "--seed",
        "--random-state",
        dest="seed",
        type=int,
        default=0,
        help="seed of the random mapping",
    )
    fit.add_argument(
        "--float32",
        action="store_true",
        help="map the coordinates in float32 (faster; float32 holds about 7 "
        "significant digits, so large projected coordinates lose precision)",
    )
    fit.add_argument(
        "--compact",
        action="store_true",
        help="save the model without its statistics: a much smaller file, but "
        "no --std and no continued fit",
    )
    quiet(fit, "progress bar and no summary")

    predict = command(
        "predict",
        _predict,
        "predict at the points of a file",
        "Predict with a saved model at the x, y of a point file and write "
        "'x y z_pred [z_std]' (a text table, '#' header line) or an (n, 3 or 4) "
        ".npy array.",
    )
    predict.add_argument("model", help="the model file")
    predict.add_argument("points", help="the point file (its z is used for the RMSE)")
    predict.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        help="the file to write: .xyz or .txt (spaces), .csv (commas) or .npy "
        "(required)",
        **required,
    )
    predict.add_argument(
        "--std",
        action="store_true",
        help="also write the predictive standard deviation (needs a model saved "
        "without --compact; costs about a fit)",
    )
    reading(predict)
    threads(predict)
    quiet(predict, "summary")

    grid = command(
        "grid",
        _grid,
        "predict on a grid and write a raster",
        "Predict with a saved model at the centres of a grid of cells of the "
        "given spacing over a region (the centres run from XMIN and YMIN up to "
        "XMAX and YMAX) and write it as a GeoTIFF (.tif, .tiff, with the CRS of "
        "the fitted points when known), an ESRI ASCII grid (.asc), a numpy array "
        "(.npy, rows along y from YMIN) or a hillshaded PNG (.png).",
    )
    grid.add_argument("model", help="the model file")
    grid.add_argument(
        "-o",
        "--output",
        metavar="OUT",
        help="the raster to write: .tif, .tiff, .asc, .npy or .png (required)",
        **required,
    )
    grid.add_argument(
        "--spacing",
        metavar="S",
        type=_positive,
        help="distance between cell centres, in the points' units (required)",
        **required,
    )
    grid.add_argument(
        "--region",
        nargs=4,
        type=_number,
        metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
        help="the region to grid (default: the training points' bounding box, "
        "the model's domain_)",
    )
    grid.add_argument(
        "--mask-distance",
        metavar="D",
        type=_positive,
        help="leave cells farther than this from every training point empty "
        "(NaN, nodata) (default: no mask)",
    )
    grid.add_argument(
        "--std",
        action="store_true",
        help="also write the predictive standard deviation to OUT with '_std' "
        "before the extension (needs a model saved without --compact; costs "
        "about a fit)",
    )
    threads(grid)
    quiet(grid, "summary")

    info = command(
        "info",
        _info,
        "describe a saved model",
        "Print what a saved model is: its class, mapping, penalty, weight scale, "
        "domain, training points, whether it is compact, and its file's size.",
    )
    info.add_argument("model", help="the model file")

    demo_ = command(
        "demo",
        _demo,
        "fit the jacksboro DEM and report the accuracy",
        "Fit RMRegressor on a random share of the cells of the jacksboro DEM "
        "that matplotlib ships (or of the points of --data) and print the test "
        "RMSE, R^2, the fit time and the compact model's size against the point "
        "cloud's.",
    )
    demo_.add_argument(
        "--data",
        metavar="POINTS",
        help="a point file to use (default: the jacksboro DEM)",
    )
    reading(demo_)
    model_options(demo_)
    demo_.add_argument(
        "--test-size",
        metavar="FRACTION",
        type=_fraction,
        default=0.3,
        help="share of the points held out to test on",
    )
    demo_.add_argument(
        "--float32", action="store_true", help="map the coordinates in float32"
    )
    threads(demo_)
    demo_.add_argument(
        "--seed", type=int, default=0, help="seed of the split and the mapping"
    )
    quiet(demo_, "progress bar")
    return parser


# -- shared steps -------------------------------------------------------------


def _regressor(args, **params):
    """The RMRegressor of a command's model options (``model_options``),
    its threads and seed, and ``params``."""
    return RMRegressor(
        n_components=args.n_components,
        weight_scale=args.weight_scale,
        alpha=args.alpha,
        n_jobs=args.n_jobs,
        random_state=args.seed,
        **params,
    )


def _check_suffix(path, suffixes, what):
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        raise UsageError(
            f"{str(path)!r} has the extension {suffix or '(none)'!r}; {what} must "
            f"end in {', '.join(suffixes[:-1])} or {suffixes[-1]}."
        )


def _check_folder(path):
    folder = Path(path).resolve().parent
    if not folder.is_dir():
        raise UsageError(
            f"cannot write {str(path)!r}: there is no folder {str(folder)!r}."
        )


def _read(args, path):
    """The point file ``path``, read with the command's reading options."""
    kwargs = {"drop_nan": args.drop_nan}
    if args.columns is not None:
        if Path(path).suffix.lower() not in _TEXT_POINT_SUFFIXES:
            raise UsageError(
                "--columns applies to text point files "
                f"({', '.join(_TEXT_POINT_SUFFIXES)}); {path!r} is not one."
            )
        kwargs["columns"] = args.columns
    return read_points(path, **kwargs)


def _load(path):
    """A fitted rmr_sklearn model from a model file."""
    _check_suffix(path, _MODEL_SUFFIXES, "a model file")
    model = load_model(path)
    if not isinstance(model, RMRBase):
        raise UsageError(
            f"{path} holds a {type(model).__name__}, not an rmr_sklearn model "
            "(RMRegressor, RMRegressorCV or BaggedRMR)."
        )
    if not hasattr(model, "coef_"):
        raise UsageError(f"{path} holds an unfitted {type(model).__name__}.")
    return model


def _is_compact(model):
    """Whether ``model`` is an RMRegressor whose statistics compact() dropped."""
    return (
        isinstance(model, RMRegressor)
        and model.solver != "sgd"
        and not hasattr(model, "stats_")
    )


def _check_std(model, path):
    if _is_compact(model):
        raise UsageError(
            f"{path} is a compact model (saved by rmr fit --compact): it has none "
            "of the statistics that --std needs; refit it without --compact."
        )


def _set_threads(model, n_jobs):
    if "n_jobs" in model.get_params():
        model.set_params(n_jobs=n_jobs)


def _stderr_is_terminal():
    return sys.stderr.isatty()


@contextmanager
def _progress(total, quiet, description):
    """A tqdm bar on stderr fed by the fits inside, when stderr is a terminal."""
    if quiet or not _stderr_is_terminal():
        yield
        return
    try:
        from tqdm import tqdm
    except ImportError:
        yield
        return
    lock = threading.Lock()
    with tqdm(
        total=total,
        desc=description,
        unit=" points",
        unit_scale=True,
        file=sys.stderr,
        delay=_PROGRESS_DELAY,
        leave=False,
        dynamic_ncols=True,
    ) as bar:

        def update(n_rows):  # called from the fit's worker threads
            with lock:
                bar.update(n_rows)

        with reporting_progress(update):
            yield


def _size(n_bytes):
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n_bytes < 1024 or unit == "GiB":
            return (
                f"{n_bytes:.0f} {unit}" if unit == "bytes" else f"{n_bytes:.1f} {unit}"
            )
        n_bytes /= 1024


def _print_table(rows):
    width = max(len(name) for name, _ in rows) + 2
    for name, value in rows:
        print(f"{name + ':':<{width}}{value}")


def _suffixed(path, tail):
    path = Path(path)
    return path.with_name(f"{path.stem}{tail}{path.suffix}")


# -- the commands -------------------------------------------------------------


def _fit(args):
    _check_suffix(args.output, _MODEL_SUFFIXES, "the model file")
    _check_folder(args.output)
    if Path(args.output).suffix.lower() == ".skops" and not find_spec("skops"):
        # Before the fit, which would otherwise be lost at the save.
        raise ImportError(
            f"{args.output} is a .skops file, which needs skops; install it with "
            'pip install "rmr_sklearn[cli]", or write a .pkl file.'
        )
    points = _read(args, args.points)
    X = points.X.astype(np.float32) if args.float32 else points.X
    model = _regressor(
        args,
        activation=args.activation,
        weight_distribution=args.weight_distribution,
        algorithm=args.algorithm,
    )
    start = time.perf_counter()
    with _progress(len(points.z), args.quiet, "fit"):
        model.fit(X, points.z)
    seconds = time.perf_counter() - start
    if args.compact:
        model.compact()
    model.point_cloud_ = {
        "path": points.path,
        "format": points.format,
        "crs": points.crs,
        "n_points": int(len(points.z)),
        "n_dropped": int(points.n_dropped),
    }
    save_model(model, args.output)
    if args.quiet:
        return
    dropped = f" ({points.n_dropped} with NaN dropped)" if points.n_dropped else ""
    kept = "compact" if args.compact else "with its statistics (--compact drops them)"
    _print_table(
        [
            ("points", f"{len(points.z)} from {points.path}{dropped}"),
            ("fit time", f"{seconds:.2f} s"),
            ("n_components", str(args.n_components)),
            ("alpha_", f"{model.alpha_:.4g}"),
            ("weight_scale_", f"{model.weight_scale_:.4g}"),
            ("model", f"{args.output}: {_size(os.path.getsize(args.output))}, {kept}"),
        ]
    )


def _predict(args):
    _check_suffix(args.output, _TABLE_SUFFIXES, "the output file")
    _check_folder(args.output)
    model = _load(args.model)
    if args.std:
        _check_std(model, args.model)
    _set_threads(model, args.n_jobs)
    points = _read(args, args.points)
    start = time.perf_counter()
    result = model.predict(points.X, return_std=args.std)
    seconds = time.perf_counter() - start
    z_pred, z_std = result if args.std else (result, None)
    columns = [points.X[:, 0], points.X[:, 1], z_pred]
    names = ["x", "y", "z_pred"]
    if args.std:
        columns.append(z_std)
        names.append("z_std")
    table = np.column_stack(columns)
    suffix = Path(args.output).suffix.lower()
    if suffix == ".npy":
        write_npy(args.output, table)
    else:
        sep = "," if suffix == ".csv" else " "
        np.savetxt(
            args.output,
            table,
            fmt=["%.12g", "%.12g"] + ["%.10g"] * (len(names) - 2),
            delimiter=sep,
            header=sep.join(names),
            comments="# ",
        )
    if args.quiet:
        return
    rmse = float(np.sqrt(np.mean((z_pred - points.z) ** 2)))
    rows = [
        ("points", f"{len(points.z)} from {points.path}"),
        ("predict time", f"{seconds:.2f} s"),
        ("RMSE", f"{rmse:.4g} against the file's z"),
    ]
    if args.std:
        rows.append(("mean std", f"{float(np.mean(z_std)):.4g}"))
    rows.append(("written", f"{args.output} ({' '.join(names)})"))
    _print_table(rows)


def _grid_axis(low, high, spacing, name):
    # Centres from low up to high; the tolerance keeps high when the width is
    # a whole number of spacings up to rounding.
    n_cells = math.floor((high - low) / spacing * (1 + 1e-9)) + 1
    if n_cells < 2:
        raise UsageError(
            f"the region holds no grid of cells along {name}: {name} runs from "
            f"{low:.10g} to {high:.10g}, less than one spacing ({spacing:.10g}); a "
            "grid needs at least two cells along each axis. Use a smaller --spacing "
            "or a larger --region."
        )
    return low + spacing * np.arange(n_cells)


def _region(args, model):
    if args.region is None:
        (xmin, xmax), (ymin, ymax) = np.asarray(model.domain_, dtype=np.float64)
        return float(xmin), float(xmax), float(ymin), float(ymax)
    xmin, xmax, ymin, ymax = args.region
    for name, low, high in (("x", xmin, xmax), ("y", ymin, ymax)):
        if not low < high:
            raise UsageError(
                f"--region {name.upper()}MIN must be less than {name.upper()}MAX; "
                f"got {low:.10g} and {high:.10g}."
            )
    return xmin, xmax, ymin, ymax


def _grid(args):
    _check_suffix(args.output, _GRID_SUFFIXES, "the raster")
    _check_folder(args.output)
    model = _load(args.model)
    if getattr(model, "n_features_in_", None) != 2:
        raise UsageError(
            f"{args.model} holds a model of {model.n_features_in_} input columns; "
            "a grid needs one of x and y."
        )
    if args.std:
        _check_std(model, args.model)
    _set_threads(model, args.n_jobs)
    xmin, xmax, ymin, ymax = _region(args, model)
    xs = _grid_axis(xmin, xmax, args.spacing, "x")
    ys = _grid_axis(ymin, ymax, args.spacing, "y")
    if xs.size * ys.size > _MAX_GRID_CELLS:
        raise UsageError(
            f"a grid of {ys.size} x {xs.size} cells at spacing {args.spacing:.10g} is "
            f"more than {_MAX_GRID_CELLS:,} cells; use a larger --spacing or a "
            "smaller --region."
        )
    start = time.perf_counter()
    result = model.predict_grid(
        xs, ys, return_std=args.std, mask_distance=args.mask_distance
    )
    seconds = time.perf_counter() - start
    grids = [(args.output, result[0] if args.std else result)]
    if args.std:
        grids.append((_suffixed(args.output, "_std"), result[1]))
    crs = (getattr(model, "point_cloud_", None) or {}).get("crs")
    is_geotiff = Path(args.output).suffix.lower() in (".tif", ".tiff")
    for path, values in grids:
        write_grid(path, values, xs, ys, **({"crs": crs} if is_geotiff else {}))
    if args.quiet:
        return
    values = grids[0][1]
    rows = [
        ("grid", f"{ys.size} x {xs.size} cells at spacing {args.spacing:.10g}"),
        ("region", f"x {xs[0]:.10g} to {xs[-1]:.10g}, y {ys[0]:.10g} to {ys[-1]:.10g}"),
        ("predict time", f"{seconds:.2f} s"),
    ]
    if args.mask_distance is not None:
        masked = int(np.isnan(values).sum())
        rows.append(("masked", f"{masked} of {values.size} cells"))
    if is_geotiff:
        rows.append(("crs", crs or "unknown (none in the point file)"))
    rows.append(("written", ", ".join(str(path) for path, _ in grids)))
    _print_table(rows)


def _info(args):
    model = _load(args.model)
    name = type(model).__name__
    mapping = model.mapping_
    source = getattr(model, "point_cloud_", None) or {}
    stats = getattr(model, "stats_", None)
    n_points = stats.n_samples if stats is not None else source.get("n_points")
    if stats is not None:
        kept = "kept (--std and continued fits work)"
    elif _is_compact(model):
        kept = "dropped: a compact model (no --std)"
    else:
        kept = "none (no --std)"
    fmt = "skops" if Path(args.model).suffix.lower() == ".skops" else "pickle"
    box = np.asarray(model.domain_)
    axes = "xy" if len(box) == 2 else [f"x{i}" for i in range(len(box))]
    domain = ", ".join(
        f"{axes[i]} {low:.10g} to {high:.10g}" for i, (low, high) in enumerate(box)
    )
    training = "unknown" if n_points is None else str(n_points)
    if source.get("path"):
        training += f" from {source['path']} ({source['format']})"
    size = _size(os.path.getsize(args.model))
    _print_table(
        [
            ("model", name),
            ("file", f"{args.model} ({fmt}, {size})"),
            ("n_components", str(mapping.weights_.shape[0])),
            ("activation", str(mapping.activation)),
            ("weight_distribution", str(mapping.weight_distribution)),
            ("alpha_", _number_or_na(getattr(model, "alpha_", None))),
            ("weight_scale_", _number_or_na(getattr(model, "weight_scale_", None))),
            ("domain_", domain),
            ("training points", training),
            ("crs", source.get("crs") or "unknown"),
            ("statistics", kept),
        ]
    )


def _number_or_na(value):
    return "n/a" if value is None else f"{value:.6g}"


def _demo(args):
    demo(args=args)


def demo(argv=None, *, args=None):
    """Run the demo: fit RMRegressor on a random share of a DEM's cells.

    Parameters
    ----------
    argv : list of str, default=None
        The ``rmr demo`` options (a leading ``"demo"`` is allowed).
    args : argparse.Namespace, default=None
        Options parsed already (instead of ``argv``).

    Returns
    -------
    results : dict
        ``rmse``, ``r2``, ``fit_seconds``, ``model_bytes`` (the compact model,
        pickled) and ``cloud_bytes`` (the points as float64).
    """
    import pickle

    from sklearn.metrics import mean_squared_error, r2_score
    from sklearn.model_selection import train_test_split

    if args is None:
        argv = list(argv or [])
        args = _parser().parse_args(argv if argv[:1] == ["demo"] else ["demo", *argv])
    if args.data:
        points = _read(args, args.data)
        X, y, source = points.X, points.z, args.data
    else:
        from rmr_sklearn.datasets import load_jacksboro_dem

        dem = load_jacksboro_dem()
        X, y, source = dem.data, dem.target, "jacksboro DEM (USGS, via matplotlib)"
    cloud_bytes = int(np.column_stack([X, y]).astype(np.float64).nbytes)
    X = X.astype(np.float32) if args.float32 else X
    X_train, X_test, y_train, y_test = train_test_split(
        X, y, test_size=args.test_size, random_state=args.seed
    )
    model = _regressor(args)
    start = time.perf_counter()
    with _progress(len(y_train), args.quiet, "fit"):
        model.fit(X_train, y_train)
    fit_seconds = time.perf_counter() - start
    y_pred = model.predict(X_test)
    results = {
        "rmse": float(np.sqrt(mean_squared_error(y_test, y_pred))),
        "r2": float(r2_score(y_test, y_pred)),
        "fit_seconds": fit_seconds,
        "model_bytes": len(pickle.dumps(model.compact())),
        "cloud_bytes": cloud_bytes,
    }
    _print_table(
        [
            ("data", f"{source}: {len(y)} points"),
            ("train/test", f"{len(y_train)} / {len(y_test)} points"),
            (
                "model",
                f"RMRegressor(n_components={args.n_components}, "
                f"weight_scale={model.weight_scale_:.4g}, alpha={model.alpha_:.4g})",
            ),
            ("fit time", f"{fit_seconds:.2f} s"),
            ("test RMSE", f"{results['rmse']:.4g} (same units as z)"),
            ("test R^2", f"{results['r2']:.4f}"),
            (
                "model size",
                f"{results['model_bytes'] / 1024:.1f} KiB pickled (compact), "
                f"against {cloud_bytes / 2**20:.2f} MiB for the point cloud "
                f"({cloud_bytes / results['model_bytes']:.0f}x smaller)",
            ),
        ]
    )
    return results
