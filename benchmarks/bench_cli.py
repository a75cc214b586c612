"""What the ``rmr`` command costs over the same Python calls.

A synthetic terrain (``make_terrain(1_000_000, extent=10_000)``, seed 0) is
written as an ``x,y,z`` CSV, then turned into a 10 m GeoTIFF (1001 x 1001
cells over the square) three ways, each timed as the median of ``--repeats``
runs, taken in turns:

- ``rmr``: ``python -m rmr_sklearn fit CSV -o MODEL.skops`` then
  ``python -m rmr_sklearn grid MODEL.skops --spacing 10 -o GRID.tif``, as two
  processes (interpreter start, imports, saving and loading the model
  included);
- ``main()``: the same two commands called in this process (no start-up);
- Python: ``read_points``, ``RMRegressor(...).fit``, ``predict_grid`` and
  ``write_grid`` in this process (no model file);
- the same Python calls as a script, in one new process (its imports
  included);
- start-up: a process that only imports what a command imports
  (rmr_sklearn, skops, tifffile), which each of the two commands pays.

The ratio ``rmr`` / Python is the command's cost; the target is at most 1.5.

    python benchmarks/bench_cli.py [--n-points 1000000] [--n-components 500]
"""

import argparse
import functools
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from _common import median_time

import rmr_sklearn.io  # noqa: F401 (imported once, as a script's would be)
from rmr_sklearn._cli import main
from rmr_sklearn.datasets import make_terrain

EXTENT = 10_000.0
# What a command imports before it starts working.
IMPORTS = "import rmr_sklearn._cli._commands, skops.io, tifffile"
# The Python calls the two commands make (imports are done once, outside).
SCRIPT = """
import numpy as np
from rmr_sklearn import RMRegressor
from rmr_sklearn.io import read_points, write_grid
points = read_points({csv!r})
model = RMRegressor(n_components={n_components}, n_jobs=-1, random_state=0)
model.fit(points.X, points.z)
xs = ys = np.arange(0.0, {extent} + {spacing} / 2, {spacing})
write_grid({grid!r}, model.predict_grid(xs, ys), xs, ys)
"""


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-points", type=int, default=1_000_000)
    parser.add_argument("--n-components", type=int, default=500)
    parser.add_argument("--spacing", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=3)
    return parser.parse_args()


def main_bench():
    args = parse_args()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        csv = folder / "terrain.csv"
        X, z = make_terrain(args.n_points, extent=EXTENT, random_state=0)
        pd.DataFrame({"x": X[:, 0], "y": X[:, 1], "z": z}).to_csv(csv, index=False)
        model_path, grid_path = folder / "model.skops", folder / "grid.tif"
        region = ["0", str(EXTENT), "0", str(EXTENT)]
        fit_argv = [
            "fit",
            str(csv),
            "-o",
            str(model_path),
            "--n-components",
            str(args.n_components),
            "--seed",
            "0",
            "--quiet",
            "--force",  # each repeat replaces the last one's model
        ]
        grid_argv = [
            "grid",
            str(model_path),
            "--spacing",
            str(args.spacing),
            "--region",
            *region,
            "-o",
            str(grid_path),
            "--quiet",
            "--force",
        ]

        def command():
            for argv in (fit_argv, grid_argv):
                subprocess.run([sys.executable, "-m", "rmr_sklearn", *argv], check=True)

        def in_process():
            for argv in (fit_argv, grid_argv):
                assert main(argv) == 0

        script = SCRIPT.format(
            csv=str(csv),
            grid=str(grid_path),
            n_components=args.n_components,
            extent=EXTENT,
            spacing=args.spacing,
        )
        python_calls = functools.partial(exec, script, {})

        def python_script():
            subprocess.run([sys.executable, "-c", script], check=True)

        def start_up():
            subprocess.run([sys.executable, "-c", IMPORTS], check=True)

        ways = {
            "rmr (2 processes)": command,
            "main() in process": in_process,
            "Python calls": python_calls,
            "Python script": python_script,
            "start-up": start_up,
        }
        times = {name: [] for name in ways}
        for _ in range(args.repeats):
            for name, func in ways.items():
                times[name].append(median_time(func, 1)[0])
    started = time.strftime("%Y-%m-%d %H:%M")
    print(
        f"{args.n_points} points, n_components={args.n_components}, grid "
        f"{args.spacing:g} m over {EXTENT:g} m; median of {args.repeats} ({started})"
    )
    python = float(np.median(times["Python calls"]))
    for name, runs in times.items():
        median = float(np.median(runs))
        print(f"  {name:<20} {median:7.2f} s   ratio {median / python:.2f}")
    script = float(np.median(times["Python script"]))
    rmr = float(np.median(times["rmr (2 processes)"]))
    print(
        f"rmr / Python calls: {rmr / python:.2f}; rmr / Python script: "
        f"{rmr / script:.2f} (target: at most 1.5)"
    )


if __name__ == "__main__":
    main_bench()
