"""Filling holes: multi-scale RMR chosen by spatial cross-validation, against
interpolators and single-scale RMR.

Each scenario cuts square holes out of a terrain and holds out a random 10%
of the remaining points ("gaps"); every method is fitted on the rest and
scored by its RMSE in each hole and at the gaps:

- scipy's ``griddata`` (linear, cubic; nearest outside the convex hull of
  the points, where they give NaN), ``RBFInterpolator`` (thin-plate
  spline on the 50 nearest neighbours), and KNN (4 neighbours, distance
  weights);
- ``RMRegressor()`` with its defaults (one scale, "auto");
- ``TiledRMR()`` with its defaults (tiles of RMRegressor, blended);
- ``RMRegressorCV()``: one scale, searched by random 5-fold CV;
- ``RMRegressorCV(cv=BlockKFold(...))``: one scale, searched by spatial CV;
- ``RMRegressorCV(n_components=[(500, 1500)], weight_distribution="normal",
  cv=BlockKFold(...))``: two blocks (coarse and fine) of Gaussian-kernel
  features, their scales and per-block penalties searched by spatial CV with
  the defaults of the grid: no penalty or scale tuned by hand.

The spatial searches use their default ``gap_tolerance`` (0.02 for block
folds): the candidates they choose from are within 2% of the best RMSE on
random folds. Each is followed by the choices of the same search under other
tolerances, refitted: "no gap tol." is the best on the spatial folds alone;
for the two-scale search also tolerances 0, 1%, 5% and 10%.
``--two-scale-weights uniform`` gives the two-scale search the estimators'
default uniform weights instead.

The blocks of the spatial folds are an eighth of the data's extent on a
side, and only interior blocks (data on every side, as around a hole) are
held out (``test_blocks="interior"``; ``--test-blocks all`` holds out every
block, as verde does).

The scenarios: an 87 x 61 cell window of the jacksboro DEM with half its
cells kept and a hole of 16 cells (the size of the throwaway experiment
that motivated multi-scale mappings); the whole DEM (every other cell kept)
with holes of 10, 25 and 50 cells; a synthetic terrain (``make_terrain``, 1000 m, 20,000
points, noise 1 m) with holes of 80 and 160 m; planet with a hole of a tenth
of its extent (skipped when the file is absent).

The targets: the tiled model's hole RMSE at or below cubic griddata's on
every hole and its gap RMSE at most 1.2 times cubic's (issue "Capacity that
grows with the survey"); the multi-scale model's hole RMSE at or below cubic
griddata's on every hole, and its gap RMSE within 5% of the best
single-scale RMR's (issue "Filling holes").

    python benchmarks/bench_holes.py [--planet PATH] [--only window|dem|terrain|planet]
        [--test-blocks interior|all] [--two-scale-weights normal|uniform|student_t]
        [--skip-searches]
"""

import argparse
import time
import warnings
from pathlib import Path

import numpy as np
from _common import DEFAULT_PLANET
from _holes import (
    SEED,
    cut,
    dem_holes,
    dem_window_hole,
    planet_hole,
    terrain_holes,
)
from scipy.interpolate import RBFInterpolator, griddata
from sklearn.neighbors import KNeighborsRegressor

from rmr_sklearn import BlockKFold, RMRegressor, RMRegressorCV, TiledRMR
from rmr_sklearn._choosing.scoring import best_candidate

BLOCKS_PER_SIDE = 8
TWO_BLOCKS = (500, 1500)
# Tolerances besides the default 0.02 whose choices are reported.
OTHER_TOLERANCES = (0.0, 0.01, 0.05, 0.1, None)


