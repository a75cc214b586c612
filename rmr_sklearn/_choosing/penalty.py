"""The ridge penalty: ``alpha="auto"`` and the criteria that score a penalty.

The penalty is chosen on a grid relative to the largest eigenvalue of the
centred Gram matrix, ``alpha = r * lambda_max`` for r in ``RELATIVE_ALPHAS``:
the best absolute alpha spans 17 decades across data sets, the relative one
far less, and the floor ``r >= 1e-5`` keeps the system's condition number
below 1e5, so that coefficients do not depend on rounding (thread counts, the
nufft backend) beyond 1e-9 or so. On the suite (``benchmarks/
bench_defaults.py``) the floor cost at most 0.0005 in R² at the default
n_components.

Two criteria score a penalty:

- **exact leave-one-out cross-validation** (``loo_scores``) for small data,
  whose features can be materialised: one eigendecomposition of the rows'
  centred kernel (or of the features' Gram, when there are fewer features
  than rows) serves every penalty. It is exact where GCV is not
  (on 40 points GCV lost up to 0.08 R² against cross-validation), and it
  costs one eigendecomposition where 5-fold CV cost five; rows that
  repeat are merged into one weighted row first, so that a weight counts as
  repeated rows (scikit-learn's convention) and a row's copies leave
  together;
- **generalised cross-validation** (``gcv_scores``) from one eigendecomposition
  of the centred statistics, for everything else: it equalled the best penalty
  to four digits on every terrain of the suite. It is guarded (no penalty whose
  degrees of freedom exceed ``n - sqrt(n)``), which prevents its known failure
  when the model can interpolate the data.

The eigendecompositions run on one BLAS thread: LAPACK's threaded ``eigh``
was 6 to 25 times slower than one thread on this project's 2-core machines
(n = 480 to 2000, ``benchmarks/bench_defaults.py``). They are numpy's, which
releases the GIL (scipy's LAPACK wrappers hold it), so that a weight-scale
search scores candidates on the cores the single thread leaves idle.
"""

import numpy as np
from scipy.linalg import lapack
from scipy.sparse.linalg import eigsh

from rmr_sklearn._choosing.costs import EIGH_COST, fit_cost, loo_cost, walk_cost
from rmr_sklearn._mapping import block_sizes
from rmr_sklearn._parallel import single_threaded_blas
from rmr_sklearn._solve import weighted_system

__all__ = [
    "CV_MAX_ROWS",
    "RELATIVE_ALPHAS",
    "SAMPLED_MAX_ROWS",
    "auto_penalty",
    "block_penalty_weights",
    "choose_alpha",
    "chooses_by_gcv",
    "distinct_rows",
    "gcv_scores",
    "loo_scores",
    "loo_walk",
    "penalty_for",
    "penalty_rows",
    "penalty_weights_of",
]

# alpha / lambda_max, a quarter decade apart; see the module docstring.
RELATIVE_ALPHAS = 10.0 ** np.arange(-5.0, 2.001, 0.25)

# Up to this many rows the penalty is chosen by leave-one-out on materialised
# features; above it by guarded GCV from the statistics.
CV_MAX_ROWS = 1000
# Up to this many rows, a random CV_MAX_ROWS of them may choose the penalty.
SAMPLED_MAX_ROWS = 4000
# GCV is used where its eigendecomposition costs at most this share of the
# pass that summed its statistics.
_GCV_SHARE = 0.2
# A walk from a search's penalty scores at most this share of the fit's cost,
# on no fewer rows than this (fewer, in quarter-octave steps, as M falls to
# the rows' number: on 1,000 rows of 1,000 features all rows cost 2.2 fits,
# 500 of them 0.4). With the search's 0.75 of a fit, a default fit models
# 2.1 fixed ones, room under 2.5 for what the models leave out. From 0.5 to
# 0.35, M = 2000 and 1,000-2,000 rows: the 2-d sine of 2,000 rows 2.62 ->
# 2.44 times a fixed fit on two threads (its walk on 840 rows, not 1,000), its
# test R² the same to 4 digits, and friedman1-3 and the defaults suite's R²
# the same or up to 0.0014 higher (``benchmarks/bench_windows.py``,
# ``bench_defaults.py``); the 1-d series of 1,000 rows of
# ``bench_series.py``, walked on 706 rows instead of 840, -3% to +5% RMSE.
_WALK_SHARE = 0.35
_MIN_WALK_ROWS = 500


