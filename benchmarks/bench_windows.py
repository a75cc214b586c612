"""The automatic weight scale and penalty on pieces of a terrain, and their
cost on small data.

Windows: the jacksboro DEM with the demo's split (70/30, ``random_state=0``)
is cut by a k x k grid, each window widened by 25% of its side on every side;
on each, ``RMRegressor(n_components=1000)`` with its "auto" choices is
scored on the window's test points against the same model at a few fixed
weight scales (about 0.35, 0.5, 0.7 and 1.0 sqrt(M)). The target: on every
window, auto's RMSE within 1.5 times the best fixed scale's.

Cost: on generic data (a 2-d sine of 100, 600 and 2,000 rows with M = 2000;
friedman1 in 10-d at 1,000-10,000 rows, friedman2 and 3, diabetes, M = 1000,
and the default M = 2000),
the default fit's time over that of a fit with the hyperparameters it chose,
the median of a few runs in the same process (target <= 2.5), and the
default's R² on 30% more rows held out. ``--more-sets`` adds five more
generic sets (a 3-d sum of sines, a rougher 2-d sine, ``make_terrain``, an
8-d linear ``make_regression`` and the 2-d sine) at 1,000, 3,000 and 6,000
rows, M = 1000 and 2000.

    python benchmarks/bench_windows.py [--k 3 4 5 6] [--widen 0.25] [--cost-only]
        [--more-sets]
"""

import argparse
import time
import warnings

import numpy as np
from sklearn.datasets import (
    load_diabetes,
    make_friedman1,
    make_friedman2,
    make_friedman3,
    make_regression,
)
from sklearn.model_selection import train_test_split

from rmr_sklearn import RMRegressor
from rmr_sklearn.datasets import load_jacksboro_dem, make_terrain

FIXED_SCALES = (11.0, 15.6, 22.1, 31.3)


def rmse(model, X, y):
    return float(np.sqrt(np.mean((model.predict(X) - y) ** 2)))


def windows(X_train, y_train, X_test, y_test, k, widen):
    """``(i, j, training rows, test rows)`` of each window of a k x k grid."""
    low, high = np.vstack([X_train, X_test]).min(0), np.vstack([X_train, X_test]).max(0)
    side = (high - low) / k
    for i in range(k):
        for j in range(k):
            start = low + side * np.array([i, j]) - widen * side
            stop = low + side * np.array([i + 1, j + 1]) + widen * side
            train = np.all((X_train >= start) & (X_train <= stop), axis=1)
            test = np.all((X_test >= start) & (X_test <= stop), axis=1)
            yield i, j, (X_train[train], y_train[train]), (X_test[test], y_test[test])


def window_table(ks, widen):
    dem = load_jacksboro_dem()
    split = train_test_split(dem.data, dem.target, test_size=0.3, random_state=0)
    X_train, X_test, y_train, y_test = split
    print(
        f"{'k':>2s} {'window':>7s} {'rows':>6s} {'auto scale':>10s} {'alpha':>9s} "
        f"{'auto m':>7s} {'best fixed m':>12s} {'ratio':>6s}"
    )
    worst = 0.0
    for k in ks:
        for i, j, (X, y), (Xt, yt) in windows(
            X_train, y_train, X_test, y_test, k, widen
        ):
            auto = RMRegressor(n_components=1000, random_state=0).fit(X, y)
            fixed = min(
                rmse(
                    RMRegressor(n_components=1000, weight_scale=s, random_state=0).fit(
                        X, y
                    ),
                    Xt,
                    yt,
                )
                for s in FIXED_SCALES
            )
            error = rmse(auto, Xt, yt)
            worst = max(worst, error / fixed)
            print(
                f"{k:2d} {f'({i},{j})':>7s} {len(y):6d} {auto.weight_scale_:10.3g} "
                f"{auto.alpha_:9.3g} {error:7.2f} {fixed:12.2f} {error / fixed:6.2f}",
                flush=True,
            )
    print(f"worst ratio auto / best fixed: {worst:.2f} (target <= 1.5)")


def _sine(n):
    rng = np.random.RandomState(0)
    X = rng.uniform(-3, 3, size=(n, 2))
    return X, np.sin(X[:, 0]) * np.cos(X[:, 1]) + 0.1 * rng.normal(size=n)


