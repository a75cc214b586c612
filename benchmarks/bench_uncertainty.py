"""Calibrated uncertainty: ``RMRegressor().fit(...).calibrate(...)`` and
``TiledRMR().fit(...).calibrate(...)`` at random gaps and in holes.

Each scenario is one of ``bench_holes.py``'s (the same data, holes and a
random 10% of the other points held out as gaps), plus the synthetic terrain
of the issue (a 160 m square hole at three seeds) and the whole DEM with the
13.8 km hole of the command line's walk-through (``dem-centre``). Each
default model (RMRegressor and TiledRMR) is fitted on the rest, then
calibrated on the same rows. By model and region (the gaps, each hole):

1. what the held-out error grows with: Spearman's rank correlation of
   |residual| with the distance to the nearest training point, the
   posterior std (uncalibrated) and the sparsity (minus the number of
   training points within 5 median spacings);
2. the calibrated std: mean std / RMSE (target 0.7-1.4 at gaps, 0.5-2 in
   every hole), +-1 std coverage, the 90% interval's coverage (target 85-95%
   at gaps, >= 80% in every hole) and its mean width, beside the oracle's
   width at the gaps (twice the empirical 90% quantile of |residual|; target
   <= 1.5x), and the share of the squared error held by the 10% of points
   with the largest std (target >= 30%; a constant std gives 10%), within
   the region and over all held-out points;
3. the cost: calibration time over fit time (target <= 3x), and the std on
   a 2000 x 2000 grid over the values alone (target <= 2x).

    python benchmarks/bench_uncertainty.py [--planet PATH] [--only NAME ...]
        [--models RMRegressor TiledRMR]
"""

import argparse
import time
import warnings

import numpy as np
from _common import DEFAULT_PLANET
from _holes import SEED, cut, dem_central_hole, hole_scenarios
from scipy.spatial import cKDTree
from scipy.stats import spearmanr

from rmr_sklearn import RMRegressor, TiledRMR
from rmr_sklearn.datasets import make_terrain

COVERAGE = 0.9
GRID_SIDE = 2000
MODELS = {
    "RMRegressor": lambda: RMRegressor(random_state=SEED),
    "TiledRMR": lambda: TiledRMR(random_state=SEED),
}


def top_share(std, residual, share=0.1):
    """Share of the squared error held by the ``share`` largest stds."""
    top = np.argsort(-std)[: max(1, int(round(share * len(std))))]
    return float(np.sum(residual[top] ** 2) / np.sum(residual**2))


def growth(X_train, X_q, residual, posterior_std):
    """Spearman's rho of |residual| with distance, posterior std, sparsity."""
    tree = cKDTree(X_train)
    spacing = float(np.median(tree.query(X_train[:5000], k=2)[0][:, 1]))
    distance = tree.query(X_q)[0]
    density = tree.query_ball_point(X_q, r=5 * spacing, return_length=True)
    error = np.abs(residual)
    return [
        spearmanr(error, feature)[0] for feature in (distance, posterior_std, -density)
    ]


def measure(name, data, model_name):
    X, y, holes = data
    train, gaps, in_hole = cut(X, y, holes, SEED)
    model = MODELS[model_name]()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = time.perf_counter()
        model.fit(X[train], y[train])
        fit_s = time.perf_counter() - start
        regions = [("gaps", gaps)] + [
            (f"hole {side:.4g}", mask)
            for (_, _, side), mask in zip(holes, in_hole, strict=True)
        ]
        posterior = [model.predict(X[m], return_std=True)[1] for _, m in regions]
        start = time.perf_counter()
        model.calibrate(X[train], y[train])
        calibrate_s = time.perf_counter() - start
        results = [
            (*model.predict(X[m], return_std=True), *model.predict_interval(X[m]))
            for _, m in regions
        ]
    print(
        f"== {name}, {model_name}: {train.sum()} training points; fit {fit_s:.1f} s, "
        f"calibrate "
        f"{calibrate_s:.1f} s ({calibrate_s / fit_s:.2f}x, target <= 3x) =="
    )
    print(
        f"{'region':<12}{'n':>6}{'rho d':>7}{'rho post':>9}{'rho sparse':>11}"
        f"{'rmse':>10}{'std/rmse':>9}{'cov1':>7}{'cov90':>7}{'width':>10}"
        f"{'oracle':>10}{'top10':>7}"
    )
    rows = []
    oracle = None
    for (label, mask), post, (pred, std, low, high) in zip(
        regions, posterior, results, strict=True
    ):
        residual = y[mask] - pred
        rho = growth(X[train], X[mask], residual, post)
        rmse = float(np.sqrt(np.mean(residual**2)))
        width = float(np.mean(high - low))
        if label == "gaps":
            oracle = 2 * float(np.quantile(np.abs(residual), COVERAGE))
        row = {
            "data": name,
            "model": model_name,
            "region": label,
            "ratio": float(np.mean(std)) / rmse,
            "cov90": float(np.mean((y[mask] >= low) & (y[mask] <= high))),
            "width": width,
            "oracle": oracle if label == "gaps" else None,
            "top10": top_share(std, residual),
            "residual": residual,
            "std": std,
        }
        rows.append(row)
        print(
            f"{label:<12}{mask.sum():>6}{rho[0]:>7.2f}{rho[1]:>9.2f}{rho[2]:>11.2f}"
            f"{rmse:>10.4g}{row['ratio']:>9.2f}"
            f"{float(np.mean(np.abs(residual) <= std)):>7.1%}{row['cov90']:>7.1%}"
            f"{width:>10.4g}{(oracle if label == 'gaps' else np.nan):>10.4g}"
            f"{row['top10']:>7.1%}"
        )
    every = np.concatenate([row["residual"] for row in rows])
    every_std = np.concatenate([row["std"] for row in rows])
    every_share = top_share(every_std, every)
    print(f"all held-out points: top-10% std share {every_share:.1%}")
    print()
    # What holds for the data set as a whole, kept on its gaps' row.
    rows[0].update(all_top10=every_share, calibrate_ratio=calibrate_s / fit_s)
    return rows