def _centred_totals(stats, fit_intercept):
    """Weighted sums of squares of the targets about their mean (or about 0
    without an intercept), shape (T,)."""
    if fit_intercept:
        return np.maximum(stats.yy - stats.sum_y**2 / stats.sum_w, 0.0)
    offset = stats.y_offset
    return stats.yy + 2 * offset * stats.sum_y + stats.sum_w * offset**2


def gcv_scores(stats, relative_alphas, fit_intercept, penalty_weights=None):
    """Guarded generalised cross-validation of ridge penalties, from one
    eigendecomposition of the centred Gram matrix of ``stats``.

    Parameters
    ----------
    stats : SufficientStats
    relative_alphas : ndarray
        Penalties relative to the Gram's largest eigenvalue.
    fit_intercept : bool
    penalty_weights : ndarray of shape (M,), default=None
        Per-feature weights of the penalty: the penalties scored are
        ``alpha * w`` (and lambda_max that of the rescaled system).

    Returns
    -------
    alphas : ndarray
        The absolute penalties scored.
    scores : ndarray of shape (n_alphas,)
        GCV estimate of the mean over targets of residual variance / target
        variance (lower is better); ``inf`` where the penalty's degrees of
        freedom exceed ``n - sqrt(n)`` (n the total sample weight: weights
        count as repeated rows).
    """
    gram, cross, _, _ = weighted_system(stats, fit_intercept, penalty_weights)
    with single_threaded_blas():
        eigenvalues, eigenvectors = np.linalg.eigh(gram)
    lam = np.clip(eigenvalues, 0.0, None)[:, None]
    alphas = relative_alphas * _penalty_scale(lam[-1, 0], np.trace(stats.gram))
    weights = (eigenvectors.T @ cross) ** 2  # (M, T)
    totals = _centred_totals(stats, fit_intercept)
    safe_totals = _nonzero_totals(totals)
    # Weights count as repeated rows (scikit-learn's convention).
    n_samples = stats.sum_w
    scores = np.full(len(alphas), np.inf)
    for i, alpha in enumerate(alphas):
        df = float((lam / (lam + alpha)).sum()) + fit_intercept
        if df > n_samples - np.sqrt(n_samples):
            continue
        # RSS = total - sum_i p_i^2 (lam_i + 2 alpha) / (lam_i + alpha)^2
        explained = np.sum(weights * (lam + 2 * alpha) / (lam + alpha) ** 2, axis=0)
        rss = np.maximum(totals - explained, 0.0)
        scores[i] = np.mean(rss / safe_totals) / (1.0 - df / n_samples) ** 2
    return alphas, scores


def distinct_rows(X, Y, sample_weight):
    """The rows with positive weight, each distinct ``(x, y)`` once with the
    sum of its copies' weights, sorted: a weighted data set and the same data
    with its rows repeated give the same arrays."""
    keep = sample_weight > 0
    values = np.column_stack([X[keep], Y[keep]])
    unique, inverse = np.unique(values, axis=0, return_inverse=True)
    weights = np.bincount(inverse.ravel(), weights=sample_weight[keep])
    n_columns = X.shape[1]
    return (
        unique[:, :n_columns].astype(X.dtype, copy=False),
        unique[:, n_columns:],
        weights,
    )


def _centred_rows(S, Y, sample_weight, fit_intercept):
    """``(A, residual, intercept_leverage)`` of :func:`loo_scores`: the
    weighted features and targets, centred when there is an intercept, and
    each row's leverage on the intercept."""
    S = np.asarray(S, dtype=np.float64)
    root = np.sqrt(sample_weight)
    if not fit_intercept:
        return S * root[:, None], Y * root[:, None], 0.0
    total = sample_weight.sum()
    A = (S - sample_weight @ S / total) * root[:, None]
    residual = (Y - sample_weight @ Y / total) * root[:, None]
    return A, residual, sample_weight / total