def cost_sets():
    """(name, X, y, n_components): the 2-d sine at 100, 600 and 2,000 rows,
    friedman1 (10-d) at 1,000, 4,000 and 10,000 and friedman2/3 (4-d) at
    2,000 (M = 1000 and the default 2000), and diabetes (10-d, 309 rows),
    each with 30% more rows held out for R²."""
    sets = [
        (f"2-d sine, {n:,} rows", *_sine(n * 10 // 7), 2000) for n in (100, 600, 2000)
    ]
    for n in (1000, 4000, 10_000):
        X, y = make_friedman1(n * 10 // 7, noise=1.0, random_state=0)
        # M = 1000 as issue 18 measured it, and the default M = 2000.
        sets.append((f"friedman1, {n:,} rows", X, y, 1000))
        sets.append((f"friedman1, {n:,}, M=2000", X, y, 2000))
    for name, (X, y) in (
        ("friedman2", make_friedman2(2857, noise=10.0, random_state=0)),
        ("friedman3", make_friedman3(2857, noise=0.1, random_state=0)),
    ):
        sets.append((f"{name}, 2,000 rows", X, y, 1000))
        sets.append((f"{name}, 2,000, M=2000", X, y, 2000))
    sets.append(("diabetes, 309 rows", *load_diabetes(return_X_y=True), 1000))
    return sets


def _sines_3d(n):
    rng = np.random.RandomState(1)
    X = rng.uniform(-2, 2, size=(n, 3))
    return X, np.sin(X).sum(axis=1) + 0.1 * rng.normal(size=n)


def _rough_sine(n):
    rng = np.random.RandomState(2)
    X = rng.uniform(0, 1, size=(n, 2))
    return X, np.sin(12 * X[:, 0]) * np.cos(9 * X[:, 1]) + 0.05 * rng.normal(size=n)


def more_cost_sets():
    """More generic sets for the cost table, each at 1,000, 3,000 and 6,000
    rows (30% more held out), M = 1000 and 2000."""
    makers = {
        "2-d sine": _sine,
        "3-d sines": _sines_3d,
        "rough 2-d sine": _rough_sine,
        "terrain": lambda n: make_terrain(n, random_state=0),
        "linear, 8-d": lambda n: make_regression(n, 8, noise=5.0, random_state=0),
    }
    return [
        (f"{name}, {n:,}, M={m}", *make(n * 10 // 7), m)
        for name, make in makers.items()
        for n in (1000, 3000, 6000)
        for m in (1000, 2000)
    ]


def _median_seconds(make, X, y, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        model = make().fit(X, y)
        times.append(time.perf_counter() - start)
    return model, float(np.median(times))


def cost_table(repeats, sets):
    print(
        f"{'data':30s} {'default s':>10s} {'fixed s':>8s} {'ratio':>6s} "
        f"{'test R2':>8s} {'scale':>7s} {'alpha':>8s}"
    )
    for name, X, y, n_components in sets:
        X, X_test, y, y_test = train_test_split(X, y, test_size=0.3, random_state=0)
        auto, auto_seconds = _median_seconds(
            lambda m=n_components: RMRegressor(n_components=m, random_state=0),
            X,
            y,
            repeats,
        )
        _, fixed_seconds = _median_seconds(
            lambda m=n_components, a=auto: RMRegressor(
                n_components=m,
                random_state=0,
                weight_scale=a.weight_scale_,
                alpha=a.alpha_,
            ),
            X,
            y,
            repeats,
        )
        print(
            f"{name:30s} {auto_seconds:10.2f} {fixed_seconds:8.2f} "
            f"{auto_seconds / fixed_seconds:6.2f} {auto.score(X_test, y_test):8.4f} "
            f"{auto.weight_scale_:7.3g} {auto.alpha_:8.3g}",
            flush=True,
        )
    print("(ratio: the default fit over a fit with its chosen values; target <= 2.5)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--k", type=int, nargs="+", default=[3, 4, 5, 6])
    parser.add_argument("--widen", type=float, default=0.25)
    parser.add_argument("--repeats", type=int, default=3, help="timings' median of")
    parser.add_argument("--cost-only", action="store_true")
    parser.add_argument("--more-sets", action="store_true", help="see above")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    cost_table(args.repeats, cost_sets() + (more_cost_sets() if args.more_sets else []))
    if not args.cost_only:
        window_table(args.k, args.widen)


if __name__ == "__main__":
    main()
