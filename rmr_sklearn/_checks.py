"""The scikit-learn estimator checks that an estimator is known to fail, and
why.

Since scikit-learn 1.6 expected failures are not a tag: ``check_estimator``
and ``parametrize_with_checks`` take them as ``expected_failed_checks`` (a
dict, or for the latter a function of the estimator), as scikit-learn's own
test suite does for ``BaggingRegressor`` and ``SGDRegressor``. This is that
function for rmr_sklearn's estimators; the project's conformance tests use it.
Only estimators that fit by SGD have one; for the others (BaggedRMR in both
combinations included) a plain ``check_estimator`` passes.
"""

__all__ = ["expected_failed_checks"]

_SAMPLE_WEIGHT_CHECK = "check_sample_weight_equivalence_on_dense_data"

_SGD = (
    "SGD visits a weighted row once and a repeated row several times, so the "
    "paths differ (scikit-learn's SGDRegressor has the same entry); the "
    "closed-form solvers pass it."
)


def expected_failed_checks(estimator):
    """The scikit-learn checks ``estimator`` is expected to fail, with why.

    Parameters
    ----------
    estimator : estimator object
        An rmr_sklearn estimator (any other has none).

    Returns
    -------
    checks : dict of str to str
        Check name to reason, for the ``expected_failed_checks`` argument of
        :func:`sklearn.utils.estimator_checks.check_estimator` (or, as a
        function, of ``parametrize_with_checks``).

    Examples
    --------
    >>> from sklearn.utils.estimator_checks import check_estimator
    >>> from rmr_sklearn import BaggedRMR, RMRegressor, expected_failed_checks
    >>> expected_failed_checks(BaggedRMR())
    {}
    >>> sgd = RMRegressor(solver="sgd")
    >>> sorted(expected_failed_checks(sgd))
    ['check_sample_weight_equivalence_on_dense_data']
    >>> check_estimator(  # doctest: +SKIP
    ...     sgd, expected_failed_checks=expected_failed_checks(sgd)
    ... )
    """
    from rmr_sklearn._bagging import BaggedRMR

    member = estimator.estimator if isinstance(estimator, BaggedRMR) else estimator
    if getattr(member, "solver", None) == "sgd":
        return {_SAMPLE_WEIGHT_CHECK: _SGD}
    return {}
