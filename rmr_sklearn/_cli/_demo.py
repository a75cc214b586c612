"""``rmr demo``: the set-up job, a fit of the jacksboro DEM.

Its imports are inside :func:`demo`, so that importing the command line
(``rmr --version``) does not import numpy and scikit-learn.
"""

import pickle
import time

from rmr_sklearn._cli._parser import parser


def demo(argv=None, *, args=None):
    """Run the demo: fit a tiled model (or with ``--global`` one RMRegressor)
    on a random share of a DEM's cells, and compare it with linear griddata.

    Parameters
    ----------
    argv : list of str, default=None
        The ``rmr demo`` options (a leading ``"demo"`` is allowed).
    args : argparse.Namespace, default=None
        Options parsed already (instead of ``argv``).

    Returns
    -------
    results : dict
        ``rmse``, ``r2``, ``linear_rmse`` (linear griddata's), ``fit_seconds``,
        ``model_bytes`` (the compact model, pickled) and ``cloud_bytes`` (the
        points as float64).
    """
    import numpy as np
    from sklearn.metrics import mean_squared_error, r2_score
    from sklearn.model_selection import train_test_split

    from rmr_sklearn._cli._output import print_table, progress, size
    from rmr_sklearn._cli._steps import (
        check_model_options,
        model_summary,
        read,
        regressor,
    )

    if args is None:
        argv = list(argv or [])
        argv = argv if argv[:1] == ["demo"] else ["demo", *argv]
        args = parser("demo").parse_args(argv)
    check_model_options(args)
    if args.data:
        points = read(args, args.data)
        X, y, source = points.X, points.z, args.data
    else:
        from rmr_sklearn.datasets import load_jacksboro_dem

        dem = load_jacksboro_dem()
        X, y, source = dem.data, dem.target, "jacksboro DEM (USGS, via matplotlib)"
    cloud_bytes = int(np.column_stack([X, y]).astype(np.float64).nbytes)
    X = X.astype(np.float32) if args.float32 else X
    X_train, X_test, y_train, y_test = train_test_split(
        X, y, test_size=args.test_size, random_state=args.seed
    )
    model = regressor(args)
    start = time.perf_counter()
    with progress(len(y_train), args.quiet, args.prog):
        model.fit(X_train, y_train)
    fit_seconds = time.perf_counter() - start
    y_pred = model.predict(X_test)
    results = {
        "rmse": float(np.sqrt(mean_squared_error(y_test, y_pred))),
        "linear_rmse": _linear_rmse(X_train, y_train, X_test, y_test),
        "r2": float(r2_score(y_test, y_pred)),
        "fit_seconds": fit_seconds,
        "model_bytes": len(pickle.dumps(model.compact())),
        "cloud_bytes": cloud_bytes,
    }
    print_table(
        [
            ("data", f"{source}: {len(y)} points"),
            ("train/test", f"{len(y_train)} / {len(y_test)} points"),
            ("model", model_summary(model)),
            ("fit time", f"{fit_seconds:.2f} s"),
            ("test RMSE", f"{results['rmse']:.4g} (same units as z)"),
            (
                "linear griddata",
                f"test RMSE {results['linear_rmse']:.4g} on the same split, "
                "keeping all the training points (nearest outside their hull)",
            ),
            ("test R^2", f"{results['r2']:.4f}"),
            (
                "model size",
                f"{size(results['model_bytes'])} pickled (compact), against "
                f"{size(cloud_bytes)} for the point cloud "
                f"({_times(cloud_bytes, results['model_bytes'])})",
            ),
        ]
    )
    return results


def _times(cloud_bytes, model_bytes):
    """How many times smaller the model is than the points, or larger."""
    if model_bytes <= cloud_bytes:
        return f"{cloud_bytes / model_bytes:.3g} times smaller"
    return f"{model_bytes / cloud_bytes:.3g} times larger: few points for a model"


def _linear_rmse(X_train, y_train, X_test, y_test):
    """Test RMSE of linear griddata (2-d points; nearest outside the hull),
    the gridding a tiled model replaces; NaN for other dimensions."""
    import numpy as np

    if X_train.shape[1] != 2:
        return float("nan")
    from scipy.interpolate import griddata

    predicted = griddata(X_train, y_train, X_test, method="linear")
    outside = np.isnan(predicted)
    predicted[outside] = griddata(X_train, y_train, X_test[outside], method="nearest")
    return float(np.sqrt(np.mean((predicted - y_test) ** 2)))