def _penalty_scale(largest, total):
    """What the relative penalties multiply: the centred Gram's largest
    eigenvalue ``largest``, at least ``sqrt(eps)`` times the features' sum
    of squares ``total``. Near that it is the rounding of the centring
    (rows whose features are all alike: identical inputs), and penalties
    relative to it were too small for a definite system (alpha 1e-25, a
    minimum-norm fallback, and a posterior std of 9.9 for targets of std 1);
    on rows that differ it is far above (features that vary at all hold
    more than 1e-8 of their sum of squares)."""
    floor = np.sqrt(np.finfo(np.float64).eps) * float(total)
    return max(float(largest), floor, np.finfo(np.float64).tiny)


def _sum_of_squares(S, sample_weight):
    """The weighted sum of squares of the features S (n, M)."""
    return float(sample_weight @ np.einsum("ij,ij->i", S, S))


def _nonzero_totals(totals):
    """The targets' sums of squares that scores divide by, 1 for a constant
    target (whose score is then its raw error)."""
    return np.where(totals > 0, totals, 1.0)


def loo_scores(S, Y, sample_weight, relative_alphas, fit_intercept):
    """Exact leave-one-out cross-validation of ridge penalties on
    materialised features.

    With ``A = D^½ (S - s̄)`` (D the weights, s̄ their mean of the features)
    the hat matrix is ``q qᵀ + A (AᵀA + alpha)⁻¹ Aᵀ`` with q the intercept's
    direction ``D^½ 1 / sqrt(sum w)``, so one eigendecomposition gives every
    penalty's residuals e and leverages h, and the held-out residual of row i
    is ``e_i / (1 - h_ii)``. The eigendecomposition is of the smaller of
    ``K = A Aᵀ`` (the dual, rows x rows: ``hat = U diag(λ / (λ + alpha)) Uᵀ``)
    and ``AᵀA`` (the primal, features x features: ``hat = Z diag(1 / (λ +
    alpha)) Zᵀ`` with ``Z = A V``, stable where λ is tiny); both give the
    same scores.

    Parameters
    ----------
    S : ndarray of shape (n_samples, M)
        Features.
    Y : ndarray of shape (n_samples, T)
        Targets.
    sample_weight : ndarray of shape (n_samples,)
        Positive weights.
    relative_alphas : ndarray
        Penalties relative to the largest eigenvalue of K.
    fit_intercept : bool

    Returns
    -------
    alphas : ndarray
        The absolute penalties scored.
    scores : ndarray of shape (n_alphas,)
        Mean over targets of the held-out weighted squared error over the
        targets' weighted sum of squares (lower is better).
    """
    A, residual, intercept_leverage = _centred_rows(S, Y, sample_weight, fit_intercept)
    dual = A.shape[0] <= A.shape[1]
    with single_threaded_blas():
        eigenvalues, vectors = np.linalg.eigh(A @ A.T if dual else A.T @ A)
        basis = vectors if dual else A @ vectors
    eigenvalues = np.clip(eigenvalues, 0.0, None)
    alphas = relative_alphas * _penalty_scale(
        eigenvalues[-1], _sum_of_squares(S, sample_weight)
    )
    projections = basis.T @ residual  # (k, T)
    # The hat matrix of each penalty is basis diag(share) basisᵀ; all the
    # penalties at once, as two products (a loop of matrix-vector products
    # cost a third of the whole on 500-1,000 rows).
    denominators = eigenvalues[None, :] + alphas[:, None]  # (n_alphas, k)
    shares = eigenvalues / denominators if dual else 1.0 / denominators
    n_rows, n_targets = residual.shape
    fitted = basis @ (shares.T[:, :, None] * projections[:, None, :]).reshape(
        len(eigenvalues), len(alphas) * n_targets
    )
    errors = residual[:, None, :] - fitted.reshape(n_rows, len(alphas), n_targets)
    leverage = np.asarray(intercept_leverage)[..., None] + basis**2 @ shares.T
    held_out = errors / np.maximum(1.0 - leverage, 1e-12)[:, :, None]
    totals = _nonzero_totals(np.sum(residual**2, axis=0))
    scores = np.mean(np.sum(held_out**2, axis=0) / totals, axis=1)
    return alphas, scores


