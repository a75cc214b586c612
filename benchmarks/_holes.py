"""The hole scenarios shared by ``bench_holes.py``, ``bench_uncertainty.py``
and ``bench_hole_fill.py``: terrains with square holes cut out, and how their
rows are split into training rows, gaps and holes."""

from pathlib import Path

import numpy as np

from rmr_sklearn.datasets import load_jacksboro_dem, load_xyz, make_terrain

SEED = 0
GAP_SHARE = 0.1


def cut(X, y, holes, seed):
    """Split into training rows, gap rows and one row set per hole.

    ``holes`` are squares ``(x_min, y_min, side)``; the gaps are a random
    ``GAP_SHARE`` of the rows in no hole.
    """
    in_hole = [
        (X[:, 0] >= x0)
        & (X[:, 0] < x0 + side)
        & (X[:, 1] >= y0)
        & (X[:, 1] < y0 + side)
        for x0, y0, side in holes
    ]
    outside = ~np.any(in_hole, axis=0)
    rng = np.random.RandomState(seed)
    gaps = outside & (rng.uniform(size=len(y)) < GAP_SHARE)
    train = outside & ~gaps
    return train, gaps, in_hole


def dem_holes():
    """The whole jacksboro DEM, every other cell kept, and holes of 10, 25
    and 50 cells of the full DEM, apart from each other: ``(X, y, holes)``."""
    dem = load_jacksboro_dem()
    rows, cols = dem.grid_shape
    keep = np.arange(rows * cols).reshape(rows, cols)[::2, ::2].ravel()
    X, y = dem.data[keep], dem.target[keep]
    dx = abs(dem.data[1, 0] - dem.data[0, 0])
    dy = abs(dem.data[cols, 1] - dem.data[0, 1])
    cell = float(np.hypot(dx, dy) / np.sqrt(2))
    width, height = np.ptp(X, axis=0)
    holes = [
        (0.15 * width, 0.2 * height, 10 * cell),
        (0.6 * width, 0.15 * height, 25 * cell),
        (0.35 * width, 0.55 * height, 50 * cell),
    ]
    return X, y, holes


def dem_central_hole():
    """The whole jacksboro DEM with a 13.8 km square cut out of its centre,
    a fifth of its points (the command-line walk-through of the issue "What a
    terrain user meets at the command line"): ``(X, y, holes)``."""
    dem = load_jacksboro_dem()
    X, y = dem.data, dem.target
    centre = X.min(axis=0) + np.ptp(X, axis=0) / 2
    side = 13_800.0
    return X, y, [(centre[0] - side / 2, centre[1] - side / 2, side)]


def dem_window_hole():
    """The size of the throwaway experiment that motivated multi-scale
    mappings: an 87 x 61 cell window of the DEM, half its cells kept, one
    hole of 16 x 16 cells: ``(X, y, holes)``."""
    dem = load_jacksboro_dem()
    rows, cols = dem.grid_shape
    cells = np.arange(rows * cols).reshape(rows, cols)[100:161, 150:237].ravel()
    keep = cells[np.random.RandomState(SEED).uniform(size=cells.size) < 0.5]
    X, y = dem.data[keep], dem.target[keep]
    cell = float(abs(dem.data[1, 0] - dem.data[0, 0]))
    low, span = X.min(axis=0), np.ptp(X, axis=0)
    return X, y, [(low[0] + 0.4 * span[0], low[1] + 0.35 * span[1], 16 * cell)]


def terrain_holes():
    """A synthetic terrain (1000 m, 20,000 points, noise 1 m) with holes of
    80 and 160 m: ``(X, y, holes)``."""
    X, y = make_terrain(20_000, extent=1000.0, noise=1.0, random_state=SEED)
    return X, y, [(150.0, 600.0, 80.0), (500.0, 250.0, 160.0)]


def terrain_seed_hole(seed):
    """The issue's synthetic terrain (1000 m, 20,000 points) at ``seed``, with
    one 160 m hole at a corner drawn from the seed: ``(X, y, holes)``."""
    X, y = make_terrain(20_000, extent=1000.0, random_state=seed)
    corner = np.random.RandomState(seed).uniform(100.0, 740.0, 2)
    return X, y, [(corner[0], corner[1], 160.0)]


def planet_hole(path):
    """The planet data at ``path`` with a square hole of a tenth of its
    extent near its centre: ``(X, y, holes)``; None when the file is absent."""
    if not Path(path).is_file():
        return None
    planet = load_xyz(path)
    X, y = planet.data, planet.target
    low, span = X.min(axis=0), np.ptp(X, axis=0)
    side = 0.1 * float(span.max())
    return X, y, [(low[0] + 0.45 * span[0], low[1] + 0.45 * span[1], side)]


def hole_scenarios(planet_path):
    """Every scenario by name, as a function that loads it (planet's from
    ``planet_path``, None when absent), in the order the tables print them."""
    return {
        "planet": lambda: planet_hole(planet_path),
        "dem": dem_holes,
        "window": dem_window_hole,
        "terrain": terrain_holes,
        **{f"terrain-{s}": (lambda s=s: terrain_seed_hole(s)) for s in (0, 1, 2)},
    }
