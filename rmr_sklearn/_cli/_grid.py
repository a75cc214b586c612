"""``rmr grid``: a raster of a saved model, masked where the model follows no
data, with the standard deviations in steps that report their progress."""

import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from rmr_sklearn._cli._errors import UsageError
from rmr_sklearn._cli._output import print_table, stderr_is_terminal
from rmr_sklearn._cli._steps import (
    check_outputs,
    check_std,
    check_suffix,
    load,
    set_threads,
    std_kind,
)
from rmr_sklearn._domain import COVERAGE_CELLS, OutsideDomainWarning
from rmr_sklearn.io import short_crs, write_grid

__all__ = ["default_mask_distance", "grid_command"]

GRID_SUFFIXES = (".tif", ".tiff", ".asc", ".npy", ".png")
# A grid larger than this is almost surely a spacing typo (metres for km).
_MAX_GRID_CELLS = 100_000_000
# The default mask: this many median point spacings from the nearest point.
MASK_SPACINGS = 3
# The standard deviations are computed in at most this many pieces, of at
# least _STD_PIECE_CELLS cells: each piece builds the posterior again (a
# factorisation of M x M, 0.1 s at M = 2000), which pieces of fewer cells
# spent most of their time on, and which made the first piece's time, times
# the pieces, up to 12 times the std's (64 cells: 12 s estimated, 1 s taken).
_STD_PIECES = 20
_STD_PIECE_CELLS = 50_000


def default_mask_distance(model):
    """``--mask-distance auto``: the distance beyond which the model follows
    no data, and how it was found.

    ``MASK_SPACINGS`` times the median spacing of the points that ``rmr fit``
    recorded, but at least the diagonal of a cell of the coverage raster the
    distances are measured on (so that no cell among the data is masked).
    """
    box = np.asarray(model.domain_, dtype=np.float64)
    cell = float((box[:, 1] - box[:, 0]).max()) / COVERAGE_CELLS
    floor = math.sqrt(2) * cell
    spacing = (getattr(model, "point_cloud_", None) or {}).get("spacing")
    if spacing:
        distance = max(MASK_SPACINGS * spacing, floor)
        how = f"{MASK_SPACINGS} x the points' median spacing {spacing:.4g}"
        if distance > MASK_SPACINGS * spacing:
            how = f"the model's coverage resolution (points {spacing:.4g} apart)"
        return distance, how
    return 2 * floor, "2 cells of the model's coverage raster (no spacing recorded)"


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
    (dxmin, dxmax), (dymin, dymax) = np.asarray(model.domain_, dtype=np.float64)
    if args.region is None:
        return float(dxmin), float(dxmax), float(dymin), float(dymax)
    xmin, xmax, ymin, ymax = args.region
    for name, low, high in (("x", xmin, xmax), ("y", ymin, ymax)):
        if not low < high:
            raise UsageError(
                f"--region {name.upper()}MIN must be less than {name.upper()}MAX; "
                f"got {low:.10g} and {high:.10g}."
            )
    if xmax < dxmin or xmin > dxmax or ymax < dymin or ymin > dymax:
        raise UsageError(
            f"--region lies entirely outside the model's data (x {dxmin:.10g} to "
            f"{dxmax:.10g}, y {dymin:.10g} to {dymax:.10g}), where it predicts "
            "nothing meaningful; choose a region that overlaps it."
        )
    return xmin, xmax, ymin, ymax


def _mask(args, model):
    """The mask distance (None: no mask) and how it was chosen."""
    if args.mask_distance == "none":
        return None, "--mask-distance none"
    if args.mask_distance == "auto":
        distance, how = default_mask_distance(model)
        return distance, f"auto, {how}"
    return args.mask_distance, "as given"


