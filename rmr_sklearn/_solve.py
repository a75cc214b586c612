"""Ridge solves from sufficient statistics.

The intercept is not penalised: it is removed by centring the statistics
(``G - sum_s sum_sᵀ / sum_w`` and so on), in float64, and recovered after the
solve. Solvers:

- ``"cholesky"``: Cholesky factor of ``G + alpha I``; when the system is not
  numerically positive definite it warns and falls back to ``"pinv"``.
- ``"svd"``: eigendecomposition of the (symmetric) Gram, which is the SVD of
  the feature matrix: ``coef = V diag(1 / (λ + alpha)) Vᵀ c``.
- ``"pinv"``: minimum-norm least squares, ``(G + alpha I)⁺ c`` with the
  numerically null directions of G given zero weight; with ``alpha=0`` this
  is the paper's ``β = S⁺ y``.
- ``"auto"``: ``"cholesky"``.
"""

import warnings

import numpy as np
from scipy import linalg
from scipy.linalg import blas, lapack

__all__ = [
    "CLOSED_FORM_SOLVERS",
    "RidgePosterior",
    "weighted_system",
    "centered_system",
    "eigh_ridge",
    "residual_sum_of_squares",
    "ridge_path",
    "solve_ridge",
]

CLOSED_FORM_SOLVERS = ("auto", "cholesky", "svd", "pinv")


def centered_system(stats, fit_intercept):
    """The normal equations ``G beta = c`` in which the intercept is removed.

    The statistics are sums of features and targets relative to references
    (``s_offset``, ``y_offset``); centring removes the references with the
    means, and without an intercept they are added back in.

    Returns
    -------
    gram : ndarray of shape (M, M)
    cross : ndarray of shape (M, T)
    intercept_of : callable
        Maps the coefficients (M, T) to the intercepts (T,).
    """
    s_offset, y_offset = stats.s_offset, stats.y_offset
    if fit_intercept:
        mean_s = stats.sum_s / stats.sum_w
        gram = stats.gram - np.outer(stats.sum_s, mean_s)
        cross = stats.cross - np.outer(stats.sum_s, stats.sum_y / stats.sum_w)

        def intercept_of(coef):
            return (
                y_offset
                + (stats.sum_y - stats.sum_s @ coef) / stats.sum_w
                - s_offset @ coef
            )

    else:
        shift = np.outer(stats.sum_s, s_offset)
        gram = stats.gram + shift + shift.T + stats.sum_w * np.outer(s_offset, s_offset)
        cross = (
            stats.cross
            + np.outer(stats.sum_s, y_offset)
            + np.outer(s_offset, stats.sum_y)
            + stats.sum_w * np.outer(s_offset, y_offset)
        )

        def intercept_of(coef):
            return np.zeros(coef.shape[1])

    return gram, cross, intercept_of


def weighted_system(stats, fit_intercept, penalty_weights=None):
    """The centred system with per-feature penalty weights folded in.

    A penalty ``alpha * w_j`` on coefficient j (w all ones when None) is the
    scalar penalty ``alpha`` on the rescaled problem: with ``r = sqrt(w)``,
    ``(G + alpha diag(w)) beta = c`` is ``(G / r rᵀ + alpha I) gamma = c / r``
    and ``beta = gamma / r``. So every solver, path and criterion handles
    per-block penalties (multi-scale mappings) through one scalar alpha.

    Returns
    -------
    gram, cross : ndarray
        The rescaled centred system.
    root : ndarray of shape (M,) or None
        ``sqrt(w)`` (None for unit weights): divide the solution by it.
    intercept_of : callable
        As :func:`centered_system`'s, of the unscaled coefficients.
    """
    gram, cross, intercept_of = centered_system(stats, fit_intercept)
    if penalty_weights is None:
        return gram, cross, None, intercept_of
    root = np.sqrt(np.asarray(penalty_weights, dtype=np.float64))
    return gram / np.outer(root, root), cross / root[:, None], root, intercept_of


