"""What the automatic choices cost, in multiply-adds of a Gram update: the
models by which a scale search and a penalty choice pick the cheaper way to
the same result."""

__all__ = [
    "CHOLESKY_COST",
    "EIGH_COST",
    "SINE_COST",
    "fit_cost",
    "loo_cost",
    "walk_cost",
]

# A one-thread eigendecomposition costs about this many multiply-adds per m**3
# (eigh of 1000 x 1000: 0.35 s, where a 1000**3 product took 0.05 s, on this
# project's 2-core machines).
EIGH_COST = 10.0
# A sine, and a Cholesky factorisation per m**3.
SINE_COST = 20.0
CHOLESKY_COST = 1.0 / 3.0
# A penalty a leave-one-out walk scores: the Cholesky factorisation of the
# penalised kernel and the inverse of its factor (2/3 m**3, m rows), or with
# more rows than features that of the Gram (1/3 M**3) and a triangular solve
# of every row (n M**2); a walk from a good guess scores about three (2.7 a
# walk on friedman1's 1,000 rows: the search's and the fit's).
_WALK_SCORES = 3


def fit_cost(n_samples, n_components, pass_speedup=1.0):
    """The cost of a fit with fixed hyperparameters: the statistics' pass
    (``pass_speedup`` times faster than a direct one on its backend) and the
    solve."""
    return (
        n_samples * n_components * (n_components + SINE_COST) / pass_speedup
        + CHOLESKY_COST * n_components**3
    )


def loo_cost(n_samples, n_components):
    """The cost of leave-one-out scores
    (:func:`~rmr_sklearn._choosing.penalty.loo_scores`) on ``n_samples`` rows
    of ``n_components`` materialised features: the products and the
    eigendecomposition of the smaller side."""
    small = min(n_samples, n_components)
    return n_samples * n_components * small + EIGH_COST * small**3


def walk_cost(n_samples, n_components):
    """The cost of a leave-one-out walk from a good guess
    (:func:`~rmr_sklearn._choosing.penalty.loo_walk`) on ``n_samples`` rows
    of ``n_components`` features: the rows' kernel (or the features' Gram,
    with more rows than features) and a factorisation per penalty scored."""
    n, m = n_samples, n_components
    if n <= m:
        return n * n * m + _WALK_SCORES * (2.0 / 3.0) * n**3
    return n * m * m + _WALK_SCORES * (CHOLESKY_COST * m**3 + n * m * m)
