"""The commands that work on files: fit, predict, grid and info."""

import os
import time
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from rmr_sklearn._cli._demo import demo
from rmr_sklearn._cli._errors import UsageError
from rmr_sklearn._cli._grid import grid_command
from rmr_sklearn._cli._output import print_table, progress, size
from rmr_sklearn._cli._steps import (
    MODEL_SUFFIXES,
    check_model_options,
    check_outputs,
    check_std,
    check_suffix,
    hole_filler,
    is_compact,
    load,
    model_summary,
    point_spacing,
    predicting_models,
    read,
    regressor,
    set_threads,
    std_kind,
)
from rmr_sklearn.io import save_model, short_crs, write_npy
from rmr_sklearn.io._safe import atomic_write

_TABLE_SUFFIXES = (".xyz", ".txt", ".csv", ".npy")


def _fit(args):
    check_model_options(args)
    check_suffix(args.output, MODEL_SUFFIXES, "the model file")
    check_outputs([args.output], [args.points], force=args.force)
    if Path(args.output).suffix.lower() == ".skops" and not find_spec("skops"):
        # Before the fit, which would otherwise be lost at the save.
        raise ImportError(
            f"{args.output} is a .skops file, which needs skops; install it with "
            'pip install "rmr_sklearn[cli]", or write a .pkl file.'
        )
    points = read(args, args.points)
    if len(points.z) < 2:
        raise UsageError(
            f"{args.points} has {len(points.z)} point; a fit needs at least 2."
        )
    X = points.X.astype(np.float32) if args.float32 else points.X
    if args.fill_holes:
        model = hole_filler(args, points)
    else:
        model = regressor(
            args,
            activation=args.activation,
            weight_distribution=args.weight_distribution,
            algorithm=args.algorithm,
        )
    start = time.perf_counter()
    total = None if args.fill_holes else len(points.z)  # CV: several passes
    with progress(total, args.quiet, args.prog):
        model.fit(X, points.z)
    seconds = time.perf_counter() - start
    if args.calibrate:
        start = time.perf_counter()
        with progress(len(points.z), args.quiet, args.prog):
            model.calibrate(X, points.z)
        calibrate_seconds = time.perf_counter() - start
    # A calibrated std multiplies the posterior's, which needs the statistics.
    if not (args.keep_stats or args.calibrate):
        model.compact()
    model.point_cloud_ = {
        "path": points.path,
        "format": points.format,
        "crs": points.crs,
        "n_points": int(len(points.z)),
        "n_dropped": int(points.n_dropped),
        "spacing": point_spacing(points.X, seed=args.seed),
    }
    save_model(model, args.output)
    if args.quiet:
        return
    dropped = f" ({points.n_dropped} with NaN dropped)" if points.n_dropped else ""
    if args.calibrate:
        kept = "with its statistics (the calibrated std multiplies the posterior's)"
    elif args.keep_stats:
        kept = "with its statistics (for --std)"
    else:
        kept = "compact (--keep-stats keeps the statistics that --std needs)"
    rows = [
        ("points", f"{len(points.z)} from {points.path}{dropped}"),
        ("crs", short_crs(points.crs) or "unknown (none in the point file)"),
        ("fit time", f"{seconds:.2f} s"),
    ]
    if args.calibrate:
        rows.append(("calibrate time", f"{calibrate_seconds:.2f} s"))
    if args.fill_holes:
        rows.append(("chosen", _readable_params(model.best_params_)))
        rows += [
            ("alpha_", _readable(model.alpha_)),
            ("weight_scale_", _readable(model.weight_scale_)),
        ]
    else:
        rows.append(("model", model_summary(model)))
    rows.append(
        ("file", f"{args.output}: {size(os.path.getsize(args.output))}, {kept}")
    )
    print_table(rows)


def _readable_params(params):
    return ", ".join(f"{name}={_readable(value)}" for name, value in params.items())


def _predict(args):
    check_suffix(args.output, _TABLE_SUFFIXES, "the output file")
    check_outputs([args.output], [args.model, args.points], force=args.force)
    model = load(args.model, allow_pickle=args.allow_pickle)
    if args.std:
        check_std(model, args.model)
    set_threads(model, args.n_jobs)
    points = read(args, args.points, z_optional=True)
    start = time.perf_counter()
    result = model.predict(points.X, return_std=args.std)
    seconds = time.perf_counter() - start
    z_pred, z_std = result if args.std else (result, None)
    columns = [points.X[:, 0], points.X[:, 1], z_pred]
    names = ["x", "y", "z_pred"]
    if args.std:
        columns.append(z_std)
        names.append("z_std")
    _write_table(args.output, np.column_stack(columns), names)
    if args.quiet:
        return
    dropped = f" ({points.n_dropped} with NaN dropped)" if points.n_dropped else ""
    rows = [
        ("points", f"{len(points.z)} from {points.path}{dropped}"),
        ("predict time", f"{seconds:.2f} s"),
        ("RMSE", _rmse_line(z_pred, points.z)),
    ]
    if args.std:
        rows.append(("mean std", f"{float(np.mean(z_std)):.4g}"))
        rows.append(("std", std_kind(model)))
    rows.append(("written", f"{args.output} ({' '.join(names)})"))
    print_table(rows)