def _std_in_pieces(model, xs, ys, masked, quiet, prog):
    """The standard deviations at the grid's cells not ``masked``, in
    pieces, with an estimate of their cost after the first (its time, when
    it is the only one) and a bar on a terminal."""
    from rmr_sklearn._model import grid_points

    std = np.full((ys.size, xs.size), np.nan)
    cells = np.flatnonzero(~masked.ravel()) if masked is not None else None
    points = grid_points(xs, ys)
    if cells is not None:
        points = points[cells]
    n_pieces = min(_STD_PIECES, max(1, math.ceil(len(points) / _STD_PIECE_CELLS)))
    pieces = np.array_split(np.arange(len(points)), n_pieces)
    bar = None
    start = time.perf_counter()
    values = []
    with warnings.catch_warnings():
        # predict_grid warned already for the cells outside the domain.
        warnings.simplefilter("ignore", OutsideDomainWarning)
        for i, piece in enumerate(pieces):
            values.append(model.predict(points[piece], return_std=True)[1])
            if i == 0 and not quiet:
                seconds = time.perf_counter() - start
                cost = (
                    f"{seconds:.2g} s"
                    if n_pieces == 1
                    else f"about {seconds * len(points) / len(piece):.0f} s"
                )
                print(
                    f"{prog}: --std at {len(points):,} cells: {cost} "
                    "(n_cells x M**2 operations)",
                    file=sys.stderr,
                    flush=True,
                )
                bar = _bar(len(pieces), prog) if n_pieces > 1 else None
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    flat = std.reshape(-1)
    flat[cells if cells is not None else slice(None)] = np.concatenate(values)
    return std


def _bar(total, prog):
    if not stderr_is_terminal():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=total, desc=f"{prog} --std", file=sys.stderr, leave=False)


def grid_command(args):
    """``rmr grid``."""
    check_suffix(args.output, GRID_SUFFIXES, "the raster")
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
    if args.interval is not None and not model.is_calibrated:
        raise UsageError(
            f"{args.model} holds a model that was not calibrated; fit it with "
            "rmr fit --calibrate to write --interval bounds."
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
    mask_distance, how = _mask(args, model)
    start = time.perf_counter()
    values = model.predict_grid(xs, ys, mask_distance=mask_distance)
    seconds = time.perf_counter() - start
    masked = np.isnan(values) if mask_distance is not None else None
    if masked is not None and masked.all():
        raise UsageError(
            f"every cell of the grid is farther than {mask_distance:.4g} from the "
            "model's data; choose a --region over the data, or a larger "
            "--mask-distance."
        )
    grids = [values]
    if args.std:
        start = time.perf_counter()
        grids.append(_std_in_pieces(model, xs, ys, masked, args.quiet, args.prog))
        std_seconds = time.perf_counter() - start
    if args.interval is not None:
        grids += model.predict_grid_interval(
            xs, ys, coverage=args.interval, mask_distance=mask_distance
        )
    crs = (getattr(model, "point_cloud_", None) or {}).get("crs")
    is_geotiff = Path(args.output).suffix.lower() in (".tif", ".tiff")
    for path, grid in zip(outputs, grids, strict=True):
        write_grid(path, grid, xs, ys, **({"crs": crs} if is_geotiff else {}))
    if args.quiet:
        return
    rows = [
        (
            "grid",
            f"{ys.size} rows (y) x {xs.size} columns (x) of cells at spacing "
            f"{args.spacing:.10g}",
        ),
        ("region", f"x {xs[0]:.10g} to {xs[-1]:.10g}, y {ys[0]:.10g} to {ys[-1]:.10g}"),
        ("predict time", f"{seconds:.2f} s"),
    ]
    if args.std:
        rows.append(("std time", f"{std_seconds:.2f} s"))
        rows.append(("std", std_kind(model)))
    if mask_distance is None:
        rows.append(("masked", "none (--mask-distance none)"))
    else:
        rows.append(
            (
                "masked",
                f"{int(masked.sum())} of {masked.size} cells farther than "
                f"{mask_distance:.4g} from the data ({how}; --mask-distance "
                "D or none changes it)",
            )
        )
    if is_geotiff:
        rows.append(("crs", short_crs(crs) or "unknown (none in the point file)"))
    rows.append(("written", ", ".join(str(path) for path in outputs)))
    print_table(rows)


def _suffixed(path, tail):
    path = Path(path)
    return path.with_name(f"{path.stem}{tail}{path.suffix}")
