"""Model files: skops' format, which loads without running code, and pickles."""

import functools
import io
import os
import pickle
import zipfile
from pathlib import Path

from rmr_sklearn._registry import model_classes, type_name
from rmr_sklearn.io._common import dispatch
from rmr_sklearn.io._safe import atomic_write

_MODEL_FORMATS = {".skops": "skops", ".pkl": "pickle", ".pickle": "pickle"}


def save_model(model, path):
    """Save a model, in the format its file's extension names.

    The file is written beside ``path`` and renamed into place once it is
    complete: if saving fails (a model that cannot be pickled, a full disk),
    a file already at ``path`` is left as it was.

    Parameters
    ----------
    model : estimator
        The model, e.g. a fitted :class:`~rmr_sklearn.RMRegressor`; call its
        ``compact()`` first to save it without the statistics that
        ``partial_fit`` and ``predict(return_std=True)`` need (a few times
        ``n_components`` numbers instead of ``n_components**2``).
    path : str or path-like
        A ``.skops`` file, skops' format, which :func:`load_model` reads
        without running code from the file (needs skops:
        ``pip install skops``), or a ``.pkl`` or ``.pickle`` file, a pickle;
        the extension's case does not matter.

    Raises
    ------
    ValueError
        If the extension is not one of those above.
    ImportError
        If a ``.skops`` file is asked for and skops is not installed.

    See Also
    --------
    load_model : Load the model back.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor
    >>> from rmr_sklearn.io import load_model, save_model
    >>> X = np.random.RandomState(0).uniform(size=(200, 2))
    >>> model = RMRegressor(n_components=20, random_state=0).fit(X, X[:, 0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "terrain.skops")
    ...     save_model(model.compact(), path)
    ...     loaded = load_model(path)
    >>> bool((loaded.predict(X) == model.predict(X)).all())
    True
    """
    if dispatch(path, _MODEL_FORMATS, "model file") == "skops":
        dump = _dump_skops
    else:
        dump = functools.partial(pickle.dump, protocol=pickle.HIGHEST_PROTOCOL)
    with atomic_write(path) as f:
        dump(model, f)


def load_model(path):
    """Load a model saved by :func:`save_model`.

    A ``.skops`` file is read by skops, which rebuilds the model from the
    types the file lists and runs no code from it. skops trusts Python's
    numbers and containers, numpy's and scipy's arrays and functions and
    scikit-learn's estimators; ``load_model`` also trusts the classes that
    rmr_sklearn's models are made of (every class of the package outside
    :mod:`rmr_sklearn.io` and the command line: the estimators, splitters
    such as :class:`~rmr_sklearn.BlockKFold`, the mapping, the statistics,
    the coverage raster, SGD's state), and refuses a file that holds any
    other type.

    Parameters
    ----------
    path : str or path-like
        A ``.skops``, ``.pkl`` or ``.pickle`` file.

    Returns
    -------
    model : estimator
        The scikit-learn estimator the file holds.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If the extension is not one of those above, the file cannot be read
        in that format, it holds something other than a scikit-learn
        estimator, or (``.skops``) it holds a type that is not trusted.
    ImportError
        If the file is ``.skops`` and skops is not installed.

    Warnings
    --------
    Loading a pickle runs code that the file names: load ``.pkl`` and
    ``.pickle`` files only from sources you trust, and prefer ``.skops``.

    See Also
    --------
    save_model : Save a model.

    Examples
    --------
    >>> import tempfile, os
    >>> import numpy as np
    >>> from rmr_sklearn import RMRegressor
    >>> from rmr_sklearn.io import load_model, save_model
    >>> X = np.random.RandomState(0).uniform(size=(200, 2))
    >>> model = RMRegressor(n_components=20, random_state=0).fit(X, X[:, 0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = os.path.join(folder, "terrain.pkl")
    ...     save_model(model, path)
    ...     loaded = load_model(path)
    >>> type(loaded).__name__, loaded.stats_.n_samples
    ('RMRegressor', 200)
    """
    fmt = dispatch(path, _MODEL_FORMATS, "model file")
    if not Path(path).is_file():
        raise FileNotFoundError(f"No model file at {os.fspath(path)!r}.")
    model = _load_skops(path) if fmt == "skops" else _load_pickle(path)
    from sklearn.base import BaseEstimator

    if not isinstance(model, BaseEstimator):
        raise ValueError(
            f"{os.fspath(path)} holds a {type(model).__name__}, not a model "
            "(a scikit-learn estimator)."
        )
    return model


def _dump_skops(model, file):
    """skops' file of ``model``, its JSON schema deflated: skops describes
    every object there, 2.4 of the 3.7 MiB of a tiled DEM model (66 tiles)
    stored as is, 1.45 MiB with it deflated (its pickle: 1.26 MiB). The arrays
    stay stored: floats hardly compress (a model's 30.7 MiB of statistics,
    4% smaller for 0.8 s more)."""
    stored = io.BytesIO()
    _skops_io("save_model").dump(model, stored)
    with zipfile.ZipFile(stored) as source, zipfile.ZipFile(file, "w") as target:
        for entry in source.infolist():
            text = entry.filename.endswith(".json")
            method = zipfile.ZIP_DEFLATED if text else zipfile.ZIP_STORED
            target.writestr(entry.filename, source.read(entry), compress_type=method)


def _skops_io(caller):
    try:
        import skops.io
    except ImportError as exc:
        raise ImportError(
            f"{caller} needs skops for .skops files; install it with pip install "
            '"rmr_sklearn[cli]" (or pip install skops), or use a .pkl file.'
        ) from exc
    return skops.io


def _load_skops(path):
    import json

    sio = _skops_io("load_model")
    try:
        untrusted = set(sio.get_untrusted_types(file=path))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(
            f"{os.fspath(path)} is not a skops model file: {exc}."
        ) from exc
    refused = sorted(untrusted - {type_name(cls) for cls in model_classes()})
    if refused:
        raise ValueError(
            f"{os.fspath(path)} holds types that load_model does not trust: "
            f"{', '.join(refused)}; it trusts those that skops trusts by default "
            "(Python's numbers and containers, numpy's and scipy's arrays and "
            "functions, scikit-learn's estimators) and the classes that "
            "rmr_sklearn's models are made of. If you trust the file's source, "
            "review them with skops.io.get_untrusted_types and load it with "
            "skops.io.load."
        )
    try:
        # Exactly the types of ours that the file holds.
        return sio.load(path, trusted=sorted(untrusted))
    except Exception as exc:
        raise ValueError(
            f"{os.fspath(path)} could not be loaded by skops: {exc}"
        ) from exc


def _load_pickle(path):
    with open(path, "rb") as f:
        try:
            return pickle.load(f)
        # Bytes that are not a pickle fail in many ways.
        except Exception as exc:
            raise ValueError(
                f"{os.fspath(path)} is not a readable pickle of a model: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
