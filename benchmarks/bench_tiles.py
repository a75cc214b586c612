"""Tiled models against one global model and the gridding interpolators.

The jacksboro DEM with the demo's split (70/30, ``random_state=0``): every
method is fitted on the training points and scored on the test points. The
rows:

- scipy's ``griddata`` (cubic, linear) and KNN (10 neighbours, distance
  weights), which keep all the points;
- ``RMRegressor()`` with its defaults (M = 2000): one global model;
- ``TiledRMR()`` with its defaults, and variants that show how the design
  was chosen: independent draws of the weights instead of Halton points,
  and other overlaps.

For each tiled model: its tiles, coefficients (at most one per three training
points by default), fit time against ``RMRegressor()``'s in the same run,
and the seams: the RMSE of the test points in the tiles' overlaps (where two
or more tiles blend) against the RMSE elsewhere, and the edges: on an
806 x 688 ``predict_grid``, the mean absolute second difference across the
columns (rows) inside the tiles' blending ramps over its median elsewhere,
along x and y. A tile edge a hillshade shows raises it; cubic griddata's
surface gives 1.02-1.04 at the same places. ``--hillshade PATH`` writes a
hillshade of the default tiled model's ``predict_grid`` (look for tile
edges). ``--planet`` also compares ``TiledRMR()`` with ``RMRegressor()`` on
planet's 70/30 split (skipped when the file is absent).

    python benchmarks/bench_tiles.py [--hillshade PATH] [--planet PATH]
"""

import argparse
import time
import warnings

import numpy as np
from _common import DEFAULT_PLANET, planet_split
from scipy.interpolate import griddata
from sklearn.model_selection import train_test_split
from sklearn.neighbors import KNeighborsRegressor

from rmr_sklearn import RMRegressor, TiledRMR
from rmr_sklearn.datasets import load_jacksboro_dem


def rmse(error):
    return float(np.sqrt(np.mean(error**2)))


def seams(model, X_test, error):
    """RMSE of the test points where tiles blend, and elsewhere."""
    weights = [
        model.tiling_.axis_weights(axis, X_test[:, axis]).max(axis=1)
        for axis in range(X_test.shape[1])
    ]
    blended = np.any(np.array(weights) < 1 - 1e-12, axis=0)
    return rmse(error[blended]), rmse(error[~blended])


def grid_axes(X):
    """The 806 x 688 grid over X's box that the edges and the hillshade use."""
    return (
        np.linspace(X[:, 0].min(), X[:, 0].max(), 806),
        np.linspace(X[:, 1].min(), X[:, 1].max(), 688),
    )


def edge_contrast(model, X):
    """Per axis, the mean absolute second difference of ``predict_grid``
    across the grid columns (rows) inside a blending ramp, over its median
    elsewhere."""
    xs, ys = grid_axes(X)
    grid = model.predict_grid(xs, ys)
    contrast = []
    for axis, (coords, values) in enumerate(((xs, grid), (ys, grid.T))):
        bend = np.abs(values[:, 2:] - 2 * values[:, 1:-1] + values[:, :-2])
        profile, inner = bend.mean(axis=0), coords[1:-1]
        half = max(model.tiling_.overlap[axis], coords[1] - coords[0])
        in_ramp = np.zeros(inner.size, dtype=bool)
        for cut in model.tiling_.edges[axis][1:-1]:
            in_ramp |= np.abs(inner - cut) <= half
        contrast.append(float(profile[in_ramp].mean() / np.median(profile[~in_ramp])))
    return contrast


def timed_fit(model, X, y):
    start = time.perf_counter()
    model.fit(X, y)
    return model, time.perf_counter() - start


