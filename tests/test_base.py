"""Tests of the shared base: validation, the stats entry point, fitted state."""

import numpy as np
import pytest

from rmr_sklearn import RMRegressor
from rmr_sklearn._base import validate_chunk


def _error(func):
    with pytest.raises(ValueError) as info:
        func()
    return str(info.value)


@pytest.mark.parametrize("where", ["X", "y", "sample_weight"])
def test_a_chunk_gets_the_numpy_errors(where):
    rng = np.random.RandomState(0)
    X, y, weights = rng.normal(size=(20, 2)), rng.normal(size=20), np.ones(20)
    {"X": X[:, 0], "y": y, "sample_weight": weights}[where][4] = np.nan
    expected = _error(lambda: RMRegressor().fit(X, y, sample_weight=weights))
    assert _error(lambda: validate_chunk("RMRegressor", X, y, weights)) == expected


def test_a_chunk_may_have_no_rows_or_no_weight():
    X, Y, weights = validate_chunk("RMRegressor", np.ones((0, 2)), np.ones(0), None)
    assert X.shape == (0, 2) and Y.shape == (0, 1) and weights.shape == (0,)
    _, _, weights = validate_chunk("RMRegressor", np.ones((3, 2)), np.ones(3), 0.0)
    assert not weights.any()