def _penalised_factor(system, alpha):
    """The upper Cholesky factor ``U`` of ``system + alpha I`` (``Uᵀ U``),
    or None where it is not positive definite."""
    penalised = system.copy()
    penalised.flat[:: len(penalised) + 1] += alpha
    # The transpose is the symmetric system in LAPACK's (Fortran) order, so
    # that the wrappers do not copy it.
    factor, info = lapack.dpotrf(penalised.T, lower=0, clean=1, overwrite_a=1)
    return factor if info == 0 else None


def _kernel_loo_score(kernel, residual, totals, intercept_leverage, alpha):
    """The score of :func:`loo_scores` at one penalty (``totals`` its
    denominators), from the rows' centred kernel ``K = A Aᵀ`` and one
    Cholesky factorisation ``Uᵀ U`` of ``K + alpha I``: the hat matrix is
    ``q qᵀ + I - alpha (K + alpha I)⁻¹``, and the inverse's diagonal holds
    the squared norms of ``U⁻¹``'s rows."""
    factor = _penalised_factor(kernel, alpha)
    if factor is None:
        return np.inf
    inverse_factor, _ = lapack.dtrtri(factor, lower=0, overwrite_c=1)
    errors = alpha * (inverse_factor @ (inverse_factor.T @ residual))
    remaining = alpha * np.einsum("ij,ij->i", inverse_factor, inverse_factor)
    held_out = errors / np.maximum(remaining - intercept_leverage, 1e-12)[:, None]
    return float(np.mean(np.sum(held_out**2, axis=0) / totals))


def _gram_loo_score(gram, A, residual, totals, intercept_leverage, alpha):
    """:func:`_kernel_loo_score` from the features' centred Gram ``G = AᵀA``
    (more rows than features) and one Cholesky factorisation ``Uᵀ U`` of
    ``G + alpha I``: with ``B = U⁻ᵀ Aᵀ`` the hat matrix is ``q qᵀ + Bᵀ B``,
    its diagonal ``B``'s squared column norms."""
    factor = _penalised_factor(gram, alpha)
    if factor is None:
        return np.inf
    # A.T is A's rows in LAPACK's (Fortran) order: solved without a copy.
    whitened, info = lapack.dtrtrs(factor, A.T, lower=0, trans=1)
    if info != 0:
        return np.inf
    errors = residual - whitened.T @ (whitened @ residual)
    leverage = np.einsum("ij,ij->j", whitened, whitened) + intercept_leverage
    held_out = errors / np.maximum(1.0 - leverage, 1e-12)[:, None]
    return float(np.mean(np.sum(held_out**2, axis=0) / totals))


def _largest_eigenvalue(kernel):
    """The largest eigenvalue of a positive semi-definite ``kernel``, by a
    Lanczos iteration from a seeded random start (ones lie in the null space
    of a centred kernel, and so may its diagonal), densely for a few rows."""
    if len(kernel) <= 64:
        return float(np.linalg.eigvalsh(kernel)[-1])
    if not kernel.any():
        return 0.0
    start = np.random.RandomState(0).uniform(0.5, 1.5, len(kernel))
    return float(
        eigsh(kernel, k=1, which="LA", v0=start, tol=0, return_eigenvectors=False)[0]
    )