def interpolators():
    def grid_method(method):
        def fit_predict(X, y, X_new):
            # NaN outside the convex hull of the points: nearest there.
            pred = griddata(X, y, X_new, method=method)
            outside = np.isnan(pred)
            pred[outside] = griddata(X, y, X_new[outside], method="nearest")
            return pred

        return fit_predict

    def thin_plate(X, y, X_new):
        return RBFInterpolator(X, y, kernel="thin_plate_spline", neighbors=50)(X_new)

    def knn(X, y, X_new):
        return KNeighborsRegressor(4, weights="distance").fit(X, y).predict(X_new)

    return {
        "griddata linear": grid_method("linear"),
        "griddata cubic": grid_method("cubic"),
        "thin-plate (50 nn)": thin_plate,
        "KNN (4)": knn,
    }


def rmr_models(extent, settings):
    folds = BlockKFold(
        spacing=extent / BLOCKS_PER_SIDE,
        random_state=SEED,
        test_blocks=settings.test_blocks,
    )
    models = {
        "RMR default": RMRegressor(random_state=SEED),
        "TiledRMR default": TiledRMR(random_state=SEED),
    }
    if settings.skip_searches:
        return models
    return {
        **models,
        "RMR 1 scale, random CV": RMRegressorCV(random_state=SEED),
        "RMR 1 scale, spatial CV": RMRegressorCV(cv=folds, random_state=SEED),
        "RMR 2 scales, spatial CV": RMRegressorCV(
            n_components=[TWO_BLOCKS],
            weight_distribution=settings.two_scale_weights,
            cv=folds,
            random_state=SEED,
        ),
    }


def rmse(pred, truth):
    return float(np.sqrt(np.mean((pred - truth) ** 2)))


