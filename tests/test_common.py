"""scikit-learn conformance checks for every public estimator."""

import pytest
from sklearn.utils.estimator_checks import (
    check_dataframe_column_names_consistency,
    check_get_feature_names_out_error,
    check_global_output_transform_pandas,
    check_param_validation,
    check_set_output_transform,
    check_set_output_transform_pandas,
    check_transformer_get_feature_names_out,
    check_transformer_get_feature_names_out_pandas,
    parametrize_with_checks,
)

from rmr_sklearn import (
    BaggedRMR,
    RandomMappingFeatures,
    RMRegressor,
    RMRegressorCV,
    TiledRMR,
    expected_failed_checks,
)

ESTIMATORS = [
    RandomMappingFeatures(random_state=0),
    RMRegressor(random_state=0),
    RMRegressor(solver="sgd", random_state=0),
    BaggedRMR(random_state=0),
    BaggedRMR(combine="pooled", random_state=0),
    RMRegressorCV(random_state=0),
    RMRegressorCV(
        n_components=[20, 200],
        alphas=[1e-3, 1.0],
        weight_scales=[0.3, 8.0],
        random_state=0,
    ),
    TiledRMR(random_state=0),
]

# The estimators declare their expected failures (each with a reason; the aim
# is none) in one place, which users pass to check_estimator too. Only SGD
# declares one.


def test_only_sgd_declares_expected_failures():
    declaring = [
        repr(estimator) for estimator in ESTIMATORS if expected_failed_checks(estimator)
    ]
    assert declaring == [repr(RMRegressor(solver="sgd", random_state=0))]
    sgd_members = BaggedRMR(RMRegressor(solver="sgd"))
    assert set(expected_failed_checks(sgd_members)) == {
        "check_sample_weight_equivalence_on_dense_data"
    }


@pytest.mark.slow
@parametrize_with_checks(ESTIMATORS, expected_failed_checks=expected_failed_checks)
def test_sklearn_compatible_estimator(estimator, check):
    check(estimator)


# Checks that parametrize_with_checks does not run (scikit-learn runs them from
# its own test suite instead).
@pytest.mark.slow
@pytest.mark.parametrize("estimator", ESTIMATORS, ids=repr)
@pytest.mark.parametrize(
    "check", [check_param_validation, check_dataframe_column_names_consistency]
)
def test_api_checks_not_in_parametrize_with_checks(estimator, check):
    check(type(estimator).__name__, estimator)


@pytest.mark.parametrize(
    "check",
    [
        check_set_output_transform,
        check_set_output_transform_pandas,
        check_global_output_transform_pandas,
        check_transformer_get_feature_names_out,
        check_transformer_get_feature_names_out_pandas,
        check_get_feature_names_out_error,
    ],
)
def test_transformer_output_checks(check):
    check(
        "RandomMappingFeatures", RandomMappingFeatures(n_components=5, random_state=0)
    )


@pytest.mark.parametrize("estimator", ESTIMATORS, ids=repr)
def test_declared_failures_are_checks_that_run_and_fail(estimator):
    from sklearn.utils.estimator_checks import estimator_checks_generator

    declared = expected_failed_checks(estimator)
    names = {
        getattr(check, "func", check).__name__
        for _, check in estimator_checks_generator(estimator, mark=None)
    }
    assert set(declared) <= names
    for _, check in estimator_checks_generator(estimator, mark=None):
        if getattr(check, "func", check).__name__ in declared:
            with pytest.raises(AssertionError):  # still needed
                check(estimator)
