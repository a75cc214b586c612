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

# Every entry needs a reason; the aim is none.
EXPECTED_FAILED_CHECKS = {
    repr(BaggedRMR(random_state=0)): {
        "check_sample_weight_equivalence_on_dense_data": (
            "Averaging members fitted on random subsets: repeating a row instead "
            "of weighting it changes the number of rows, hence the split and the "
            "members (scikit-learn's BaggingRegressor has the same entry); "
            "combine='pooled' does not depend on the split and passes it."
        ),
    },
    repr(RMRegressor(solver="sgd", random_state=0)): {
        "check_sample_weight_equivalence_on_dense_data": (
            "SGD visits a weighted row once and a repeated row several times, "
            "so the paths differ (scikit-learn's SGDRegressor has the same entry); "
            "the closed-form solvers pass it."
        ),
    },
}


def _expected_failed_checks(estimator):
    return EXPECTED_FAILED_CHECKS.get(repr(estimator), {})


@parametrize_with_checks(ESTIMATORS, expected_failed_checks=_expected_failed_checks)
def test_sklearn_compatible_estimator(estimator, check):
    check(estimator)


# Checks that parametrize_with_checks does not run (scikit-learn runs them from
# its own test suite instead).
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