def loo_walk(S, Y, sample_weight, relative_alphas, fit_intercept, near):
    """The penalty of :func:`loo_scores`'s grid whose score is lowest near
    ``near``: the walk from the grid's point nearest to it while the score
    falls. Where the scores fall and then rise (a weak penalty overfits, a
    strong one underfits) it is the grid's best; on a curve with a
    shoulder (several targets whose best penalties differ) the walk may
    stop at the shoulder nearest ``near``, a local best.

    For rows no more than features each penalty scored costs one Cholesky
    factorisation of the rows' kernel, and the three to five a walk from a
    good guess takes cost about half of :func:`loo_scores`'s
    eigendecomposition (on one thread, 500 rows of 500 features: 0.019 s
    against 0.035 s; 1,000 rows of 2,000: 0.14 s against 0.23 s). With
    more rows than features, one of the features' Gram matrix and a
    triangular solve of every row (three penalties of 999 rows of 500
    features: 0.040 s against 0.057 s). The grid's scale, the largest
    eigenvalue of the smaller of the two, comes from a Lanczos iteration
    (equal to the eigendecomposition's to 1e-15).

    Returns
    -------
    alpha : float
    score : float
    """
    A, residual, intercept_leverage = _centred_rows(S, Y, sample_weight, fit_intercept)
    dual = A.shape[0] <= A.shape[1]
    system = A @ A.T if dual else A.T @ A
    alphas = relative_alphas * _penalty_scale(
        _largest_eigenvalue(system), _sum_of_squares(S, sample_weight)
    )
    totals = _nonzero_totals(np.sum(residual**2, axis=0))
    scores = {}

    def score(i):
        if i not in scores:
            common = (residual, totals, intercept_leverage, alphas[i])
            scores[i] = (
                _kernel_loo_score(system, *common)
                if dual
                else _gram_loo_score(system, A, *common)
            )
        return scores[i]

    best = int(np.argmin(np.abs(np.log(alphas / near))))
    # Factorisations on one BLAS thread, as eigendecompositions (see the
    # module docstring): on two, the default fit of a 2-d sine of 2,000 rows
    # (seven walks of 593 rows, one of 1,000) took 1.12 s, on one 0.88 s.
    with single_threaded_blas():
        for step in (1, -1):
            start = best
            while 0 <= best + step < len(alphas) and score(best + step) < score(best):
                best += step
            if best != start:
                break
        return float(alphas[best]), score(best)


def choose_alpha(stats, fit_intercept, *, rows=None, penalty_weights=None, near=None):
    """The penalty for statistics ``stats``: leave-one-out on ``rows`` (the
    materialised ``(S, Y, sample_weight)`` of the rows summed, repeated rows
    merged: see :func:`distinct_rows`) when given, else guarded GCV from the
    statistics. With ``penalty_weights`` the penalty of coefficient j is
    ``alpha * w_j`` (the features are rescaled by ``1 / sqrt(w)``, as in
    :func:`~rmr_sklearn._solve.weighted_system`). A penalty ``near`` the
    best (a smaller problem's, scaled, or a neighbouring scale's) lets
    leave-one-out walk the grid from there (:func:`loo_walk`).

    Returns
    -------
    alpha : float
    score : float
        The criterion's value at ``alpha`` (lower is better); comparable
        between calls of the same kind on the same rows.
    """
    if rows is not None:
        S, Y, sample_weight = rows
        if penalty_weights is not None:
            S = S / np.sqrt(penalty_weights)
        if near is not None:
            return loo_walk(S, Y, sample_weight, RELATIVE_ALPHAS, fit_intercept, near)
        alphas, scores = loo_scores(S, Y, sample_weight, RELATIVE_ALPHAS, fit_intercept)
    else:
        alphas, scores = gcv_scores(
            stats, RELATIVE_ALPHAS, fit_intercept, penalty_weights
        )
    if not np.isfinite(scores).any():
        # Every penalty would fit more degrees of freedom than the data has:
        # the strongest penalty of the grid.
        return float(alphas[-1]), np.inf
    best = int(np.argmin(scores))
    return float(alphas[best]), float(scores[best])


def chooses_by_gcv(n_samples, n_components):
    """Whether an "auto" penalty of ``n_samples`` rows and ``n_components``
    features is chosen by GCV on the statistics (see :func:`penalty_rows`):
    above ``SAMPLED_MAX_ROWS`` rows, or where a sampled leave-one-out would
    cost more than the GCV, or the GCV at most a fifth of the pass."""
    if n_samples <= CV_MAX_ROWS:
        return False
    gcv = EIGH_COST * n_components**3
    return (
        n_samples > SAMPLED_MAX_ROWS
        or gcv <= loo_cost(CV_MAX_ROWS, n_components)
        or gcv <= _GCV_SHARE * n_samples * n_components**2
    )


