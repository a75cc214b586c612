"""TiledRMR's hole fill, measured: the tiles alone (``hole_fill=None``)
against the default biharmonic fill, and linear and cubic griddata (their
NaN outside the points' hull left out), at the gaps and in the holes of
every hole scenario (``bench_holes.py``'s, the synthetic terrain at three
seeds, and the whole DEM with a 13.8 km square cut out of its centre, the
command line's walk-through).

The fill is the surface of least squared Laplacian through the training
rows, anchored per cell of the coverage raster (cells of about a point
spacing); it takes over from the tiles between 0.75 and 2 point spacings
from the data. The table gives each region's RMSE and the seconds the fill took
(its cell sums and its sparse solve, within the fit).

    python benchmarks/bench_hole_fill.py [--only dem window ...] [--planet PATH]
"""

import argparse
import time
import warnings

import numpy as np
from _common import DEFAULT_PLANET
from _holes import SEED, cut, dem_central_hole, hole_scenarios
from scipy.interpolate import griddata

from rmr_sklearn import TiledRMR
from rmr_sklearn._domain import Coverage, bounding_box
from rmr_sklearn._hole_fill import cell_sums, fill_holes


def measure(name, data):
    X, y, holes = data
    train, gaps, in_hole = cut(X, y, holes, SEED)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        filled = TiledRMR(random_state=SEED).fit(X[train], y[train])
        bare = TiledRMR(hole_fill=None, random_state=SEED).fit(X[train], y[train])
    # The fill's own time: what the fit added to the tiles'.
    start = time.perf_counter()
    coverage = Coverage.of_points(X[train], bounding_box(X[train]))
    (sums,) = cell_sums(X[train], y[train], None, coverage)
    fill_holes(sums)
    fill_s = time.perf_counter() - start
    regions = [("gaps", gaps)] + [
        (f"hole {side:.4g}", mask)
        for (_, _, side), mask in zip(holes, in_hole, strict=True)
    ]
    for label, mask in regions:
        Xq, yq = X[mask], y[mask]
        linear, cubic = (
            griddata(X[train], y[train], Xq, method=method)
            for method in ("linear", "cubic")
        )

        def rmse(values, truth=yq):
            return float(np.sqrt(np.nanmean((values - truth) ** 2)))

        print(
            f"{name:<12}{label:<12}{rmse(bare.predict(Xq)):>10.4g}"
            f"{rmse(filled.predict(Xq)):>10.4g}{rmse(linear):>10.4g}"
            f"{rmse(cubic):>10.4g}{fill_s:>8.2f}",
            flush=True,
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planet", default=str(DEFAULT_PLANET))
    scenarios = {
        **hole_scenarios(parser.parse_known_args()[0].planet),
        "dem-centre": dem_central_hole,
    }
    parser.add_argument("--only", nargs="+", choices=list(scenarios))
    args = parser.parse_args()
    header = f"{'data':<12}{'region':<12}{'no fill':>10}{'fill':>10}{'linear':>10}"
    print(f"{header}{'cubic':>10}{'fill s':>8}")
    for name, scenario in scenarios.items():
        if args.only is None or name in args.only:
            data = scenario()
            if data is None:
                print(f"{name}: data not found, skipped")
                continue
            measure(name, data)


if __name__ == "__main__":
    main()
