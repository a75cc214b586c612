"""The ``rmr`` command line: its commands and their options.

Only the options of the command being run are declared, so that
``rmr --version``, ``rmr --help`` and the commands that need no estimator
defaults do not import scikit-learn to fill in ``fit``'s.
"""

import argparse
import math
from functools import cache

from rmr_sklearn import __version__
from rmr_sklearn._cli._errors import UsageError

# The options that rmr takes without a command; any other leading option
# starts the demo's options.
TOP_LEVEL_OPTIONS = ("-h", "--help", "--version")


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors raised as one-line UsageErrors."""

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)", prog=self.prog)


class Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default; where the help says in
    words what happens by default, as "(default: ...)", that instead of the
    value (None, or the flag a pair of exclusive options sets)."""

    def _get_help_string(self, action):
        if "(default: " in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def parser(command=None):
    """The ``rmr`` argument parser.

    Parameters
    ----------
    command : str, default=None
        Declare the options of this command only (the others are listed, with
        their help, but take no options); None declares every command's.

    Returns
    -------
    parser : argparse.ArgumentParser
        Its ``parse_args`` sets ``command``, the command's name, and ``prog``,
        ``"rmr COMMAND"``.
    """
    top = _Parser(
        prog="rmr",
        description="Random mapping terrain models from point clouds: fit one on a "
        "point file, save it, and predict, grid or describe it.",
        epilog="With no command, rmr runs the demo. 'rmr COMMAND --help' shows a "
        "command's options.",
        formatter_class=Formatter,
    )
    top.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = top.add_subparsers(
        title="commands", metavar="COMMAND", required=True, parser_class=_Parser
    )
    for name, (help, description, declare) in _COMMANDS.items():
        sub = commands.add_parser(
            name, help=help, description=description, formatter_class=Formatter
        )
        sub.set_defaults(command=name, prog=f"rmr {name}")
        if command in (None, name):
            declare(sub)
    return top


# -- values -------------------------------------------------------------------