def dem_table(args):
    dem = load_jacksboro_dem()
    X_train, X_test, y_train, y_test = train_test_split(
        dem.data, dem.target, test_size=0.3, random_state=0
    )
    n_train = len(y_train)
    print(f"jacksboro DEM: {n_train} training, {len(y_test)} test points")
    print(
        f"{'method':42s} {'RMSE m':>7s} {'coefs':>7s} {'fit s':>6s} {'x global':>8s}"
        f" {'seam m':>7s} {'core m':>7s} {'edges x, y':>11s}"
    )
    for method in ("cubic", "linear"):
        start = time.perf_counter()
        predicted = griddata(X_train, y_train, X_test, method=method)
        outside = np.isnan(predicted)  # outside the hull: the nearest point
        predicted[outside] = griddata(
            X_train, y_train, X_test[outside], method="nearest"
        )
        seconds = time.perf_counter() - start
        print(
            f"{'griddata ' + method:42s} {rmse(predicted - y_test):7.2f} "
            f"{'all':>7s} {seconds:6.1f}"
        )
    knn = KNeighborsRegressor(10, weights="distance").fit(X_train, y_train)
    print(
        f"{'KNN (10, distance)':42s} {rmse(knn.predict(X_test) - y_test):7.2f} "
        f"{'all':>7s}"
    )
    global_model, global_seconds = timed_fit(
        RMRegressor(random_state=0), X_train, y_train
    )
    print(
        f"{'RMRegressor()':42s} {rmse(global_model.predict(X_test) - y_test):7.2f} "
        f"{global_model.mapping_.n_components:7d} {global_seconds:6.1f} {1.0:8.2f}"
    )
    variants = [
        ("TiledRMR() (default)", TiledRMR(random_state=0)),
        (
            "  sampling='random' (independent draws)",
            TiledRMR(RMRegressor(n_components=500, sampling="random"), random_state=0),
        ),
        ("  overlap=0.03", TiledRMR(overlap=0.03, random_state=0)),
        ("  overlap=0.05", TiledRMR(overlap=0.05, random_state=0)),
        ("  overlap=0.1", TiledRMR(overlap=0.1, random_state=0)),
        (
            "  n_components=320 per tile",
            TiledRMR(RMRegressor(n_components=320, sampling="halton"), random_state=0),
        ),
    ]
    default = None
    for name, model in variants:
        model, seconds = timed_fit(model, X_train, y_train)
        error = model.predict(X_test) - y_test
        seam, core = seams(model, X_test, error)
        edges = edge_contrast(model, dem.data)
        print(
            f"{name:42s} {rmse(error):7.2f} {model.n_coefficients_:7d} "
            f"{seconds:6.1f} {seconds / global_seconds:8.2f} {seam:7.2f} {core:7.2f}"
            f" {edges[0]:5.2f} {edges[1]:5.2f}",
            flush=True,
        )
        default = default or model
    print(
        f"default tiling {default.tiling_.shape}, {default.n_tiles_} tiles, "
        f"budget {n_train // 3} coefficients (one per three points)"
    )
    if args.hillshade:
        write_hillshade(default, dem.data, args.hillshade)


def write_hillshade(model, X, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LightSource

    xs, ys = grid_axes(X)
    grid = model.predict_grid(xs, ys)
    shade = LightSource(azdeg=315, altdeg=45).hillshade(
        grid, dx=xs[1] - xs[0], dy=ys[1] - ys[0], vert_exag=3
    )
    plt.imsave(path, shade[::-1], cmap="gray")
    print(f"hillshade of predict_grid written to {path}")


def planet_table(path):
    split = planet_split(path)
    if split is None:
        return
    X_train, X_test, y_train, y_test = split
    print(f"planet: {len(y_train)} training points")
    for name, model in (
        ("RMRegressor()", RMRegressor(random_state=0)),
        ("TiledRMR()", TiledRMR(random_state=0)),
    ):
        model, seconds = timed_fit(model, X_train, y_train)
        mse = float(np.mean((model.predict(X_test) - y_test) ** 2))
        print(f"{name:42s} test MSE {mse:.5f}  fit {seconds:.1f} s")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hillshade", default=None)
    parser.add_argument("--planet", default=str(DEFAULT_PLANET))
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    dem_table(args)
    planet_table(args.planet)


if __name__ == "__main__":
    main()
