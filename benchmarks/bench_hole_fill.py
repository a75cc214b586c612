"""A candidate design for TiledRMR's holes, measured before it is built:
fill the cells far from the data with a biharmonic surface anchored on the
data, and blend it in by the distance to the data.

For each of ``bench_holes.py``'s scenarios (and the issue's synthetic terrain
at three seeds), ``TiledRMR(random_state=0)`` is fitted on the training rows.
The training rows' mean target in each cell of a raster of at most 256 cells
a side (the coverage raster's size) anchors a surface that minimises the
squared discrete Laplacian over the empty cells (a biharmonic fill, one
sparse solve). A point at distance d from the nearest training point is
predicted as ``(1 - w) model + w fill`` with w rising smoothly from 0 at
``--near`` to 1 at ``--far`` median spacings (default 1.5 and 3). The table
gives the RMSE at the gaps and in each hole of the model alone, of the blend
and of cubic griddata, and the seconds the fill took.

    python benchmarks/bench_hole_fill.py [--only dem window ...] [--near 1.5 --far 3]
"""

import argparse
import time
import warnings

import numpy as np
from _common import DEFAULT_PLANET
from _holes import (
    SEED,
    cut,
    dem_holes,
    dem_window_hole,
    planet_hole,
    terrain_holes,
    terrain_seed_hole,
)
from scipy import sparse
from scipy.interpolate import RegularGridInterpolator, griddata
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from rmr_sklearn import TiledRMR

RASTER_CELLS = 256


def grid_laplacian(nx, ny):
    """The 5-point Laplacian of an nx x ny raster, reflecting at its edges."""

    def path(n):
        diagonal = np.full(n, 2.0)
        diagonal[[0, -1]] = 1.0
        return sparse.diags([diagonal, -np.ones(n - 1), -np.ones(n - 1)], [0, -1, 1])

    return (
        sparse.kron(path(nx), sparse.identity(ny))
        + sparse.kron(sparse.identity(nx), path(ny))
    ).tocsr()


def biharmonic_fill(values, known):
    """``values`` where ``known``; elsewhere the values that minimise the
    squared discrete Laplacian of the whole raster."""
    laplacian = grid_laplacian(*values.shape)
    system = (laplacian @ laplacian).tocsr()
    unknown, known = ~known.ravel(), known.ravel()
    rhs = -(system[unknown][:, known] @ values.ravel()[known])
    filled = values.ravel().copy()
    filled[unknown] = spsolve(system[unknown][:, unknown].tocsc(), rhs)
    return filled.reshape(values.shape)


def fill_of(X, y):
    """The fill raster of the points X (n, 2) with targets y, as an
    interpolator."""
    low, high = X.min(axis=0), X.max(axis=0)
    cell = float(np.max(high - low)) / (RASTER_CELLS - 1)
    axes = [np.arange(low[k], high[k] + cell, cell) for k in (0, 1)]
    shape = (len(axes[0]), len(axes[1]))
    index = np.clip(np.rint((X - low) / cell).astype(int), 0, np.array(shape) - 1)
    sums, counts = np.zeros(shape), np.zeros(shape)
    np.add.at(sums, (index[:, 0], index[:, 1]), y)
    np.add.at(counts, (index[:, 0], index[:, 1]), 1.0)
    means = np.where(counts > 0, sums / np.maximum(counts, 1.0), 0.0)
    return RegularGridInterpolator(axes, biharmonic_fill(means, counts > 0))


def measure(name, data, near, far):
    X, y, holes = data
    train, gaps, in_hole = cut(X, y, holes, SEED)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = TiledRMR(random_state=SEED).fit(X[train], y[train])
        tree = cKDTree(X[train])
        spacing = float(np.median(tree.query(X[train][:5000], k=2)[0][:, 1]))
        start = time.perf_counter()
        fill = fill_of(X[train], y[train])
        fill_s = time.perf_counter() - start
        cells = []
        regions = [("gaps", gaps)] + [
            (f"hole {side:.4g}", mask)
            for (_, _, side), mask in zip(holes, in_hole, strict=True)
        ]
        for label, mask in regions:
            Xq, yq = X[mask], y[mask]
            predicted = model.predict(Xq)
            ramp = np.clip((tree.query(Xq)[0] / spacing - near) / (far - near), 0, 1)
            weight = ramp * ramp * (3 - 2 * ramp)
            blended = (1 - weight) * predicted + weight * fill(Xq)
            cubic = griddata(X[train], y[train], Xq, method="cubic")

            def rmse(values, truth=yq):
                return float(np.sqrt(np.nanmean((values - truth) ** 2)))

            cells.append(
                f"{name:<10}{label:<12}{rmse(predicted):>10.4g}{rmse(blended):>10.4g}"
                f"{rmse(cubic):>10.4g}{fill_s:>8.2f}"
            )
    print("\n".join(cells), flush=True)


def main():
    scenarios = {
        "dem": dem_holes,
        "window": dem_window_hole,
        "terrain": terrain_holes,
        "planet": lambda: planet_hole(DEFAULT_PLANET),
        **{f"terrain-{s}": (lambda s=s: terrain_seed_hole(s)) for s in (0, 1, 2)},
    }
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=list(scenarios))
    parser.add_argument("--near", type=float, default=1.5)
    parser.add_argument("--far", type=float, default=3.0)
    args = parser.parse_args()
    print(
        f"{'data':<10}{'region':<12}{'TiledRMR':>10}{'+ fill':>10}{'cubic':>10}"
        f"{'fill s':>8}"
    )
    for name, scenario in scenarios.items():
        if args.only is None or name in args.only:
            data = scenario()
            if data is None:
                print(f"{name}: data not found, skipped")
                continue
            measure(name, data, args.near, args.far)


if __name__ == "__main__":
    main()