def _number(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite; got {text!r}")
    return value


def _positive(text):
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be a positive number; got {text!r}")
    return value


def _between_0_and_1(text, what, example=""):
    value = _number(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(
            f"must be {what} strictly between 0 and 1{example}; got {text!r}"
        )
    return value


def _coverage(text):
    return _between_0_and_1(text, "a share", ", e.g. 0.9")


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
    return _between_0_and_1(text, "a fraction")


def _mask_distance(text):
    if text.lower() in ("auto", "none"):
        return text.lower()
    return _positive(text)


def _integer(text):
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None


def _positive_integer(text):
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more; got {text!r}")
    return value


def _seed(text):
    value = _integer(text)
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(
            f"must be a whole number from 0 to 2**32 - 1; got {text!r}"
        )
    return value


def _n_jobs(text):
    value = _integer(text)
    if value == 0:
        raise argparse.ArgumentTypeError(
            "0 threads cannot run anything: give N >= 1, or -1 for all cores"
        )
    return value


def _column(text):
    return int(text) if text.isdigit() else text


@cache
def _defaults():
    """RMRegressor's default parameters."""
    from rmr_sklearn._regressor import RMRegressor

    return RMRegressor().get_params()


def _choices(name):
    """The string values an estimator's mapping or engine parameter ``name``
    accepts."""
    from rmr_sklearn._base import ENGINE_PARAMETER_CONSTRAINTS
    from rmr_sklearn._compat import StrOptions
    from rmr_sklearn._mapping import MAPPING_PARAMETER_CONSTRAINTS

    constraints = {**MAPPING_PARAMETER_CONSTRAINTS, **ENGINE_PARAMETER_CONSTRAINTS}
    for constraint in constraints[name]:
        if isinstance(constraint, StrOptions):
            return sorted(constraint.options)
    raise KeyError(name)


# -- options that several commands share -------------------------------------

_REQUIRED = {"required": True, "default": argparse.SUPPRESS}


def _reading(sub, z_optional=False):
    if z_optional:
        sub.add_argument(
            "--columns",
            nargs="+",
            metavar="COLUMN",
            type=_column,
            help="for text point files: the x and y columns, and z if the file "
            "has one, as 0-based positions or header names (default: the "
            "columns a header names x, y and z, else the first three, or two)",
        )
    else:
        sub.add_argument(
            "--columns",
            nargs=3,
            metavar=("X", "Y", "Z"),
            type=_column,
            help="for text point files: the x, y and z columns, as 0-based "
            "positions or header names (default: the columns a header names x, "
            "y and z, else the first three)",
        )
    axes = "x or y" if z_optional else "x, y or z"
    sub.add_argument(
        "--drop-nan",
        action="store_true",
        help=f"drop points with a NaN or missing {axes} instead of refusing the file",
    )


def _threads(sub):
    sub.add_argument(
        "--n-jobs",
        metavar="N",
        type=_n_jobs,
        default=-1,
        help="threads to use (-1: all cores)",
    )


def _model_options(sub, *, tiled_default=False):
    from rmr_sklearn._tiled import TILE_COMPONENTS

    defaults = _defaults()
    sub.add_argument(
        "--n-components",
        metavar="M",
        type=_positive_integer,
        default=None,
        help=f"mapping dimension M (the model holds about M numbers, its "
        f"statistics M**2) (default: {defaults['n_components']}, or "
        f"{TILE_COMPONENTS} per tile)",
    )
    tiles = sub.add_mutually_exclusive_group()
    chosen = "--tiled" if tiled_default else "--global"

    def default(option):
        return f" (default: {'this one' if option == chosen else chosen})"

    tiles.add_argument(
        "--tiled",
        dest="tiled",
        action="store_true",
        default=tiled_default,
        help="fit a TiledRMR: overlapping tiles of M features each, blended "
        "without seams, as many as one coefficient per three points needs "
        "(the model for dense surveys)" + default("--tiled"),
    )
    tiles.add_argument(
        "--global",
        dest="tiled",
        action="store_false",
        default=tiled_default,
        help="fit one RMRegressor over the whole domain" + default("--global"),
    )
    sub.add_argument(
        "--tile-size",
        metavar="S",
        type=_positive_or_auto,
        help="with --tiled: the side of the tiles in the coordinates' units "
        "(default: auto, one coefficient per three points)",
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


def _output(sub, metavar, what, replaced=None):
    sub.add_argument(
        "-o",
        "--output",
        metavar=metavar,
        help=f"the {what} (required)",
        **_REQUIRED,
    )
    sub.add_argument(
        "--force",
        action="store_true",
        help=f"replace {replaced or metavar} if there is a file there already "
        "(without this, rmr refuses to)",
    )


def _model_file(sub):
    sub.add_argument(
        "model",
        help="the model file: .skops, or .pkl or .pickle with --allow-pickle",
    )
    sub.add_argument(
        "--allow-pickle",
        action="store_true",
        help="load a pickled model (.pkl, .pickle). Loading a pickle runs code "
        "from the file: pass this only for a file you trust; .skops files, "
        "skops' safe format, load without it",
    )


def _quiet(sub, what):
    sub.add_argument("-q", "--quiet", action="store_true", help=f"print no {what}")


# -- each command's options ----------------------------------------------------


def _fit_options(fit):
    defaults = _defaults()
    fit.add_argument("points", help="the point file")
    _output(fit, "MODEL", "model file to write: .skops, .pkl or .pickle")
    _reading(fit)
    _model_options(fit)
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
    _threads(fit)
    fit.add_argument(
        "--seed",
        "--random-state",
        dest="seed",
        type=_seed,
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
        "--keep-stats",
        action="store_true",
        help="save the model with its M x M statistics, which rmr predict --std and "
        "rmr grid --std need: a file of about 8 M**2 bytes instead of a few "
        "times M numbers (without this, rmr saves the compact model)",
    )
    # The default since 0.2.0; kept so that scripts that pass it still work.
    fit.add_argument("--compact", action="store_true", help=argparse.SUPPRESS)
    fit.add_argument(
        "--fill-holes",
        action="store_true",
        help="fit for filling holes in the data, the user guide's recipe: "
        "RMRegressorCV over a coarse and a fine block of features (M/4 and "
        "3M/4, normal weights), their scales and penalties scored on spatial "
        "blocks held out whole (--block-size) among the candidates within 2%% "
        "of the best at random gaps; its search costs tens "
        "to hundreds of plain fits (minutes on a few thousand points)",
    )
    fit.add_argument(
        "--block-size",
        metavar="S",
        type=_positive,
        help="with --fill-holes: the side of the spatial blocks held out, about "
        "the size of the holes to fill (default: an eighth of the longer side "
        "of the points' bounding box)",
    )
    fit.add_argument(
        "--calibrate",
        action="store_true",
        help="calibrate the standard deviation and the intervals out of sample "
        "(spatial blocks and gaps held out; costs about a fit), for grid --std "
        "and --interval; keeps the statistics, as --keep-stats does (the "
        "calibrated std multiplies the posterior's)",
    )
    _quiet(fit, "progress and no summary")


def _predict_options(predict):
    _model_file(predict)
    predict.add_argument(
        "points",
        help="the point file: x and y, and z when there is one (its RMSE is "
        "then printed)",
    )
    _output(
        predict, "OUT", "file to write: .xyz or .txt (spaces), .csv (commas) or .npy"
    )
    predict.add_argument(
        "--std",
        action="store_true",
        help="also write the predictive standard deviation (needs a model saved "
        "with rmr fit --keep-stats; costs about n_points * M**2 operations, "
        "like summing a fit's statistics)",
    )
    _reading(predict, z_optional=True)
    _threads(predict)
    _quiet(predict, "summary")


def _grid_options(grid):
    _model_file(grid)
    _output(
        grid,
        "OUT",
        "raster to write: .tif, .tiff, .asc, .npy or .png",
        replaced="OUT, and with --std OUT_std,",
    )
    grid.add_argument(
        "--spacing",
        metavar="S",
        type=_positive,
        help="distance between cell centres, in the points' units (required)",
        **_REQUIRED,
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
        type=_mask_distance,
        default="auto",
        help="leave cells farther than D from every training point empty (NaN, "
        "nodata): the model follows no data there, in holes and outside the "
        "survey. 'auto': 3 times the points' median spacing (at least the "
        "resolution of the model's coverage raster); 'none': no mask",
    )
    grid.add_argument(
        "--std",
        action="store_true",
        help="also write the predictive standard deviation to OUT with '_std' "
        "before the extension (needs a model saved with rmr fit --keep-stats). "
        "It costs about n_cells * M**2 operations where the grid costs about "
        "(n_x + n_y) * M, so often hundreds of times the plain grid; rmr shows "
        "its progress and estimate",
    )
    grid.add_argument(
        "--interval",
        metavar="C",
        type=_coverage,
        help="also write the bounds of the prediction interval of coverage C "
        "(e.g. 0.9) to OUT with '_lower' and '_upper' before the extension "
        "(needs a model fitted with --calibrate)",
    )
    _threads(grid)
    _quiet(grid, "summary")


def _info_options(info):
    _model_file(info)


def _demo_options(demo):
    demo.add_argument(
        "--data",
        metavar="POINTS",
        help="a point file to use (default: the jacksboro DEM)",
    )
    _reading(demo)
    _model_options(demo, tiled_default=True)
    demo.add_argument(
        "--test-size",
        metavar="FRACTION",
        type=_fraction,
        default=0.3,
        help="share of the points held out to test on",
    )
    demo.add_argument(
        "--float32", action="store_true", help="map the coordinates in float32"
    )
    _threads(demo)
    demo.add_argument(
        "--seed", type=_seed, default=0, help="seed of the split and the mapping"
    )
    _quiet(demo, "progress")


# Each command: its one-line help, its description and its options.
_COMMANDS = {
    "fit": (
        "fit a model on a point file and save it",
        "Fit RMRegressor on the points of an x y z text file (.xyz, .txt, .csv), "
        "a LAS or LAZ file or a PLY file, print a summary and save the model "
        "(.skops: skops' secure format; .pkl, .pickle: a pickle, which the "
        "other commands load only with --allow-pickle).",
        _fit_options,
    ),
    "predict": (
        "predict at the points of a file",
        "Predict with a saved model at the x, y of a point file and write "
        "'x y z_pred [z_std]' (a text table, '#' header line) or an (n, 3 or 4) "
        ".npy array.",
        _predict_options,
    ),
    "grid": (
        "predict on a grid and write a raster",
        "Predict with a saved model at the centres of a grid of cells of the "
        "given spacing over a region (the centres run from XMIN and YMIN up to "
        "XMAX and YMAX) and write it as a GeoTIFF (.tif, .tiff, with the CRS of "
        "the fitted points when known), an ESRI ASCII grid (.asc), a numpy array "
        "(.npy, rows along y from YMIN) or a hillshaded PNG (.png, its colours "
        "spread over the 1st to 99th percentiles of the cells). Cells far from "
        "the data are left empty (--mask-distance).",
        _grid_options,
    ),
    "info": (
        "describe a saved model",
        "Print what a saved model is: its class, mapping, penalty, weight scale, "
        "domain, training points, whether it is compact, and its file's size.",
        _info_options,
    ),
    "demo": (
        "fit the jacksboro DEM and report the accuracy",
        "Fit a TiledRMR (with --global one RMRegressor) on a random share of "
        "the cells of the jacksboro DEM that matplotlib ships (or of the points "
        "of --data) and print the test RMSE beside linear griddata's, R^2, the "
        "fit time and the compact model's size against the point cloud's.",
        _demo_options,
    ),
}