def _null_space_cutoff(eigenvalues):
    """Eigenvalues of a Gram below this are rounding noise (about M·eps·λmax)."""
    top = max(float(eigenvalues[-1]), 0.0)
    return eigenvalues.shape[0] * np.finfo(np.float64).eps * top


def eigh_ridge(eigenvalues, eigenvectors, cross, alpha, *, minimum_norm):
    """Ridge coefficients from the eigendecomposition of the centred Gram.

    Parameters
    ----------
    eigenvalues : ndarray of shape (M,)
        Ascending, as returned by ``scipy.linalg.eigh``.
    eigenvectors : ndarray of shape (M, M)
    cross : ndarray of shape (M, T)
    alpha : float
        Ridge penalty.
    minimum_norm : bool
        True gives the numerically null directions zero weight whatever alpha
        (``"pinv"``); False divides by ``λ + alpha`` wherever that is not
        numerically zero (``"svd"``).

    Returns
    -------
    coef : ndarray of shape (M, T)
    """
    cutoff = _null_space_cutoff(eigenvalues)
    lam = np.clip(eigenvalues, 0.0, None)
    kept = lam > cutoff if minimum_norm else lam + alpha > cutoff
    factors = np.zeros_like(lam)
    factors[kept] = 1.0 / (lam[kept] + alpha)
    return eigenvectors @ (factors[:, None] * (eigenvectors.T @ cross))


def _cholesky_solve(gram, cross, alpha):
    """Solve ``(G + alpha I) beta = c``; None when the system is numerically
    singular (the factorisation fails, or its pivots span more than 1/eps)."""
    system = gram + alpha * np.eye(gram.shape[0])
    # numpy's factorisation: it releases the GIL (tiles solve on threads at
    # once) and runs in the BLAS that summed the statistics (see _stats): on
    # two threads, after the pass, scipy's took 102 ms at M = 2000, numpy's
    # 51 (on one thread 62 and 76).
    try:
        lower = np.linalg.cholesky(system)
    except linalg.LinAlgError:
        return None
    pivots = np.diag(lower) ** 2
    if pivots.min() <= _null_space_cutoff(np.sort(pivots)):
        return None
    return linalg.cho_solve((lower, True), cross, check_finite=False)


def solve_ridge(
    stats, alpha, *, solver="auto", fit_intercept=True, penalty_weights=None
):
    """Solve the ridge problem whose statistics are ``stats``.

    Parameters
    ----------
    stats : SufficientStats
        Sums over the training rows.
    alpha : float
        Non-negative penalty on the coefficients (not on the intercept).
    solver : {"auto", "cholesky", "svd", "pinv"}, default="auto"
        See the module docstring.
    fit_intercept : bool, default=True
        Fit an unpenalised intercept.
    penalty_weights : ndarray of shape (M,), default=None
        Positive weights: coefficient j is penalised by ``alpha * w_j``
        (see :func:`weighted_system`).

    Returns
    -------
    coef : ndarray of shape (M, T)
    intercept : ndarray of shape (T,)
    """
    gram, cross, root, intercept_of = weighted_system(
        stats, fit_intercept, penalty_weights
    )
    coef = None
    if solver in ("auto", "cholesky"):
        coef = _cholesky_solve(gram, cross, alpha)
        if coef is None:
            warnings.warn(
                f"The ridge system with alpha={alpha} is singular or not positive "
                "definite to working precision; falling back to the minimum-norm "
                "solution (solver='pinv'). Increase alpha to avoid this.",
                linalg.LinAlgWarning,
                stacklevel=3,
            )
            solver = "pinv"
    if coef is None:
        eigenvalues, eigenvectors = linalg.eigh(gram, check_finite=False)
        coef = eigh_ridge(
            eigenvalues, eigenvectors, cross, alpha, minimum_norm=solver == "pinv"
        )
    if root is not None:
        coef = coef / root[:, None]
    return coef, intercept_of(coef)