def penalty_rows(n_samples, n_components, seed, walked=False):
    """The rows whose leave-one-out scores an "auto" penalty: all of them
    (a slice) up to ``CV_MAX_ROWS``; a seeded random ``CV_MAX_ROWS`` of up to
    ``SAMPLED_MAX_ROWS`` where that costs less than a GCV of the M x M
    statistics and the GCV would cost more than a fifth of their pass; None
    (GCV) otherwise. A penalty ``walked`` from a search's (see
    :func:`choose_alpha`) is scored on fewer rows where they would cost
    more than half the fit, down to 500.

    A penalty is an absolute ``alpha`` of summed statistics, nearly the same
    on a share of the rows when the share is not small: the one chosen on
    1,000 rows was within 0.3% of GCV's test MSE at 2,000 and 4,000 rows of
    planet and a 2-d sine, and 2-12% better on friedman1 and a DEM sample,
    where GCV chose too weak a penalty. On 35,751 rows of planet it was 440
    times GCV's, and the test MSE 1.8 times (``benchmarks/bench_defaults.py``).
    """
    if chooses_by_gcv(n_samples, n_components):
        return None
    count = min(n_samples, CV_MAX_ROWS)
    if walked:
        budget = _WALK_SHARE * fit_cost(n_samples, n_components)
        while count > _MIN_WALK_ROWS and walk_cost(count, n_components) > budget:
            count = max(_MIN_WALK_ROWS, int(count / 2**0.25))
    if count == n_samples:
        return slice(None)
    rng = np.random.RandomState(seed)
    return np.sort(rng.choice(n_samples, count, replace=False))


def auto_penalty(
    featurize, stats, fit_intercept, rows=None, penalty_weights=None, near=None
):
    """``(alpha, score)`` of :func:`choose_alpha`: leave-one-out on ``rows``
    (numpy ``(X, Y, sample_weight)``, see :func:`penalty_rows`), their
    features made by ``featurize``, walking from ``near`` when given; GCV on
    ``stats`` when ``rows`` is None."""
    if rows is None:
        return choose_alpha(stats, fit_intercept, penalty_weights=penalty_weights)
    X, Y, sample_weight = distinct_rows(*rows)
    return choose_alpha(
        stats,
        fit_intercept,
        rows=(featurize(X), Y, sample_weight),
        penalty_weights=penalty_weights,
        near=near,
    )


def penalty_for(
    alpha,
    featurize,
    stats,
    fit_intercept,
    *,
    rows=None,
    penalty_weights=None,
    near=None,
):
    """The penalty to solve ``stats`` with: ``alpha`` itself, or for "auto"
    the one :func:`auto_penalty` chooses (from ``near`` when given);
    ``penalty_weights`` as in :func:`~rmr_sklearn._solve.solve_ridge`."""
    if alpha != "auto":
        return float(alpha)
    return auto_penalty(featurize, stats, fit_intercept, rows, penalty_weights, near)[0]


def block_penalty_weights(n_components, block_penalty):
    """Per-feature penalty weights of a mapping of blocks ``n_components``
    (an int or a sequence, see :func:`~rmr_sklearn._mapping.block_sizes`)
    whose block k is penalised ``block_penalty[k]`` times the base penalty;
    None (unit weights) when ``block_penalty`` is None."""
    if block_penalty is None:
        return None
    sizes = block_sizes(n_components)
    factors = np.atleast_1d(np.asarray(block_penalty, dtype=np.float64)).ravel()
    if factors.size != len(sizes) or not np.all(np.isfinite(factors) & (factors > 0)):
        raise ValueError(
            f"block_penalty must hold one positive factor per block of "
            f"n_components={n_components!r} ({len(sizes)}); got {block_penalty!r}."
        )
    return np.repeat(factors, sizes)


def penalty_weights_of(settings):
    """The per-feature penalty weights of an RMRegressor's parameters
    ``settings`` (see :func:`block_penalty_weights`), or an error naming
    what does not fit them."""
    if settings["block_penalty"] is not None and settings["solver"] == "sgd":
        raise ValueError(
            "block_penalty weights the closed-form solution's penalty; "
            "solver='sgd' has one penalty for every feature. Use a "
            "closed-form solver (e.g. solver='auto') or block_penalty=None."
        )
    return block_penalty_weights(settings["n_components"], settings["block_penalty"])
