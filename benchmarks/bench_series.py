"""The automatic weight scale on 1-d signals.

For each signal, sampled at ``n`` uniform points of [0, 100] with noise 0.05,
``RMRegressor()`` (M = 2000, "auto" scale and penalty) is scored by its RMSE
against the noise-free signal on 3,000 new points, beside the best of
``RMRegressor(weight_scale=s)`` over a grid of fixed scales (16 of them, a
sqrt(2) apart from 10). The signals: one sine; two sines,
``sin(x) + 0.3 sin(k x)`` for k = 2, 3, 5 and 7.3; a chirp
``sin(0.002 x**2)``; and a random walk (a Brownian path, interpolated).

Two faults showed here (docs/benchmarks.rst): the walk over scales stopped
on the plateau between the scale of the first sine and the one that reaches
the second (now it looks past a plateau while its model misses detail), and
the 1-d rescaling of a smaller search's best scale by
``min(n, M) / min(n', M')`` overshot where the best scale does not grow with
the rows (now by its square root).

    python benchmarks/bench_series.py [--rows 1000 5000]
"""

import argparse

import numpy as np

from rmr_sklearn import RMRegressor

SCALES = 10.0 * 2.0 ** (np.arange(16) / 2)
NOISE = 0.05


def signals(rng):
    """(name, function of x) of the benchmark."""
    path_x = np.linspace(0, 100, 200_001)
    path = np.cumsum(rng.normal(size=path_x.size)) * 0.02
    found = [("one sine", np.sin)]
    for k in (2.0, 3.0, 5.0, 7.3):
        found.append(
            (f"two sines, k={k:g}", lambda x, k=k: np.sin(x) + 0.3 * np.sin(k * x))
        )
    found.append(("chirp", lambda x: np.sin(0.002 * x**2)))
    found.append(("random walk", lambda x: np.interp(x, path_x, path)))
    return found


def rmse(model, x, truth):
    return float(np.sqrt(np.mean((model.predict(x[:, None]) - truth) ** 2)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, nargs="+", default=[1000, 5000])
    args = parser.parse_args()
    rng = np.random.RandomState(0)
    print(
        f"{'signal':22s} {'rows':>6s} {'auto scale':>10s} {'auto RMSE':>10s} "
        f"{'best scale':>10s} {'best RMSE':>10s} {'ratio':>6s}"
    )
    for name, signal in signals(rng):
        for n in args.rows:
            x = rng.uniform(0, 100, n)
            y = signal(x) + NOISE * rng.normal(size=n)
            x_test = rng.uniform(0, 100, 3000)
            truth = signal(x_test)
            auto = RMRegressor(random_state=0).fit(x[:, None], y)
            fixed = [
                rmse(
                    RMRegressor(weight_scale=s, random_state=0).fit(x[:, None], y),
                    x_test,
                    truth,
                )
                for s in SCALES
            ]
            best = int(np.argmin(fixed))
            error = rmse(auto, x_test, truth)
            print(
                f"{name:22s} {n:6d} {auto.weight_scale_:10.4g} {error:10.4f} "
                f"{SCALES[best]:10.4g} {fixed[best]:10.4f} {error / fixed[best]:6.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