def _nested_cholesky_solves(gram, cross, alpha, ms):
    """``{m: coef}`` of the systems of the leading ``m`` features of ``gram``
    with penalty ``alpha``, for every m of ``ms`` (ascending), from one
    Cholesky factor of the largest (a leading block of a factor is the
    factor of the leading block); None for an m whose system is singular or
    not positive definite."""
    coefs = {}
    remaining = list(ms)
    while remaining:
        size = remaining[-1]
        system = gram[:size, :size].copy()
        system.flat[:: size + 1] += alpha
        # Upper factor U (system = UᵀU) of the symmetric system, passed in
        # Fortran order without a copy. info > 0 is the order of the first
        # leading minor that is not positive definite.
        factor, info = linalg.lapack.dpotrf(system.T, lower=0, clean=1, overwrite_a=1)
        if info > 0:
            # Leading minors of order >= info are not positive definite;
            # refactor the largest smaller block for the other m.
            failed = [m for m in remaining if m >= info]
            coefs.update(dict.fromkeys(failed))
            remaining = [m for m in remaining if m < info]
            continue
        # Forward substitution is nested too: z[:m] solves U[:m,:m]ᵀ z = c[:m].
        z = linalg.solve_triangular(
            factor, cross[:size], trans="T", lower=False, check_finite=False
        )
        pivots = np.diag(factor) ** 2
        for m in remaining:
            # The test of _cholesky_solve, on the m-feature factor.
            leading = pivots[:m]
            if leading.min() <= _null_space_cutoff(np.sort(leading)):
                coefs[m] = None
                continue
            coefs[m] = linalg.solve_triangular(
                factor[:m, :m], z[:m], lower=False, check_finite=False
            )
        remaining = []
    return coefs


def ridge_path(
    stats,
    alphas,
    n_components,
    *,
    fit_intercept=True,
    singular=None,
    penalty_weights=None,
):
    """Ridge solutions for every ``(m, alpha)``, m-feature sub-problems sharing
    one Cholesky factor per alpha.

    With nested mappings the m-feature problem is the leading m x m block of
    the M-feature one, and the Cholesky factor of a leading block is the
    leading block of the Cholesky factor. So one factorisation of
    ``G + alpha I`` at the largest m, one forward substitution (also nested)
    and one back substitution per m give every m-feature model: about one
    M x M solve per alpha for the whole M path.

    The results are those of ``solve_ridge(stats.leading(m), alpha)`` (solver
    ``"cholesky"``) up to rounding, the numerically singular systems included:
    those fall back to the minimum-norm solution, with one ``LinAlgWarning``
    for all of them (or none, when the caller collects them in ``singular``).

    Parameters
    ----------
    stats : SufficientStats
        Sums over the training rows, at least ``max(n_components)`` features.
    alphas : sequence of float
        Non-negative ridge penalties.
    n_components : sequence of int
        Feature counts m, each at most ``stats.n_components``.
    fit_intercept : bool, default=True
        Fit an unpenalised intercept.
    singular : list, default=None
        If given, the ``(m, alpha)`` of the singular systems are appended to
        it instead of being warned about.
    penalty_weights : ndarray of shape (M,), default=None
        Per-feature weights of the penalty, as in :func:`solve_ridge`.

    Yields
    ------
    m : int
        Feature count, ascending within each alpha.
    alpha : float
        Penalty, in the order given.
    coef : ndarray of shape (m, T)
    intercept : ndarray of shape (T,)
    """
    ms = sorted(set(int(m) for m in n_components))
    weights = None if penalty_weights is None else penalty_weights[: ms[-1]]
    gram, cross, root, _ = weighted_system(
        stats.leading(ms[-1]), fit_intercept, weights
    )
    intercept_of = {m: centered_system(stats.leading(m), fit_intercept)[2] for m in ms}
    eigen = {}
    warn = singular is None
    singular = [] if warn else singular
    for alpha in alphas:
        coefs = _nested_cholesky_solves(gram, cross, alpha, ms)
        for m in ms:
            coef = coefs[m]
            if coef is None:
                # As solve_ridge: minimum-norm solution; one eigendecomposition
                # per m serves every alpha that needs it.
                singular.append((m, alpha))
                if m not in eigen:
                    eigen[m] = linalg.eigh(gram[:m, :m], check_finite=False)
                coef = eigh_ridge(*eigen[m], cross[:m], alpha, minimum_norm=True)
            if root is not None:
                coef = coef / root[:m, None]
            yield m, alpha, coef, intercept_of[m](coef)
    if warn and singular:
        warnings.warn(
            f"{len(singular)} of the {len(ms) * len(alphas)} ridge systems "
            "(n_components, alpha) are singular or not positive definite to working "
            f"precision, e.g. {singular[0]}; they use the minimum-norm solution "
            "(solver='pinv'). Increase the smallest alpha to avoid this.",
            linalg.LinAlgWarning,
            stacklevel=2,
        )


