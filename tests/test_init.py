import subprocess
import sys

import pytest

import rmr_sklearn


def _imports(code):
    """The top-level packages imported by ``code`` in a new interpreter."""
    result = subprocess.run(
        [sys.executable, "-c", f"{code}\nimport sys\nprint(*sorted(sys.modules))"],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    return {name.split(".")[0] for name in result.stdout.split()}


def test_the_public_names_are_the_classes_of_their_modules():
    from rmr_sklearn import RMRegressor
    from rmr_sklearn._regressor import RMRegressor as defined

    assert RMRegressor is defined
    for name in rmr_sklearn.__all__:
        value = getattr(rmr_sklearn, name)
        assert name == "__version__" or value.__name__ == name
    assert set(rmr_sklearn.__all__) <= set(dir(rmr_sklearn))
    namespace = {}
    exec("from rmr_sklearn import *", namespace)
    assert set(rmr_sklearn.__all__) <= set(namespace)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="has no attribute 'RMRegresor'"):
        rmr_sklearn.RMRegresor  # noqa: B018
    with pytest.raises(ImportError, match="RMRegresor"):
        from rmr_sklearn import RMRegresor  # noqa: F401


def test_importing_the_package_imports_no_estimator():
    assert "sklearn" not in _imports("import rmr_sklearn")
    assert "sklearn" in _imports("from rmr_sklearn import RMRegressor")
