"""The Fourier backend's evaluation of fitted sin and cos models: at points
by a type-3 non-uniform FFT from the M frequencies (about n + M work instead
of n M), and on grids by separable products (exact, no transform)."""

import numpy as np

from rmr_sklearn._fourier import (
    DEFAULT_EPS,
    check_applies,
    check_grid_fits,
    fourier_applies,
    grid_bytes,
    grid_points,
    halfwidth,
    import_finufft,
    phases_of,
    plan_transform,
    point_halfwidth,
    real_part,
    standardised_columns,
)
from rmr_sklearn._stats import available_memory

__all__ = ["fourier_grid", "fourier_predict", "predict_fits_memory"]

# Points of one prediction plan (about 100 bytes each, with its output).
_PREDICT_POINTS = 2**20
# Bytes of one block of the grid evaluation's operands.
_GRID_BLOCK_BYTES = 32 * 2**20


def _as_2d_coef(coef, intercept):
    coef = np.asarray(coef, dtype=np.float64)
    coef = coef[:, None] if coef.ndim == 1 else coef
    intercept = np.broadcast_to(np.asarray(intercept, dtype=np.float64), coef.shape[1:])
    return coef, intercept


def fourier_predict(feature_map, coef, intercept, X, *, n_threads=1, eps=DEFAULT_EPS):
    """``S(X) @ coef + intercept`` of a sin or cos mapping, by non-uniform FFTs.

    A type-3 transform from the M frequencies ``w_j`` (as sources, with
    strengths ``coef_jt e^{i b_j}``) to the n standardised points: about
    n + M work instead of n M, in blocks of rows.

    Parameters
    ----------
    feature_map : FeatureMap
        A ``"sin"`` or ``"cos"`` mapping of 1 to 3 features.
    coef : ndarray of shape (n_components, n_targets) or (n_components,)
    intercept : ndarray of shape (n_targets,) or float
    X : ndarray of shape (n_samples, n_features)
        Validated rows.
    n_threads : int, default=1
        finufft's threads.
    eps : float, default=1e-14
        finufft's accuracy, relative to ``Σ_j |coef_jt|``.

    Returns
    -------
    prediction : ndarray of shape (n_samples, n_targets)

    Raises
    ------
    ImportError
        When finufft is not installed.
    MemoryError
        When the transform's grid (large for points far from the training
        data's scale) would not fit in memory.
    """
    finufft = import_finufft()
    check_applies(feature_map)
    coef, intercept = _as_2d_coef(coef, intercept)
    n_samples, n_targets = X.shape[0], coef.shape[1]
    prediction = np.empty((n_samples, n_targets))
    if n_samples == 0:
        return prediction
    weights = feature_map.weights
    n_grid = _predict_grid_points(feature_map, X, eps)
    check_grid_fits(n_grid, n_targets, n_threads, "the prediction")
    sources = [np.ascontiguousarray(column) for column in weights.T]
    strengths = np.ascontiguousarray((coef * phases_of(feature_map)[:, None]).T)
    rows = max(1, _PREDICT_POINTS // n_targets)
    for start in range(0, n_samples, rows):
        block = slice(start, start + rows)
        targets = standardised_columns(feature_map, X[block])
        plan = plan_transform(finufft, sources, targets, n_targets, eps, n_threads)
        F = plan.execute(strengths).reshape(n_targets, -1)
        prediction[block] = real_part(F, feature_map.activation).T + intercept
    return prediction


def fourier_grid(feature_map, coef, intercept, xs, ys):
    """A 2-feature sin or cos model on the grid ``xs`` x ``ys``, exactly.

    The phase separates, ``a_j = u_j(y) + v_j(x)``, and so does its sine:
    ``sin(u + v) = sin u cos v + cos u sin v`` (``cos(u + v) = cos u cos v -
    sin u sin v``). The grid is then one real matrix product
    ``[sin U, cos U] @ [coef · cos V; coef · sin V]`` of inner dimension 2M:
    (len(xs) + len(ys)) M sines instead of len(xs) len(ys) M, in blocks.

    Parameters
    ----------
    feature_map : FeatureMap
        A ``"sin"`` or ``"cos"`` mapping of 2 features.
    coef : ndarray of shape (n_components, n_targets) or (n_components,)
    intercept : ndarray of shape (n_targets,) or float
    xs : array-like of shape (n_x,)
        First coordinates of the grid's columns.
    ys : array-like of shape (n_y,)
        Second coordinates of the grid's rows.

    Returns
    -------
    grid : ndarray of shape (n_targets, n_y, n_x)
        ``grid[t, i, j]`` is target t's prediction at ``(xs[j], ys[i])``.
    """
    if not fourier_applies(feature_map) or feature_map.n_features != 2:
        raise ValueError(
            "A separable grid needs a 'sin' or 'cos' mapping of 2 features; got "
            f"activation={feature_map.activation!r} and "
            f"{feature_map.n_features} features."
        )
    coef, intercept = _as_2d_coef(coef, intercept)
    n_components, n_targets = coef.shape
    zx, zy = (np.asarray(axis, dtype=np.float64).ravel() for axis in (xs, ys))
    if feature_map.mean is not None:
        zx = (zx - feature_map.mean[0]) / feature_map.scale[0]
        zy = (zy - feature_map.mean[1]) / feature_map.scale[1]
    weights, bias = feature_map.weights, feature_map.bias
    grid = np.empty((n_targets, zy.size, zx.size))
    # sin: [sin U, cos U] @ [c cos V; c sin V],
    # cos: [cos U, sin U] @ [c cos V; -c sin V].
    columns = max(1, _GRID_BLOCK_BYTES // (16 * n_components * n_targets))
    rows = max(1, _GRID_BLOCK_BYTES // (8 * max(2 * n_components, n_targets * columns)))
    for x_start in range(0, zx.size, columns):
        x_block = slice(x_start, x_start + columns)
        V = np.outer(weights[:, 0], zx[x_block]) + bias[:, None]
        cos_v, sin_v = np.cos(V), np.sin(V, out=V)
        if feature_map.activation == "cos":
            np.negative(sin_v, out=sin_v)
        right = np.concatenate(
            [coef.T[:, :, None] * part[None] for part in (cos_v, sin_v)], axis=1
        )  # (T, 2M, nx): one (2M, nx) right factor per target
        right = right.transpose(1, 0, 2).reshape(2 * n_components, -1)
        for y_start in range(0, zy.size, rows):
            y_block = slice(y_start, y_start + rows)
            U = np.outer(zy[y_block], weights[:, 1])
            first, second = (
                (np.sin(U), np.cos(U))
                if feature_map.activation == "sin"
                else (np.cos(U), np.sin(U))
            )
            block = np.concatenate([first, second], axis=1) @ right
            block = block.reshape(-1, n_targets, right.shape[1] // n_targets)
            grid[:, y_block, x_block] = block.transpose(1, 0, 2)
    grid += intercept[:, None, None]
    return grid


def predict_fits_memory(feature_map, X, *, n_targets=1, n_threads=1):
    """Whether :func:`fourier_predict` can evaluate this model at rows ``X``:
    finufft is installed and the transform's grid fits in half the memory
    (it does not for points far from the training data's scale)."""
    try:
        import_finufft()
    except ImportError:
        return False
    n_grid = _predict_grid_points(feature_map, X, DEFAULT_EPS)
    available = available_memory()
    return (
        available is None or grid_bytes(n_grid, n_targets, n_threads) <= available / 2
    )


def _predict_grid_points(feature_map, X, eps):
    weights = feature_map.weights
    return grid_points(
        halfwidth(weights.min(axis=0), weights.max(axis=0)),
        point_halfwidth(feature_map, X),
        eps,
    )