def residual_sum_of_squares(stats, coef, intercept):
    """Weighted squared error of linear models on the rows summed in ``stats``.

    For ``y ≈ sᵀ coef + intercept`` on the first ``m = coef.shape[0]``
    features, with ``s' = s - s_offset`` and
    ``d = intercept + s_offsetᵀ coef - y_offset``::

        SSE = yy - 2 coefᵀc + coefᵀ G coef - 2 d sum_y + 2 d sum_sᵀcoef + d² sum_w

    Many models are scored at once with one matrix product.

    Parameters
    ----------
    stats : SufficientStats
        Sums over the rows to score, at least m features.
    coef : ndarray of shape (m, T) or (m, n_models, T)
        Coefficients; several models (zero-padded to the same m) may be stacked
        along the middle axis.
    intercept : ndarray of shape (T,) or (n_models, T)

    Returns
    -------
    sse : ndarray of shape (T,) or (n_models, T)
        Per-target sum of weighted squared residuals (clipped at 0 against
        rounding).
    """
    m = coef.shape[0]
    offset = (
        np.asarray(intercept, dtype=np.float64)
        + np.einsum("i...t,i->...t", coef, stats.s_offset[:m])
        - stats.y_offset
    )
    flat = coef.reshape(m, -1)
    quadratic = np.einsum("ij,ij->j", flat, stats.gram[:m, :m] @ flat)
    sse = (
        stats.yy
        - 2.0 * np.einsum("i...t,it->...t", coef, stats.cross[:m])
        + quadratic.reshape(coef.shape[1:])
        - 2.0 * offset * stats.sum_y
        + 2.0 * offset * np.einsum("i...t,i->...t", coef, stats.sum_s[:m])
        + offset**2 * stats.sum_w
    )
    return np.maximum(sse, 0.0)


def _penalty_diagonal(alpha, penalty_weights, n_components):
    """The penalty of each coefficient, ``alpha * w`` (w ones when None)."""
    weights = 1.0 if penalty_weights is None else penalty_weights
    penalty = alpha * np.asarray(weights, dtype=np.float64)
    return np.broadcast_to(penalty, (n_components,))


