"""The SGD driver: averaged stochastic gradient descent on mapped row blocks.

One scikit-learn :class:`~sklearn.linear_model.SGDRegressor` per target does
the steps; this module feeds it blocks of features, turns the ridge penalty on
summed errors into SGD's per-sample one, and stops on the epoch loss as
scikit-learn's SGD does.
"""

import warnings
from dataclasses import dataclass

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.linear_model import SGDRegressor

__all__ = [
    "SGD_PARAMETERS",
    "SGDState",
    "check_sgd_input",
    "sgd_coef",
    "sgd_epoch",
    "sgd_fit",
    "sgd_penalty",
    "sgd_settings",
    "sgd_start",
]

# The estimator parameters the driver reads.
SGD_PARAMETERS = (
    "alpha",
    "fit_intercept",
    "learning_rate",
    "eta0",
    "power_t",
    "max_iter",
    "tol",
    "average",
    "shuffle",
)

# SGD stops when the epoch loss has not improved by ``tol`` this many epochs in
# a row (scikit-learn's SGD default).
_N_ITER_NO_CHANGE = 5

_MAX_SEED = np.iinfo(np.int32).max

# SGDRegressor's default penalty per sample: what alpha="auto" means for SGD,
# which keeps no statistics to choose a penalty from.
_AUTO_PENALTY_PER_SAMPLE = 1e-4


def sgd_penalty(alpha, total_weight):
    """The penalty on summed errors for SGD over rows of ``total_weight``:
    ``alpha``, or for "auto" SGDRegressor's per-sample 1e-4 times it."""
    if alpha != "auto":
        return float(alpha)
    return _AUTO_PENALTY_PER_SAMPLE * float(total_weight)


def sgd_settings(params, total_weight):
    """The driver's settings from an estimator's parameters ``params``, the
    penalty on the summed errors of rows of ``total_weight`` (all the rows
    seen, once the batch is added)."""
    settings = {name: params[name] for name in SGD_PARAMETERS}
    settings["alpha"] = sgd_penalty(params["alpha"], total_weight)
    return settings


def check_sgd_input(solver, X):
    """SGD makes sequential passes over numpy rows: refuse a dask X."""
    if solver == "sgd" and hasattr(X, "__dask_graph__"):
        raise ValueError(
            "solver='sgd' makes sequential passes over the rows and does not "
            "support dask arrays. Use a closed-form solver (e.g. solver='auto'), "
            "or pass X as a numpy array."
        )


@dataclass
class SGDState:
    """What continues an SGD fit: the per-target models, the reference
    subtracted from the targets, the (weighted) rows seen, the epochs run and
    the initial step (None until the first block sets an "auto" one)."""

    models: list
    y_offset: np.ndarray
    weight_seen: float
    n_iter: int
    eta0: float | None


def sgd_start(Y, sample_weight, rng, settings):
    """A fresh state for targets like ``Y``.

    The targets are centred on their weighted mean when there is an intercept
    (SGD's steps then start near the solution's scale); without one they are
    left as they are, so the model has no hidden intercept.
    """
    if settings["fit_intercept"]:
        y_offset = np.average(Y, axis=0, weights=sample_weight)
    else:
        y_offset = np.zeros(Y.shape[1])
    models = [
        SGDRegressor(
            penalty="l2",
            fit_intercept=settings["fit_intercept"],
            learning_rate=settings["learning_rate"],
            eta0=1.0 if settings["eta0"] == "auto" else settings["eta0"],
            power_t=settings["power_t"],
            average=settings["average"],
            shuffle=settings["shuffle"],
            random_state=int(rng.randint(_MAX_SEED)),
        )
        for _ in range(Y.shape[1])
    ]
    eta0 = None if settings["eta0"] == "auto" else float(settings["eta0"])
    return SGDState(models, y_offset, 0.0, 0, eta0)


def sgd_epoch(state, featurize, X, Y, sample_weight, rng, settings, batch_size):
    """One SGD pass over (X, Y); returns the pass's weighted squared error,
    each block's error measured before that block's update (progressive
    validation, as scikit-learn's SGD reports its epoch loss).

    The ridge penalty ``alpha`` is on summed errors; SGD's per-sample penalty
    is ``alpha`` over the (weighted) number of rows seen so far.
    """
    state.weight_seen += float(sample_weight.sum())
    for model in state.models:
        model.set_params(alpha=settings["alpha"] / state.weight_seen)
    n_samples = X.shape[0]
    order = rng.permutation(n_samples) if settings["shuffle"] else np.arange(n_samples)
    loss = 0.0
    for start in range(0, n_samples, batch_size):
        rows = order[start : start + batch_size]
        S = featurize(X[rows])
        if state.eta0 is None:
            # The normalised LMS step: below 2 / E|s|^2 the updates are stable
            # whatever the number of features (a fixed 0.01 diverged at
            # n_components=2000).
            state.eta0 = 1.0 / max(float(np.mean(np.sum(S * S, axis=1))), 1e-12)
            for model in state.models:
                model.set_params(eta0=state.eta0)
        Yc = Y[rows] - state.y_offset
        for target, model in enumerate(state.models):
            residual = Yc[:, target]
            if hasattr(model, "coef_"):
                residual = residual - model.predict(S)
            loss += sample_weight[rows] @ residual**2
            model.partial_fit(S, Yc[:, target], sample_weight=sample_weight[rows])
    state.n_iter += 1
    return loss


def sgd_fit(featurize, X, Y, sample_weight, rng, settings, batch_size):
    """A whole SGD fit: epochs until the loss stops improving or ``max_iter``."""
    state = sgd_start(Y, sample_weight, rng, settings)
    total_weight = float(sample_weight.sum())
    best_loss, no_improvement = np.inf, 0
    tol = settings["tol"]
    for _ in range(settings["max_iter"]):
        # Each epoch sees every row once: the penalty is that of one pass.
        state.weight_seen = 0.0
        loss = sgd_epoch(
            state, featurize, X, Y, sample_weight, rng, settings, batch_size
        )
        loss /= total_weight
        if tol is not None:
            no_improvement = no_improvement + 1 if loss > best_loss - tol else 0
            best_loss = min(best_loss, loss)
            if no_improvement >= _N_ITER_NO_CHANGE:
                break
    else:
        if tol is not None:
            warnings.warn(
                f"SGD reached max_iter={settings['max_iter']} epochs before its loss "
                f"stopped improving by tol={tol}; increase max_iter.",
                ConvergenceWarning,
                stacklevel=3,
            )
    return state


def sgd_coef(state):
    """The state's model as float64 ``coef`` (M, T) and ``intercept`` (T,)."""
    coef = np.column_stack([model.coef_ for model in state.models])
    intercept = state.y_offset + np.array(
        [float(np.ravel(model.intercept_)[0]) for model in state.models]
    )
    return coef.astype(np.float64), intercept
