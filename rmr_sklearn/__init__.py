"""Random Mapping Regression for scikit-learn.

Turn large, noisy, gappy point clouds into compact, queryable models with
random mapping features ``s = g(W x + b)`` and ridge regression solved from
additive sufficient statistics.
"""

import importlib

__version__ = "0.2.0"

# The public names and the modules that define them, imported on first use
# (PEP 562) so that ``rmr --version`` and ``rmr --help`` do not wait seconds
# for scikit-learn and scipy.
_PUBLIC = {
    "BaggedRMR": "rmr_sklearn._bagging",
    "BlockKFold": "rmr_sklearn._choosing.splitters",
    "RMRegressor": "rmr_sklearn._regressor",
    "RMRegressorCV": "rmr_sklearn._cv",
    "RandomMappingFeatures": "rmr_sklearn._mapping",
    "TiledRMR": "rmr_sklearn._tiled",
    "expected_failed_checks": "rmr_sklearn._checks",
    "progress": "rmr_sklearn._progress",
    "reporting_progress": "rmr_sklearn._parallel",
}

__all__ = [
    "BaggedRMR",
    "BlockKFold",
    "RMRegressor",
    "RMRegressorCV",
    "RandomMappingFeatures",
    "TiledRMR",
    "__version__",
    "expected_failed_checks",
    "progress",
    "reporting_progress",
]


def __getattr__(name):
    if name not in _PUBLIC:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value  # once imported, a plain attribute
    return value


def __dir__():
    return sorted({*globals(), *_PUBLIC})
