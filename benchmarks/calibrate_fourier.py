"""The nufft backend against the direct one: accuracy, speed, and the cost
model behind ``algorithm="auto"``.

Three parts, each printing markdown tables:

- ``accuracy``: statistics of ``fourier_stats`` against ``accumulate_stats``
  (relative error: max abs error / max abs value) for M in {50, 850, 2000},
  1 to 3 features, sin and cos, with sample weights, three groups and two
  targets; ridge models solved from either (coefficients and predictions
  against the direct backend's, next to the direct backend's own change under
  another summation order); ``fourier_predict`` and ``fourier_grid`` against
  direct evaluation.
- ``timing``: statistics of 2-d terrain at n = 35,000 / 350,000 / 2,000,000
  and M = 850 / 1000 on one and two threads, predictions at 1M points and a
  2000 x 2000 grid, each against the direct backend in the same run. Direct
  statistics at 2M points (minutes) are extrapolated linearly from 350,000
  points unless ``--full``.
- ``calibrate``: both backends over a sweep of n (1e3 to 4e6), M (100 to
  4000), 1 to 3 features and 1 or 5 groups, on one thread; fits the cost
  model's constants (non-negative least squares on relative errors), prints
  them as the dicts of ``rmr_sklearn/_stats.py`` and ``rmr_sklearn/_fourier.py``,
  and checks ``auto`` on the sweep with the fitted and with the shipped
  constants. Direct runs predicted over ``--max-direct`` seconds are skipped
  and their time extrapolated (what the model is for).

    python benchmarks/calibrate_fourier.py accuracy|timing|calibrate [--full]

Timings are medians of ``--repeats`` runs (one run for those over 5 s); on a
shared machine compare the ratios, which come from the same run.
"""

import argparse
import contextlib
import time
import warnings
from functools import partial

import numpy as np
from scipy.optimize import nnls
from threadpoolctl import threadpool_limits

from rmr_sklearn import _fourier, _stats
from rmr_sklearn._engine import stats_backend
from rmr_sklearn._fourier import fourier_seconds, fourier_stats, point_halfwidth
from rmr_sklearn._fourier_eval import fourier_grid, fourier_predict
from rmr_sklearn._mapping import RandomMappingFeatures, feature_map_of
from rmr_sklearn._parallel import map_in_threads
from rmr_sklearn._solve import solve_ridge
from rmr_sklearn._stats import (
    accumulate_group_stats,
    accumulate_stats,
    block_rows,
    direct_seconds,
)
from rmr_sklearn.datasets import make_terrain


def relative_error(got, expected):
    return float(np.abs(got - expected).max() / np.abs(expected).max())


def feature_map(X, n_components, activation="sin", scale=16.0, distribution="uniform"):
    mapping = RandomMappingFeatures(
        n_components,
        activation=activation,
        weight_scale=scale,
        weight_distribution=distribution,
        random_state=0,
    )
    return feature_map_of(mapping.fit(X))


def references(fmap, X, Y, weights):
    """Targets' mean and features at the inputs' mean, as the estimators use."""
    mean = np.average(X, axis=0, weights=weights)
    return np.average(Y, axis=0, weights=weights), fmap(mean[None])[0]


def timed(func, repeats):
    """Median seconds of ``repeats`` runs of ``func`` and its result (one run
    when the first takes over 5 s)."""
    start = time.perf_counter()
    result = func()
    times = [time.perf_counter() - start]
    while len(times) < repeats and times[0] <= 5:
        start = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - start)
    return float(np.median(times)), result


# -- accuracy -----------------------------------------------------------------


