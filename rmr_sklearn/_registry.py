"""The classes of rmr_sklearn that a saved model may hold.

:func:`rmr_sklearn.io.load_model` trusts these in a ``.skops`` file, besides
the types that skops trusts itself. They are found by walking the package, not
listed by hand: a class added to any module (an estimator, a backend's
state, a fitted model's parts) is trusted as soon as it exists, and a list
that someone forgot to extend can no longer make a saved model unloadable.

The walk leaves out the package's edges, the modules that read and write
files and parse command lines: no model holds their objects.
"""

import importlib
import inspect
import pkgutil
from functools import cache

# Relative to the package walked.
_EDGES = ("io", "_cli", "__main__")


@cache
def model_classes(package="rmr_sklearn"):
    """The classes defined in ``package``'s modules, its edges left out.

    Parameters
    ----------
    package : str, default="rmr_sklearn"
        The package to walk, with its subpackages.

    Returns
    -------
    classes : tuple of type
        Sorted by :func:`type_name`.

    Examples
    --------
    >>> from rmr_sklearn import BlockKFold, RMRegressor
    >>> from rmr_sklearn._registry import model_classes
    >>> {RMRegressor, BlockKFold} <= set(model_classes())
    True
    """
    found = {
        cls
        for module in _modules(package, package)
        for cls in vars(module).values()
        if inspect.isclass(cls) and cls.__module__ == module.__name__
    }
    return tuple(sorted(found, key=type_name))


def type_name(cls):
    """A class's name as skops writes it in a file: ``module.Name``."""
    return f"{cls.__module__}.{cls.__name__}"


def _modules(root, package):
    edges = {f"{root}.{edge}" for edge in _EDGES}
    path = importlib.import_module(package).__path__
    for info in pkgutil.iter_modules(path, f"{package}."):
        if info.name in edges:
            continue
        try:
            module = importlib.import_module(info.name)
        except ImportError as exc:
            if exc.name is None or exc.name.split(".")[0] == root.split(".")[0]:
                raise  # a bug of ours, not a missing optional package
            continue  # its classes cannot be in a model loaded here either
        yield module
        if info.ispkg:
            yield from _modules(root, info.name)