class RidgePosterior:
    """The Bayesian reading of a ridge model solved from ``stats``.

    With a Gaussian prior on the coefficients whose precision is the penalty
    over the noise variance (as :class:`~sklearn.linear_model.BayesianRidge`
    has it), the coefficients' posterior covariance is ``σ² (G + alpha I)⁻¹``
    (G the centred Gram), the intercept's variance ``σ² / sum_w``, and a new
    observation adds σ². σ² is estimated from the residuals, with the model's
    effective degrees of freedom ``trace(G (G + alpha I)⁻¹)`` (plus one for
    the intercept) taken off the total weight.

    Parameters
    ----------
    stats : SufficientStats
    coef : ndarray of shape (M, T)
    intercept : ndarray of shape (T,)
    alpha : float
    fit_intercept : bool
    penalty_weights : ndarray of shape (M,), default=None
        Per-feature weights of the penalty, as in :func:`solve_ridge`.
    """

    def __init__(
        self, stats, coef, intercept, alpha, fit_intercept, penalty_weights=None
    ):
        gram, _, _ = centered_system(stats, fit_intercept)
        penalty = _penalty_diagonal(alpha, penalty_weights, gram.shape[0])
        self._whiten(gram, penalty)
        self._finish(stats, coef, intercept, penalty, fit_intercept)

    @classmethod
    def solved(cls, stats, alpha, fit_intercept, penalty_weights=None):
        """The ridge solution of ``stats`` and its posterior, from one
        factorisation: ``coef = W Wᵀ c`` with W the posterior's whitening,
        which is :func:`solve_ridge`'s solution (the minimum-norm one for a
        singular system, as its fallback gives).

        Returns
        -------
        coef : ndarray of shape (M, T)
        intercept : ndarray of shape (T,)
        posterior : RidgePosterior
        """
        gram, cross, intercept_of = centered_system(stats, fit_intercept)
        penalty = _penalty_diagonal(alpha, penalty_weights, gram.shape[0])
        posterior = cls.__new__(cls)
        whitening = posterior._whiten(gram, penalty)
        coef = whitening @ (whitening.T @ cross)
        intercept = intercept_of(coef)
        posterior._finish(stats, coef, intercept, penalty, fit_intercept)
        return coef, intercept, posterior

    def _whiten(self, gram, penalty):
        """Set and return a whitening W of the precision G + P,
        ``|sᵀ W|² = sᵀ (G + P)⁻¹ s``: the inverse Cholesky factor, or for a
        singular system (alpha = 0) the pseudo-inverse's, the null
        directions given none as in the solve."""
        system = gram + np.diag(penalty)
        try:
            factor = linalg.cholesky(system, lower=True, check_finite=False)
            # The triangular inverse: a third of a triangular solve of I.
            inverse, info = lapack.dtrtri(factor, lower=1)
            if info != 0:
                raise linalg.LinAlgError("singular factor")
            self._whitening = np.tril(inverse).T
            self._triangular = True
        except linalg.LinAlgError:
            eigenvalues, eigenvectors = linalg.eigh(system, check_finite=False)
            kept = eigenvalues > _null_space_cutoff(eigenvalues)
            self._whitening = eigenvectors[:, kept] / np.sqrt(eigenvalues[kept])
            self._triangular = False
        return self._whitening

    def _finish(self, stats, coef, intercept, penalty, fit_intercept):
        """The degrees of freedom, the noise variance and the intercept's
        share, once the whitening is set."""
        # trace(G (G + P)⁻¹) = rank - trace(P (G + P)⁻¹), P the penalty's
        # diagonal; (G + P)⁻¹'s diagonal is the whitening's squared rows, and
        # the rank its number of columns.
        rank = self._whitening.shape[1]
        inverse_diagonal = np.sum(self._whitening**2, axis=1)
        dof = rank - float(np.sum(penalty * inverse_diagonal)) + fit_intercept
        sse = residual_sum_of_squares(stats, coef, intercept)
        self.noise_variance = sse / max(stats.sum_w - dof, 1.0)
        self._fit_intercept = fit_intercept
        self._mean_features = (
            stats.s_offset + stats.sum_s / stats.sum_w if fit_intercept else None
        )
        self._intercept_variance = 1.0 / stats.sum_w if fit_intercept else 0.0

    def variance(self, S):
        """Predictive variance of new observations with features S (n, M),
        shape (n, T)."""
        S = np.asarray(S, dtype=np.float64)
        if self._fit_intercept:
            S = S - self._mean_features
        if self._triangular:
            # (Wᵀ Sᵀ)ᵀ, W upper triangular: half a dense product's work.
            whitened = blas.dtrmm(1.0, self._whitening, S.T, trans_a=1).T
        else:
            whitened = S @ self._whitening
        leverage = np.einsum("ij,ij->i", whitened, whitened)
        return (1.0 + leverage + self._intercept_variance)[:, None] * (
            self.noise_variance
        )
