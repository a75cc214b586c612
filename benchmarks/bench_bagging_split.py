"""BaggedRMR's content split against the positional split it replaced.

BaggedRMR (combine="average") deals the rows to its members by a seeded hash
of their values, so that a weight counts as repeated rows. Before, it split
the row positions by a seeded permutation into near-equal blocks. This
script measures whether the averaged model's test error changed: for each
data set and ``n_estimators``, over several seeds, the test MSE of

- ``content``: ``BaggedRMR(RMRegressor(), n_estimators=k, random_state=seed)``;
- ``positional``: the same shared mapping (``mapping_`` of that fit, which
  does not depend on the split) and members with the same parameters and
  seeds, fitted through ``RMRegressor.fit_mapped`` on the blocks of a
  permutation of the row positions, their coefficients averaged (the old
  ``split_rows``).

Data: planet (70/30, seed 0) when ``planet.xyz`` is present, and a random
sample of the jacksboro DEM (70/30). The members are ``RMRegressor()`` with
the package defaults unless ``--n-components`` is given.

    OMP_NUM_THREADS=1 python benchmarks/bench_bagging_split.py [--quick]
"""

import argparse

import numpy as np
from _common import DEFAULT_PLANET, planet_split
from sklearn.base import clone
from sklearn.metrics import mean_squared_error
from sklearn.model_selection import train_test_split

from rmr_sklearn import BaggedRMR, RMRegressor
from rmr_sklearn.datasets import load_jacksboro_dem


def positional_subsets(n_samples, n_subsets, seed):
    """The old split: a seeded permutation of the positions cut into
    near-equal blocks, each sorted."""
    order = np.random.RandomState(seed).permutation(n_samples)
    return [np.sort(part) for part in np.array_split(order, n_subsets)]


def positional_mse(member, mapping, train, test, subsets, member_seeds):
    """Test MSE of the average of ``member``'s copies fitted on the shared
    ``mapping``, one on each subset of the training rows."""
    (X, y), (X_test, y_test) = train, test
    coefs, intercepts = [], []
    for rows, member_seed in zip(subsets, member_seeds, strict=True):
        fitted = clone(member).set_params(random_state=int(member_seed))
        fitted.fit_mapped(mapping, X=X[rows], y=y[rows])
        coefs.append(fitted.coef_)
        intercepts.append(fitted.intercept_)
    predicted = mapping.transform(X_test) @ np.mean(coefs, axis=0)
    return mean_squared_error(y_test, predicted + np.mean(intercepts))


def datasets(args):
    split = planet_split(args.planet)
    if split is not None:
        yield "planet", split
    dem = load_jacksboro_dem()
    rng = np.random.RandomState(0)
    rows = rng.choice(len(dem.target), args.dem_rows, replace=False)
    yield (
        f"DEM sample ({args.dem_rows:,})",
        train_test_split(
            dem.data[rows], dem.target[rows], test_size=0.3, random_state=0
        ),
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--planet", default=DEFAULT_PLANET)
    parser.add_argument("--n-estimators", type=int, nargs="+", default=[2, 4, 8, 16])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--dem-rows", type=int, default=20_000)
    parser.add_argument("--n-components", type=int, default=None)
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    args = parser.parse_args()
    if args.quick:
        args.n_estimators, args.seeds, args.dem_rows = [2], 1, 2_000
        args.n_components = args.n_components or 100
    member = RMRegressor()
    if args.n_components is not None:
        member.set_params(n_components=args.n_components)
    print(
        f"{'data':<20} {'k':>3}  {'MSE content':>22}  {'MSE positional':>22}  "
        f"{'content/positional':>18}"
    )
    for name, (X, X_test, y, y_test) in datasets(args):
        for k in args.n_estimators:
            content, positional = [], []
            for seed in range(args.seeds):
                bagged = BaggedRMR(member, n_estimators=k, random_state=seed)
                bagged.fit(X, y)
                content.append(mean_squared_error(y_test, bagged.predict(X_test)))
                # BaggedRMR draws the split's seed first, then the members'.
                rng = np.random.RandomState(seed)
                split_seed = int(rng.randint(2**31 - 1))
                member_seeds = rng.randint(2**31 - 1, size=k)
                positional.append(
                    positional_mse(
                        member,
                        bagged.mapping_,
                        (X, y),
                        (X_test, y_test),
                        positional_subsets(len(X), k, split_seed),
                        member_seeds,
                    )
                )
            ratio = np.mean(content) / np.mean(positional)
            print(
                f"{name:<20} {k:>3}  {np.mean(content):>10.5g} +- "
                f"{np.std(content):<9.2g}  {np.mean(positional):>10.5g} +- "
                f"{np.std(positional):<9.2g}  {ratio:>18.4f}"
            )


if __name__ == "__main__":
    main()
