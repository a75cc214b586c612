"""Peak memory and time of fits and predictions, by backend and number of points.

The design's bound: a fit's peak RSS does not grow with the number of points,
on every backend (2M points, M=850: < 500 MB). Each configuration runs in a
fresh subprocess (peak RSS is a high-water mark) on ``make_terrain(n)`` with
fixed hyperparameters (M=850, weight_scale=16, alpha=1, so the backend is what
differs) and ``--n-jobs`` (default None: one thread, as ``RMRegressor()``):

- ``fit``: ``RMRegressor(...).fit(X, y)`` with ``algorithm`` nufft or direct;
- ``predict``: a model fitted on the first 100,000 points predicts all n
  (nufft), the fit's own peak below the prediction's;
- ``default fit``: ``RMRegressor(n_components=850)``, its other parameters
  at their defaults (``algorithm="auto"``: nufft here; alpha and weight_scale
  chosen from the data).

Columns: the peak with the data loaded, the peak after the run, what the run
added, and its wall time. ``--compare PATH`` runs the same configurations with
the ``rmr_sklearn`` package found under PATH too (e.g. an export of an earlier
commit), interleaved with this checkout's, so that the two share the
machine's load.

    python benchmarks/bench_memory.py [--sizes 200000 2000000] [--repeats 1]
        [--compare PATH] [--n-jobs N] [--skip-direct-above N]
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _common import PEAK_MB_SOURCE

SCRIPT = (
    """
import json
import time
from rmr_sklearn import RMRegressor
from rmr_sklearn.datasets import make_terrain
"""
    + PEAK_MB_SOURCE
    + """
n, algorithm, task, n_jobs = {n}, {algorithm!r}, {task!r}, {n_jobs!r}
X, y = make_terrain(n, random_state=0)
params = dict(
    n_components=850, weight_scale=16.0, alpha=1.0, algorithm=algorithm,
    n_jobs=n_jobs, random_state=0,
)
if task == "default fit":
    params = dict(n_components=850, n_jobs=n_jobs, random_state=0)
if task == "predict":
    model = RMRegressor(**params).fit(X[:100_000], y[:100_000])
loaded = peak_mb()
start = time.perf_counter()
if task != "predict":
    model = RMRegressor(**params).fit(X, y)
else:
    model.predict(X)
seconds = time.perf_counter() - start
print(json.dumps({{"loaded": loaded, "peak": peak_mb(), "seconds": seconds}}))
"""
)

ROOT = Path(__file__).resolve().parents[1]


def run(package_root, n, algorithm, task, n_jobs):
    environment = {**os.environ, "PYTHONPATH": str(package_root)}
    script = SCRIPT.format(n=n, algorithm=algorithm, task=task, n_jobs=n_jobs)
    out = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        check=True,
        env=environment,
        cwd=package_root,
    )
    return json.loads(out.stdout.splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200_000, 2_000_000])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--compare", type=Path, default=None)
    parser.add_argument("--n-jobs", type=int, default=None)
    parser.add_argument(
        "--skip-direct-above",
        type=int,
        default=None,
        help="no direct fits of more points (n M^2 work: minutes at 2M)",
    )
    args = parser.parse_args()
    checkouts = [("this checkout", ROOT)]
    if args.compare is not None:
        checkouts.insert(0, (f"{args.compare}", args.compare.resolve()))
    cases = []
    for n in args.sizes:
        for task, algorithm in (
            ("fit", "nufft"),
            ("default fit", "auto"),
            ("fit", "direct"),
            ("predict", "nufft"),
        ):
            if algorithm == "direct" and (
                args.skip_direct_above is not None and n > args.skip_direct_above
            ):
                continue
            for name, root in checkouts:
                # Direct fits and predictions: this checkout's only.
                if root != ROOT and (algorithm == "direct" or task == "predict"):
                    continue
                cases.append((n, task, algorithm, name, root))
    # Repeats go round all the cases, so that every case sees the load of
    # the machine at several times.
    results = {case: [] for case in cases}
    for _ in range(args.repeats):
        for case in cases:
            n, task, algorithm, _, root = case
            results[case].append(run(root, n, algorithm, task, args.n_jobs))
    print("| points | run | code | data loaded, MB | peak, MB | added, MB | seconds |")
    print("|---|---|---|---|---|---|---|")
    for case, runs in results.items():
        n, task, algorithm, name, _ = case
        seconds = sorted(r["seconds"] for r in runs)
        peak = max(r["peak"] for r in runs)
        loaded = max(r["loaded"] for r in runs)
        shown = ", ".join(f"{s:.1f}" for s in seconds)
        print(
            f"| {n:,} | {task} {algorithm} | {name} | {loaded:.0f} | {peak:.0f} | "
            f"{peak - loaded:.0f} | {shown} |"
        )


if __name__ == "__main__":
    main()