def _rmse_line(z_pred, z):
    """The predictions' RMSE against the file's z where it has one."""
    known = np.isfinite(z)
    if not known.any():
        return "none: the file has no z to compare with"
    rmse = float(np.sqrt(np.mean((z_pred[known] - z[known]) ** 2)))
    if known.all():
        return f"{rmse:.4g} against the file's z"
    n_known = int(known.sum())
    return f"{rmse:.4g} against the file's z, at the {n_known} points that have one"


def _write_table(path, table, names):
    """``table`` as a text table with a ``#`` header line of ``names``, or as
    ``.npy``."""
    suffix = Path(path).suffix.lower()
    if suffix == ".npy":
        write_npy(path, table)
        return
    sep = "," if suffix == ".csv" else " "
    with atomic_write(path, "w") as f:
        np.savetxt(
            f,
            table,
            fmt=["%.12g", "%.12g"] + ["%.10g"] * (len(names) - 2),
            delimiter=sep,
            header=sep.join(names),
            comments="# ",
        )


def _info(args):
    model = load(args.model, allow_pickle=args.allow_pickle)
    if hasattr(model, "tiling_"):
        return _tiled_info(args, model)
    name = type(model).__name__
    mapping = model.mapping_
    source = getattr(model, "point_cloud_", None) or {}
    stats = getattr(model, "stats_", None)
    n_points = stats.n_samples if stats is not None else source.get("n_points")
    if stats is not None:
        kept = "kept (--std and continued fits work)"
    elif is_compact(model):
        kept = "dropped: a compact model (no --std; rmr fit --keep-stats keeps them)"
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
    file_size = size(os.path.getsize(args.model))
    n_components = str(mapping.weights_.shape[0])
    if np.ndim(mapping.n_components):  # a multi-scale mapping
        n_components += f" in blocks {_readable(mapping.n_components)}"
    print_table(
        [
            ("model", name),
            ("file", f"{args.model} ({fmt}, {file_size})"),
            ("n_components", n_components),
            ("activation", str(mapping.activation)),
            ("weight_distribution", str(mapping.weight_distribution)),
            ("alpha_", _readable(getattr(model, "alpha_", None))),
            ("weight_scale_", _readable(getattr(model, "weight_scale_", None))),
            ("domain_", domain),
            ("training points", training),
            ("crs", short_crs(source.get("crs")) or "unknown"),
            ("statistics", kept),
            ("std", "none (no statistics)" if stats is None else std_kind(model)),
        ]
    )


def _fill_line(fill):
    if fill is None:
        return "none (the tiles predict everywhere)"
    shape = " x ".join(str(n) for n in fill.values.shape[:2])
    return (
        f"biharmonic, {shape} cells of {fill.cell:.4g}; takes over from "
        f"{fill.near:.4g} to {fill.far:.4g} from the data"
    )


def _tiled_info(args, model):
    """``rmr info`` of a TiledRMR: its tiling and its tiles' models."""
    fmt = "skops" if Path(args.model).suffix.lower() == ".skops" else "pickle"
    source = getattr(model, "point_cloud_", None) or {}
    box = np.asarray(model.domain_)
    models = predicting_models(model)
    per = "per tile" if model.n_tiles_ else "in the coarse model, which every tile uses"
    sizes = sorted({tile.mapping_.weights_.shape[0] for tile in models})
    scales = sorted({round(tile.weight_scale_, 4) for tile in models})
    alphas = [tile.alpha_ for tile in models]
    tiling = model.tiling_
    print_table(
        [
            ("model", "TiledRMR"),
            ("file", f"{args.model} ({fmt}, {size(os.path.getsize(args.model))})"),
            (
                "tiling",
                f"{' x '.join(str(n) for n in tiling.shape)} tiles of "
                + " x ".join(f"{edges[1] - edges[0]:.6g}" for edges in tiling.edges)
                + f", overlap {model.overlap:g}",
            ),
            (
                "tiles",
                f"{model.n_tiles_} with a model of their own"
                + ("" if model.coarse_ is None else ", the others the coarse model"),
            ),
            (
                "n_components",
                f"{', '.join(map(str, sizes))} {per}, {model.n_coefficients_} "
                "coefficients in all",
            ),
            ("weight_scale_", ", ".join(f"{scale:.4g}" for scale in scales)),
            ("alpha_", f"{min(alphas):.4g} to {max(alphas):.4g} ({per})"),
            ("hole fill", _fill_line(getattr(model, "hole_fill_", None))),
            (
                "domain_",
                ", ".join(
                    f"{'xy'[i] if len(box) == 2 else f'x{i}'} {low:.10g} to {high:.10g}"
                    for i, (low, high) in enumerate(box)
                ),
            ),
            ("training points", str(source.get("n_points", "unknown"))),
            ("crs", short_crs(source.get("crs")) or "unknown"),
            ("std", "none (no statistics)" if is_compact(model) else std_kind(model)),
        ]
    )


def _readable(value):
    """A number to 6 digits, a tuple of them (one per block of a multi-scale
    mapping, or per target) as ``(a, b)``, or n/a for None."""
    if value is None:
        return "n/a"
    if np.ndim(value):
        return f"({', '.join(f'{v:.6g}' for v in np.ravel(value))})"
    return f"{value:.6g}"


# The commands by name, each run with the parsed arguments.
COMMANDS = {
    "fit": _fit,
    "predict": _predict,
    "grid": grid_command,
    "info": _info,
    "demo": lambda args: demo(args=args),
}