def run_scenario(name, X, y, holes, settings):
    train, gaps, in_hole = cut(X, y, holes, SEED)
    sides = [side for _, _, side in holes]
    print(
        f"\n== {name}: {train.sum()} training points, {gaps.sum()} gaps, holes of "
        + ", ".join(
            f"{side:.4g} ({mask.sum()} pts)"
            for side, mask in zip(sides, in_hole, strict=True)
        )
        + " =="
    )
    queries = [gaps, *in_hole]
    header = f"{'method':40s} {'gaps':>9s} " + " ".join(
        f"{'hole ' + format(side, '.4g'):>11s}" for side in sides
    )
    print(header + f" {'fit s':>7s}")
    X_train, y_train = X[train], y[train]
    extent = float(np.max(np.ptp(X_train, axis=0)))
    rows = {}

    def report(method, scores, elapsed, params=None):
        rows[method] = scores
        print(
            f"{method:40s} {scores[0]:9.4g} "
            + " ".join(f"{s:11.4g}" for s in scores[1:])
            + f" {elapsed:7.1f}"
        )
        if params is not None:
            chosen = {
                key: (
                    tuple(round(v, 3) for v in value)
                    if isinstance(value, tuple)
                    else round(value, 4)
                )
                for key, value in params.items()
            }
            print(f"{'':40s} chose {chosen}")

    methods = {**interpolators(), **rmr_models(extent, settings)}
    for method, model in methods.items():
        start = time.perf_counter()
        if callable(model) and not hasattr(model, "fit"):
            X_new = np.concatenate([X[q] for q in queries])
            pred = model(X_train, y_train, X_new)
            bounds = np.cumsum([0] + [int(q.sum()) for q in queries])
            preds = [pred[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        else:
            preds = fit_predict(model, X_train, y_train, X, queries)
        scores = [rmse(p, y[q]) for p, q in zip(preds, queries, strict=True)]
        report(
            method,
            scores,
            time.perf_counter() - start,
            getattr(model, "best_params_", None),
        )
        if getattr(model, "gap_tolerance_", None) is None:
            continue
        # What the gap tolerance changes: the same search's choice under other
        # tolerances (None: on the spatial folds alone), refitted.
        results = model.cv_results_
        for tolerance in OTHER_TOLERANCES if "2 scales" in method else [None]:
            start = time.perf_counter()
            chosen = best_candidate(
                results["mean_test_score"], results["mean_gap_rmse"], tolerance
            )
            params = results["params"][chosen]
            refit = RMRegressor(
                **params,
                weight_distribution=model.weight_distribution,
                random_state=SEED,
            )
            preds = fit_predict(refit, X_train, y_train, X, queries)
            scores = [rmse(p, y[q]) for p, q in zip(preds, queries, strict=True)]
            label = "no gap tol." if tolerance is None else f"gap tol. {tolerance:g}"
            report(f"{method}, {label}", scores, time.perf_counter() - start, params)
    return rows


def fit_predict(model, X_train, y_train, X, queries):
    with warnings.catch_warnings():
        # Holes lie inside the domain; the far-outside warning and the
        # search's singular-system warnings are not what is measured.
        warnings.simplefilter("ignore")
        model.fit(X_train, y_train)
        return [model.predict(X[q]) for q in queries]


def verdict(rows):
    cubic = rows["griddata cubic"]
    tiled = rows["TiledRMR default"]
    holes_ok = [t <= c for t, c in zip(tiled[1:], cubic[1:], strict=True)]
    gaps_ok = tiled[0] <= 1.2 * cubic[0]
    print(
        f"target (tiled): hole RMSE <= cubic griddata's: {sum(holes_ok)} of "
        f"{len(holes_ok)} holes ({'PASS' if all(holes_ok) else 'FAIL'}); gap RMSE "
        f"{tiled[0]:.4g} vs cubic {cubic[0]:.4g}: {tiled[0] / cubic[0]:.2f}x "
        f"({'PASS' if gaps_ok else 'FAIL'}, <= 1.2x)"
    )
    multi = rows.get("RMR 2 scales, spatial CV")
    if multi is None:
        return
    single = min(
        scores[0]
        for method, scores in rows.items()
        if method.startswith("RMR 1") or method == "RMR default"
    )
    holes_ok = [m <= c for m, c in zip(multi[1:], cubic[1:], strict=True)]
    gaps_ok = multi[0] <= 1.05 * single
    print(
        f"target (2 scales): hole RMSE <= cubic griddata's: {sum(holes_ok)} of "
        f"{len(holes_ok)} holes ({'PASS' if all(holes_ok) else 'FAIL'}); gap RMSE "
        f"{multi[0]:.4g} vs best single-scale {single:.4g}: "
        f"{multi[0] / single - 1:+.1%} ({'PASS' if gaps_ok else 'FAIL'}, within +5%)"
    )


def dem_scenario(settings):
    return run_scenario("jacksboro DEM (every other cell)", *dem_holes(), settings)


def dem_window_scenario(settings):
    return run_scenario(
        "jacksboro DEM window (87 x 61 cells, half kept)", *dem_window_hole(), settings
    )


def terrain_scenario(settings):
    return run_scenario("synthetic terrain (1000 m)", *terrain_holes(), settings)


def planet_scenario(path, settings):
    return run_scenario("planet", *planet_hole(path), settings)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planet", default=str(DEFAULT_PLANET))
    parser.add_argument("--only", choices=["window", "dem", "terrain", "planet"])
    parser.add_argument(
        "--test-blocks",
        choices=["interior", "all"],
        default="interior",
        help="BlockKFold's test_blocks for the spatial searches",
    )
    parser.add_argument(
        "--two-scale-weights",
        choices=["normal", "uniform", "student_t"],
        default="normal",
        help="weight_distribution of the two-scale search",
    )
    parser.add_argument(
        "--skip-searches",
        action="store_true",
        help="only the interpolators, RMRegressor() and TiledRMR()",
    )
    args = parser.parse_args()
    scenarios = {
        "window": dem_window_scenario,
        "dem": dem_scenario,
        "terrain": terrain_scenario,
        "planet": lambda settings: planet_scenario(args.planet, settings),
    }
    for name, scenario in scenarios.items():
        if args.only not in (None, name):
            continue
        if name == "planet":
            if not Path(args.planet).is_file():
                print(f"\nplanet data not found at {args.planet}: skipped")
                continue
        verdict(scenario(args))


if __name__ == "__main__":
    main()