def grid_cost(model_name):
    """The std on a 2000 x 2000 grid against the values alone."""
    X, y = make_terrain(20_000, extent=1000.0, random_state=SEED)
    model = MODELS[model_name]().fit(X, y).calibrate(X, y)
    xs = ys = np.linspace(0.0, 1000.0, GRID_SIDE)
    start = time.perf_counter()
    model.predict_grid(xs, ys)
    values_s = time.perf_counter() - start
    start = time.perf_counter()
    model.predict_grid(xs, ys, return_std=True)
    both_s = time.perf_counter() - start
    print(
        f"== {GRID_SIDE} x {GRID_SIDE} grid (terrain, calibrated {model_name}): values "
        f"{values_s:.2f} s, values and std {both_s:.2f} s "
        f"({both_s / values_s:.2f}x, target <= 2x) ==\n"
    )


def verdicts(rows, model_name):
    print(f"-- {model_name} --")
    rows = [row for row in rows if row["model"] == model_name]
    gap_rows = [row for row in rows if row["region"] == "gaps"]
    hole_rows = [row for row in rows if row["region"] != "gaps"]
    checks = [
        ("std/rmse 0.7-1.4 at gaps", [0.7 <= r["ratio"] <= 1.4 for r in gap_rows]),
        ("std/rmse 0.5-2 in holes", [0.5 <= r["ratio"] <= 2 for r in hole_rows]),
        ("90% covers 85-95% at gaps", [0.85 <= r["cov90"] <= 0.95 for r in gap_rows]),
        ("90% covers >= 80% in holes", [r["cov90"] >= 0.8 for r in hole_rows]),
        ("width <= 1.5x oracle", [r["width"] <= 1.5 * r["oracle"] for r in gap_rows]),
        # The ranking: the 10% of all held-out points (gaps and
        # holes) with the largest std. At the gaps alone it is stricter, and
        # cannot be met where their errors are the noise itself (the
        # synthetic terrain: a constant std's 10%).
        ("top-10% std >= 30%, held out", [r["all_top10"] >= 0.3 for r in gap_rows]),
        ("top-10% std >= 30% at gaps", [r["top10"] >= 0.3 for r in gap_rows]),
        ("calibrate <= 3x the fit", [r["calibrate_ratio"] <= 3 for r in gap_rows]),
    ]
    for label, passed in checks:
        verdict = "PASS" if all(passed) else "FAIL"
        print(f"{label:<32} {sum(passed)} of {len(passed)}: {verdict}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planet", default=str(DEFAULT_PLANET))
    scenarios = {
        **hole_scenarios(parser.parse_known_args()[0].planet),
        # A hole far larger than the calibration's blocks (an eighth of the
        # extent): the command line's walk-through, 13.8 km of the DEM.
        "dem-centre": dem_central_hole,
    }
    parser.add_argument("--only", nargs="+", choices=[*scenarios, "grid"])
    parser.add_argument("--models", nargs="+", choices=list(MODELS), default=MODELS)
    args = parser.parse_args()
    rows = []
    for name, scenario in scenarios.items():
        if args.only is None or name in args.only:
            data = scenario()
            if data is None:
                print(f"== {name}: data not found, skipped ==\n")
                continue
            for model_name in args.models:
                rows += measure(name, data, model_name)
    if args.only is None or "grid" in args.only:
        for model_name in args.models:
            grid_cost(model_name)
    for model_name in args.models:
        verdicts(rows, model_name)


if __name__ == "__main__":
    main()
