"""What the automatic choices cost, in multiply-adds of a Gram update: the
models by which a scale search and a penalty choice pick the cheaper way to
the same result."""

__all__ = ["EIGH_COST", "loo_cost"]

# A one-thread eigendecomposition costs about this many multiply-adds per m**3
# (eigh of 1000 x 1000: 0.35 s, where a 1000**3 product took 0.05 s, on this
# project's 2-core machines).
EIGH_COST = 10.0


def loo_cost(n_samples, n_components):
    """The cost of leave-one-out scores
    (:func:`~rmr_sklearn._choosing.penalty.loo_scores`) on ``n_samples`` rows
    of ``n_components`` materialised features: the products and the
    eigendecomposition of the smaller side."""
    small = min(n_samples, n_components)
    return n_samples * n_components * small + EIGH_COST * small**3