def accuracy(args):
    rng = np.random.default_rng(0)
    print("## Statistics: fourier_stats vs accumulate_stats\n")
    print(
        "Sample weights U[0.5, 2], 3 groups (labels), 2 targets, standardised "
        "inputs (UTM-like offsets), s_offset = features at the mean, y_offset = "
        "mean; errors are the worst over the groups.\n"
    )
    print(
        "| d | activation | M | n | gram | cross | sum_s | other sums | nufft s "
        "| direct s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for n_components, n_samples in ((50, 20_000), (850, 20_000), (2000, 6_000)):
        for n_features in (1, 2, 3):
            for activation in ("sin", "cos"):
                X = 5e5 + rng.uniform(0, 1e4, (n_samples, n_features))
                Y = np.column_stack([np.sin(X[:, 0] / 900), X.sum(axis=1) / 1e3]) + 300
                weights = rng.uniform(0.5, 2, n_samples)
                labels = rng.integers(0, 3, n_samples)
                fmap = feature_map(X, n_components, activation)
                y_offset, s_offset = references(fmap, X, Y, weights)
                common = {
                    "y_offset": y_offset,
                    "s_offset": s_offset,
                    "sample_weight": weights,
                }
                start = time.perf_counter()
                expected = accumulate_group_stats(X, Y, fmap, labels, 3, **common)
                direct = time.perf_counter() - start
                start = time.perf_counter()
                got = fourier_stats(
                    fmap,
                    X,
                    Y,
                    weights,
                    labels,
                    n_groups=3,
                    y_offset=y_offset,
                    s_offset=s_offset,
                )
                fourier = time.perf_counter() - start
                errors = {
                    name: max(
                        relative_error(getattr(g, name), getattr(e, name))
                        for g, e in zip(got, expected, strict=True)
                    )
                    for name in ("gram", "cross", "sum_s")
                }
                other = max(
                    max(
                        abs(g.sum_w - e.sum_w) / e.sum_w,
                        relative_error(g.sum_y, e.sum_y),
                        relative_error(g.yy, e.yy),
                        abs(g.n_samples - e.n_samples),
                    )
                    for g, e in zip(got, expected, strict=True)
                )
                print(
                    f"| {n_features} | {activation} | {n_components} | {n_samples} | "
                    f"{errors['gram']:.1e} | {errors['cross']:.1e} | "
                    f"{errors['sum_s']:.1e} | {other:.1e} | {fourier:.2f} | "
                    f"{direct:.2f} |",
                    flush=True,
                )
    ridge_accuracy()
    evaluation_accuracy()


def ridge_accuracy():
    print("\n## Ridge models from the statistics (terrain, 50,000 rows, M=850)\n")
    print(
        "Coefficients (relative) and test predictions (max abs error / range of "
        "y) of ``solve_ridge`` on the nufft statistics against the direct "
        "backend's; the first row of each is the direct backend itself on two "
        "threads with 777-row blocks (its floating-point floor).\n"
    )
    X, y = make_terrain(60_000, random_state=0)
    X_test, X, y = X[50_000:], X[:50_000], y[:50_000]
    Y = y[:, None]
    weights = np.random.default_rng(1).uniform(0.5, 2, len(X))
    alphas = (1e-6, 1e-3, 1e-1, 10.0)
    header = " | ".join(f"coef / pred, alpha={alpha:g}" for alpha in alphas)
    print(f"| W | statistics | {header} |")
    print("|---|---|" + "---|" * len(alphas))
    for distribution, scale in (("uniform", 16.0), ("normal", 4.0)):
        fmap = feature_map(X, 850, scale=scale, distribution=distribution)
        y_offset, s_offset = references(fmap, X, Y, weights)
        common = {"y_offset": y_offset, "s_offset": s_offset}
        expected = accumulate_stats(X, Y, fmap, sample_weight=weights, **common)
        candidates = {
            "direct, other order": accumulate_stats(
                X, Y, fmap, sample_weight=weights, n_jobs=2, batch_size=777, **common
            )
        }
        for eps in (1e-12, 1e-13, 1e-14):
            candidates[f"nufft eps={eps:g}"] = fourier_stats(
                fmap, X, Y, weights, eps=eps, **common
            )[0]
        S_test = fmap(X_test)
        for name, stats in candidates.items():
            cells = []
            for alpha in alphas:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    coef, intercept = solve_ridge(expected, alpha)
                    got_coef, got_intercept = solve_ridge(stats, alpha)
                truth = S_test @ coef + intercept
                error = np.abs(S_test @ got_coef + got_intercept - truth).max()
                cells.append(
                    f"{relative_error(got_coef, coef):.1e} / {error / np.ptp(y):.1e}"
                )
            print(f"| {distribution} {scale:g} | {name} | " + " | ".join(cells) + " |")


def evaluation_accuracy():
    print("\n## fourier_predict and fourier_grid vs direct evaluation\n")
    print(
        "Models solved at alpha=1e-6 (the default: large, cancelling "
        "coefficients) and 1e-1 from 20,000 rows, M=850, two targets; errors "
        "are max abs error / range of the prediction, over 20,000 new points "
        "(predict) or a 150 x 100 grid over 1.2 x the domain (grid).\n"
    )
    print("| d | activation | alpha | sum abs coef | predict | grid |")
    print("|---|---|---|---|---|---|")
    rng = np.random.default_rng(2)
    for n_features in (1, 2, 3):
        X = rng.uniform(0, 1e4, (20_000, n_features))
        y = np.sin(X[:, 0] / 1500) * 100 + X.sum(axis=1) / 100
        Y = np.column_stack([y, -2 * y])
        X_new = rng.uniform(-1e3, 1.1e4, (20_000, n_features))
        for activation in ("sin", "cos"):
            fmap = feature_map(X, 850, activation)
            y_offset, s_offset = references(fmap, X, Y, None)
            stats = fourier_stats(
                fmap, X, Y, None, y_offset=y_offset, s_offset=s_offset
            )
            for alpha in (1e-6, 1e-1):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    coef, intercept = solve_ridge(stats[0], alpha)
                truth = fmap(X_new) @ coef + intercept
                got = fourier_predict(fmap, coef, intercept, X_new)
                predict_error = np.abs(got - truth).max() / np.ptp(truth)
                grid_error = "-"
                if n_features == 2:
                    xs = np.linspace(-1e3, 1.1e4, 150)
                    ys = np.linspace(-1e3, 1.1e4, 100)
                    gx, gy = np.meshgrid(xs, ys)
                    grid_truth = fmap(np.column_stack([gx.ravel(), gy.ravel()])) @ coef
                    grid_truth = (grid_truth + intercept).T.reshape(2, 100, 150)
                    grid = fourier_grid(fmap, coef, intercept, xs, ys)
                    grid_error = (
                        f"{np.abs(grid - grid_truth).max() / np.ptp(grid_truth):.1e}"
                    )
                print(
                    f"| {n_features} | {activation} | {alpha:g} | "
                    f"{np.abs(coef).sum(axis=0).max():.1e} | {predict_error:.1e} | "
                    f"{grid_error} |",
                    flush=True,
                )


# -- timing -------------------------------------------------------------------


def direct_stats(fmap, X, Y, weights, n_threads):
    """The direct backend on ``n_threads`` threads, BLAS on one thread each."""
    with threadpool_limits(limits=1, user_api="blas"):
        return accumulate_stats(
            X,
            Y,
            fmap,
            y_offset=np.zeros(Y.shape[1]),
            s_offset=np.zeros(fmap.n_components),
            sample_weight=weights,
            n_jobs=n_threads,
        )


def nufft_stats(fmap, X, Y, weights, n_threads, labels=None, n_groups=1):
    return fourier_stats(
        fmap,
        X,
        Y,
        weights,
        labels,
        n_groups=n_groups,
        y_offset=np.zeros(Y.shape[1]),
        s_offset=np.zeros(fmap.n_components),
        n_threads=n_threads,
    )


def direct_predict(fmap, coef, intercept, X, n_threads):
    """What the estimators' predict does: map and multiply blocks of rows."""
    rows = block_rows(fmap.n_components, X.dtype.itemsize)
    starts = range(0, len(X), rows)
    with threadpool_limits(limits=1, user_api="blas"):
        parts = map_in_threads(
            lambda start: fmap(X[start : start + rows]) @ coef + intercept,
            starts,
            n_threads,
        )
    return np.concatenate(parts)


def timing(args):
    X_all, y_all = make_terrain(2_000_000, random_state=0)
    weights_all = np.random.default_rng(0).uniform(0.5, 2, len(X_all))
    print("## Statistics of 2-d terrain: direct vs nufft\n")
    print(
        "Sample weights, one target, standardised X. Direct times marked * are "
        "extrapolated linearly from the 350,000-row run (the direct backend's "
        "work is linear in n).\n"
    )
    print("| n | M | W | threads | direct s | nufft s | speed-up |")
    print("|---|---|---|---|---|---|---|")
    direct_at = {}
    for n_samples in (35_000, 350_000, 2_000_000):
        X, Y = X_all[:n_samples], y_all[:n_samples, None]
        weights = weights_all[:n_samples]
        for n_components in (850, 1000):
            for distribution, scale in (("uniform", 16.0), ("normal", 4.0)):
                fmap = feature_map(
                    X, n_components, scale=scale, distribution=distribution
                )
                for n_threads in (1, 2):
                    key = (n_components, n_threads)
                    mark = ""
                    if n_samples < 2_000_000 or args.full:
                        if distribution == "uniform" or n_samples < 350_000:
                            direct, _ = timed(
                                partial(direct_stats, fmap, X, Y, weights, n_threads),
                                args.repeats,
                            )
                            direct_at[key] = (n_samples, direct)
                        else:  # the direct backend's time does not depend on W
                            direct = direct_at[key][1]
                    else:
                        rows, seconds = direct_at[key]
                        direct, mark = seconds * n_samples / rows, "*"
                    fourier, _ = timed(
                        partial(nufft_stats, fmap, X, Y, weights, n_threads),
                        args.repeats,
                    )
                    print(
                        f"| {n_samples:,} | {n_components} | {distribution} "
                        f"{scale:g} | {n_threads} | {direct:.2f}{mark} | "
                        f"{fourier:.3f} | {direct / fourier:.1f}x |",
                        flush=True,
                    )
    prediction_timing(X_all, y_all, args)


def prediction_timing(X_all, y_all, args):
    n_components = 1000
    X = X_all[:200_000]
    fmap = feature_map(X, n_components)
    y_offset, s_offset = references(fmap, X, y_all[:200_000, None], None)
    stats = nufft_stats(fmap, X, y_all[:200_000, None], None, 2)
    coef, intercept = solve_ridge(stats[0], 1e-3)
    X_new = X_all[:1_000_000]
    print("\n## Prediction, M=1000: 1,000,000 points and a 2000 x 2000 grid\n")
    print("| what | threads | direct s | nufft s | speed-up |")
    print("|---|---|---|---|---|")
    for n_threads in (1, 2):
        direct, _ = timed(
            partial(direct_predict, fmap, coef, intercept, X_new, n_threads),
            args.repeats,
        )
        fourier, _ = timed(
            partial(fourier_predict, fmap, coef, intercept, X_new, n_threads=n_threads),
            args.repeats,
        )
        print(
            f"| predict 1M points | {n_threads} | {direct:.2f} | {fourier:.3f} | "
            f"{direct / fourier:.1f}x |",
            flush=True,
        )
    low, high = X.min(axis=0), X.max(axis=0)
    xs, ys = np.linspace(low[0], high[0], 2000), np.linspace(low[1], high[1], 2000)
    # Direct: predict on the flattened grid, timed on 200 of its 2000 rows.
    gx, gy = np.meshgrid(xs, ys[:200])
    rows = np.column_stack([gx.ravel(), gy.ravel()])
    for n_threads in (1, 2):
        direct, _ = timed(
            partial(direct_predict, fmap, coef, intercept, rows, n_threads),
            args.repeats,
        )
        with threadpool_limits(limits=n_threads, user_api="blas"):
            fourier, _ = timed(
                lambda: fourier_grid(fmap, coef, intercept, xs, ys), args.repeats
            )
        print(
            f"| grid 2000 x 2000 | {n_threads} | {10 * direct:.2f}* | {fourier:.3f} | "
            f"{10 * direct / fourier:.1f}x |",
            flush=True,
        )
    print("\n\\* 10 x the time of 200 x 2000 rows of the flattened grid.")


# -- calibration --------------------------------------------------------------

# The sweep: (n_features, n_groups) -> (n values, M values), 1-d and 3-d
# thinner; groups separate the per-plan terms from the per-transform ones.
_SWEEP = {
    (2, 1): (
        (1_000, 10_000, 30_000, 100_000, 1_000_000, 4_000_000),
        (100, 250, 500, 1000, 2000, 4000),
    ),
    (1, 1): ((1_000, 10_000, 100_000, 4_000_000), (100, 500, 2000, 4000)),
    (3, 1): ((1_000, 10_000, 100_000, 1_000_000), (100, 500, 2000)),
    (2, 5): ((10_000, 100_000, 1_000_000), (250, 1000)),
    (1, 5): ((10_000, 1_000_000), (500, 2000)),
    (3, 5): ((10_000, 300_000), (250, 1000)),
}
# Wide inputs, (n_features, n, M, extent): standardize=False on [0, extent]^d
# and weight_scale 4, for large FFT grids.
_WIDE = (
    (2, 100_000, 250, 50.0),
    (2, 100_000, 250, 200.0),
    (2, 30_000, 500, 400.0),
    (1, 100_000, 250, 2e5),
    (3, 30_000, 100, 20.0),
)


@contextlib.contextmanager
def cost_constants(direct, fourier):
    """Evaluate the cost model with the given constants (empty: the shipped)."""
    saved = dict(_stats._DIRECT_COST), dict(_fourier._FOURIER_COST)
    _stats._DIRECT_COST.update(direct)
    _fourier._FOURIER_COST.update(fourier)
    try:
        yield
    finally:
        _stats._DIRECT_COST.update(saved[0])
        _fourier._FOURIER_COST.update(saved[1])


def fit_constants(work, seconds):
    """Non-negative constants minimising the relative errors of
    ``Σ constant * work`` (work: one dict of terms per measurement)."""
    terms = list(work[0])
    A = np.array([[w[term] for term in terms] for w in work])
    t = np.asarray(seconds)
    constants, _ = nnls(A / t[:, None], np.ones(len(t)))
    return dict(zip(terms, constants.tolist(), strict=True))


def calibrate(args):
    rng = np.random.default_rng(0)
    largest = max(max(ns) for ns, _ in _SWEEP.values())
    X_all = rng.uniform(0, 1, (largest, 3))
    y_all = np.sin(6 * X_all[:, 0]) + X_all[:, 1]
    weights_all = rng.uniform(0.5, 2, largest)
    labels_all = rng.integers(0, 5, largest)
    direct_rows, fourier_rows = [], []
    print("## Measurements (one thread)\n", flush=True)
    cases = [
        (n_features, n_groups, n_samples, n_components, None)
        for (n_features, n_groups), (ns, ms) in _SWEEP.items()
        for n_components in ms
        for n_samples in ns
    ] + [
        (n_features, 1, n_samples, n_components, extent)
        for n_features, n_samples, n_components, extent in _WIDE
    ]
    for n_features, n_groups, n_samples, n_components, extent in cases:
        X = X_all[:n_samples, :n_features]
        Y, weights = y_all[:n_samples, None], weights_all[:n_samples]
        labels = labels_all[:n_samples] if n_groups > 1 else None
        if extent is None:
            fmap = feature_map(X, n_components)
        else:  # raw coordinates: the grid grows with the extent
            X = X * extent
            mapping = RandomMappingFeatures(
                n_components, weight_scale=4.0, standardize=False, random_state=0
            )
            fmap = feature_map_of(mapping.fit(X))
        fourier, _ = timed(
            partial(nufft_stats, fmap, X, Y, weights, 1, labels, n_groups), args.repeats
        )
        case = {
            "n_features": n_features,
            "n_groups": n_groups,
            "n_samples": n_samples,
            "n_components": n_components,
            "extent": extent,
            "X": X,
            "feature_map": fmap,
            "halfwidth": point_halfwidth(fmap, X),
            "fourier": fourier,
        }
        fourier_rows.append(case)
        message = f"d={n_features} groups={n_groups} n={n_samples} M={n_components}"
        if extent is not None:
            message += f" extent={extent:g} (not standardised)"
        message += f": nufft {fourier:.3f} s"
        if (n_features, n_groups, extent) == (2, 1, None) and (
            direct_seconds(n_samples, n_components, 2) <= args.max_direct
        ):
            direct, _ = timed(
                partial(direct_stats, fmap, X, Y, weights, 1), args.repeats
            )
            direct_rows.append((n_samples, n_components, direct))
            message += f", direct {direct:.3f} s"
        print(message, flush=True)

    direct_constants = fit_constants(
        [_stats._direct_work(n, m, 2) for n, m, _ in direct_rows],
        [seconds for *_, seconds in direct_rows],
    )
    fourier_constants = {}
    for n_features in (1, 2, 3):
        rows = [row for row in fourier_rows if row["n_features"] == n_features]
        work = [
            _fourier._fourier_work(
                row["n_samples"],
                row["feature_map"],
                row["halfwidth"],
                1,
                row["n_groups"],
                _fourier.DEFAULT_EPS,
            )
            for row in rows
        ]
        fourier_constants[n_features] = fit_constants(
            work, [row["fourier"] for row in rows]
        )
    print("\n## Fitted constants (seconds per unit of work)\n")
    print("_DIRECT_COST =", rounded(direct_constants))
    print("_FOURIER_COST = {")
    for n_features, constants in fourier_constants.items():
        print(f"    {n_features}: {rounded(constants)},")
    print("}")
    report_auto(
        "fitted", direct_rows, fourier_rows, direct_constants, fourier_constants
    )
    report_auto("shipped", direct_rows, fourier_rows, {}, {})
    thread_gain(X_all, y_all, weights_all, args)


def rounded(constants):
    return {term: float(f"{value:.3g}") for term, value in constants.items()}


def thread_gain(X_all, y_all, weights_all, args):
    """Both backends on one and two threads, 2-d, a few sizes."""
    print("\n## Two threads against one (2-d)\n")
    print("| n | M | direct 1 | direct 2 | speed-up | nufft 1 | nufft 2 | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    for n_samples, n_components in ((30_000, 250), (100_000, 1000), (1_000_000, 500)):
        X = X_all[:n_samples, :2]
        Y, weights = y_all[:n_samples, None], weights_all[:n_samples]
        fmap = feature_map(X, n_components)
        cells = []
        for backend in (direct_stats, nufft_stats):
            one, _ = timed(partial(backend, fmap, X, Y, weights, 1), args.repeats)
            two, _ = timed(partial(backend, fmap, X, Y, weights, 2), args.repeats)
            cells += [f"{one:.3g}", f"{two:.3g}", f"{one / two:.2f}"]
        print(f"| {n_samples:,} | {n_components} | " + " | ".join(cells) + " |")


def report_auto(label, direct_rows, fourier_rows, direct_constants, fourier_constants):
    """Predicted and measured seconds, and auto's choice, on the sweep."""
    measured_direct = {(n, m): seconds for n, m, seconds in direct_rows}
    print(f"\n## Cost model ({label} constants) and auto on the sweep\n")
    print(
        "Direct seconds are measured on 2-d standardised rows without groups "
        "(its time depends on neither); * marks the model's estimate where the "
        "run was skipped. auto/direct is the measured time of auto's choice "
        "over direct's.\n"
    )
    print(
        "| d | groups | n | M | extent | direct s | pred | nufft s | pred | auto "
        "| auto/direct |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    worst, missed = 0.0, 1.0
    with cost_constants(direct_constants, fourier_constants):
        for row in fourier_rows:
            n_samples, n_components = row["n_samples"], row["n_components"]
            n_features = row["n_features"]
            predicted_direct = direct_seconds(n_samples, n_components, n_features)
            predicted_fourier = fourier_seconds(
                n_samples,
                row["feature_map"],
                row["halfwidth"],
                n_groups=row["n_groups"],
            )
            direct = measured_direct.get((n_samples, n_components))
            mark = ""
            if direct is None:
                direct, mark = predicted_direct, "*"
            choice = stats_backend(
                "auto", row["feature_map"], row["X"], n_groups=row["n_groups"]
            ).name
            ratio = (row["fourier"] if choice == "nufft" else direct) / direct
            if not mark:
                worst = max(worst, ratio)
                if choice == "direct":
                    missed = min(missed, row["fourier"] / direct)
            extent = "std" if row["extent"] is None else f"{row['extent']:g}"
            print(
                f"| {n_features} | {row['n_groups']} | {n_samples:,} | "
                f"{n_components} | {extent} | {direct:.3g}{mark} | "
                f"{predicted_direct:.3g} | {row['fourier']:.3g} | "
                f"{predicted_fourier:.3g} | {choice} | {ratio:.2f} |"
            )
    print(f"\nworst auto/direct where direct was measured: {worst:.2f}")
    print(f"best nufft/direct where auto chose direct: {missed:.2f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("part", choices=("accuracy", "timing", "calibrate"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--full",
        action="store_true",
        help="time the direct statistics at 2M points too",
    )
    parser.add_argument(
        "--max-direct",
        type=float,
        default=30.0,
        help="skip direct runs predicted longer (seconds)",
    )
    args = parser.parse_args()
    {"accuracy": accuracy, "timing": timing, "calibrate": calibrate}[args.part](args)


if __name__ == "__main__":
    main()
