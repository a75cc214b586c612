"""The commands that work on files: fit, predict, grid and info."""

import math
import os
import time
from importlib.util import find_spec
from pathlib import Path

import numpy as np

from rmr_sklearn._cli._demo import demo
from rmr_sklearn._cli._errors import UsageError
from rmr_sklearn._cli._output import print_table, progress, size
from rmr_sklearn._cli._steps import (
    MODEL_SUFFIXES,
    check_outputs,
    check_std,
    check_suffix,
    is_compact,
    load,
    read,
    regressor,
    set_threads,
)
from rmr_sklearn.io import save_model, write_grid, write_npy
from rmr_sklearn.io._safe import atomic_write

_GRID_SUFFIXES = (".tif", ".tiff", ".asc", ".npy", ".png")
_TABLE_SUFFIXES = (".xyz", ".txt", ".csv", ".npy")
# A grid larger than this is almost surely a spacing typo (metres for km).
_MAX_GRID_CELLS = 100_000_000


def _fit(args):
    check_suffix(args.output, MODEL_SUFFIXES, "the model file")
    check_outputs([args.output], [args.points], force=args.force)
    if Path(args.output).suffix.lower() == ".skops" and not find_spec("skops"):
        # Before the fit, which would otherwise be lost at the save.
        raise ImportError(
            f"{args.output} is a .skops file, which needs skops; install it with "
            'pip install "rmr_sklearn[cli]", or write a .pkl file.'
        )
    points = read(args, args.points)
    X = points.X.astype(np.float32) if args.float32 else points.X
    model = regressor(
        args,
        activation=args.activation,
        weight_distribution=args.weight_distribution,
        algorithm=args.algorithm,
    )
    start = time.perf_counter()
    with progress(len(points.z), args.quiet, "fit"):
        model.fit(X, points.z)
    seconds = time.perf_counter() - start
    if args.calibrate:
        with progress(len(points.z), args.quiet, "calibrate"):
            model.calibrate(X, points.z)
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
    print_table(
        [
            ("points", f"{len(points.z)} from {points.path}{dropped}"),
            ("fit time", f"{seconds:.2f} s"),
            ("n_components", str(args.n_components)),
            ("alpha_", f"{model.alpha_:.4g}"),
            ("weight_scale_", f"{model.weight_scale_:.4g}"),
            ("model", f"{args.output}: {size(os.path.getsize(args.output))}, {kept}"),
        ]
    )


def _predict(args):
    check_suffix(args.output, _TABLE_SUFFIXES, "the output file")
    check_outputs([args.output], [args.model, args.points], force=args.force)
    model = load(args.model, allow_pickle=args.allow_pickle)
    if args.std:
        check_std(model, args.model)
    set_threads(model, args.n_jobs)
    points = read(args, args.points)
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
    rmse = float(np.sqrt(np.mean((z_pred - points.z) ** 2)))
    rows = [
        ("points", f"{len(points.z)} from {points.path}"),
        ("predict time", f"{seconds:.2f} s"),
        ("RMSE", f"{rmse:.4g} against the file's z"),
    ]
    if args.std:
        rows.append(("mean std", f"{float(np.mean(z_std)):.4g}"))
    rows.append(("written", f"{args.output} ({' '.join(names)})"))
    print_table(rows)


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
    check_suffix(args.output, _GRID_SUFFIXES, "the raster")
    outputs = [args.output]
    if args.std:
        outputs.append(_suffixed(args.output, "_std"))
    if args.interval is not None:
        outputs += [_suffixed(args.output, tail) for tail in ("_lower", "_upper")]
    check_outputs(outputs, [args.model], force=args.force)
    model = load(args.model, allow_pickle=args.allow_pickle)
    if getattr(model, "n_features_in_", None) != 2:
        raise UsageError(
            f"{args.model} holds a model of {model.n_features_in_} input columns; "
            "a grid needs one of x and y."
        )
    if args.std or args.interval is not None:
        check_std(model, args.model)
    set_threads(model, args.n_jobs)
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
    grids = list(result) if args.std else [result]
    if args.interval is not None:
        try:
            grids += model.predict_grid_interval(
                xs, ys, coverage=args.interval, mask_distance=args.mask_distance
            )
        except ValueError as exc:
            raise UsageError(
                f"{args.model} holds a model that was not calibrated; fit it with "
                "rmr fit --calibrate to write --interval bounds."
            ) from exc
    crs = (getattr(model, "point_cloud_", None) or {}).get("crs")
    is_geotiff = Path(args.output).suffix.lower() in (".tif", ".tiff")
    for path, values in zip(outputs, grids, strict=True):
        write_grid(path, values, xs, ys, **({"crs": crs} if is_geotiff else {}))
    if args.quiet:
        return
    values = grids[0]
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
    rows.append(("written", ", ".join(str(path) for path in outputs)))
    print_table(rows)


def _info(args):
    model = load(args.model, allow_pickle=args.allow_pickle)
    name = type(model).__name__
    mapping = model.mapping_
    source = getattr(model, "point_cloud_", None) or {}
    stats = getattr(model, "stats_", None)
    n_points = stats.n_samples if stats is not None else source.get("n_points")
    if stats is not None:
        kept = "kept (--std and continued fits work)"
    elif is_compact(model):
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
            ("crs", source.get("crs") or "unknown"),
            ("statistics", kept),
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


def _suffixed(path, tail):
    path = Path(path)
    return path.with_name(f"{path.stem}{tail}{path.suffix}")


# The commands by name, each run with the parsed arguments.
COMMANDS = {
    "fit": _fit,
    "predict": _predict,
    "grid": _grid,
    "info": _info,
    "demo": lambda args: demo(args=args),
}
