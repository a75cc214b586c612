"""Threads and BLAS: a direct fit with fixed hyperparameters on every core.

Each setting runs in a fresh subprocess, because a BLAS library reads its
thread count when it loads:

- ``BLAS 1``: ``OMP_NUM_THREADS=1``, one Python thread (``n_jobs=None``);
- ``BLAS all``: the BLAS libraries' own default (every core), ``n_jobs=None``:
  what a user gets without setting anything;
- ``n_jobs=-1``, with ``BLAS 1`` and ``BLAS all``: the blocks summed on Python
  threads, each with a single-threaded BLAS.

A ``RMRegressor(weight_scale=5, alpha=1e-2, algorithm="direct")`` is fitted on
a 2-d sine of each size; times are medians of ``--repeats`` fits, and the
speed-up is against ``BLAS 1`` in the same run. ``--compare PATH`` times the
package of another checkout too (put first on ``sys.path``), so that a change
can be judged in one run.

    python benchmarks/bench_threads.py [--repeats 5] [--compare PATH] [--quick]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

SIZES = [(1000, 1000), (10000, 1000), (40000, 1000), (10000, 2000), (40000, 2000)]
QUICK_SIZES = [(2000, 500), (10000, 500)]
SETTINGS = [
    ("BLAS 1", {"OMP_NUM_THREADS": "1"}, None),
    ("BLAS all", {}, None),
    ("BLAS 1, n_jobs=-1", {"OMP_NUM_THREADS": "1"}, -1),
    ("BLAS all, n_jobs=-1", {}, -1),
]

FIT_SCRIPT = """
import json, sys, time
import numpy as np
from rmr_sklearn import RMRegressor
sizes, n_jobs, repeats = json.loads(sys.argv[1])
rng = np.random.RandomState(0)
seconds = []
for n, M in sizes:
    X = rng.uniform(size=(n, 2))
    y = np.sin(6 * X[:, 0]) * np.cos(4 * X[:, 1]) + 0.1 * rng.randn(n)
    model = RMRegressor(n_components=M, weight_scale=5.0, alpha=1e-2,
                        algorithm="direct", n_jobs=n_jobs, random_state=0)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model.fit(X, y)
        times.append(time.perf_counter() - start)
    seconds.append(float(np.median(times)))
print(json.dumps(seconds))
"""


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--compare", default=None, help="another checkout's root")
    parser.add_argument("--quick", action="store_true", help="small sizes")
    return parser.parse_args()


def fit_seconds(sizes, env, n_jobs, repeats, checkout):
    """Median fit seconds of each size, in a subprocess with ``env`` set and
    the package of ``checkout`` first on its path."""
    environment = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    environment.update(env)
    environment["PYTHONPATH"] = os.pathsep.join(
        [checkout, environment.get("PYTHONPATH", "")]
    )
    result = subprocess.run(
        [sys.executable, "-c", FIT_SCRIPT, json.dumps([sizes, n_jobs, repeats])],
        env=environment,
        capture_output=True,
        text=True,
        check=True,
        # Not this folder: the package must come from the checkout asked for.
        cwd=tempfile.gettempdir(),
    )
    return json.loads(result.stdout)


def main():
    args = parse_args()
    sizes = QUICK_SIZES if args.quick else SIZES
    codes = [("this checkout", str(Path(__file__).resolve().parents[1]))]
    if args.compare:
        codes.append((args.compare, os.path.abspath(args.compare)))
    print(
        f"direct fits of a 2-d sine; median of {args.repeats} fits; "
        f"{os.cpu_count()} cores"
    )
    print()
    header = " | ".join(f"{n:,} x M={M}" for n, M in sizes)
    print(f"| code | setting | {header} |")
    print("|---|---|" + "---|" * len(sizes))
    for code, checkout in codes:
        reference = None
        for label, env, n_jobs in SETTINGS:
            seconds = fit_seconds(sizes, env, n_jobs, args.repeats, checkout)
            reference = reference or seconds
            cells = " | ".join(
                f"{s:.3f} s ({r / s:.2f}x)"
                for s, r in zip(seconds, reference, strict=True)
            )
            print(f"| {code} | {label} | {cells} |", flush=True)
    print()
    print("(Nx): the speed-up over BLAS 1 of the same code in this run.")


if __name__ == "__main__":
    main()
