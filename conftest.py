"""Marks for tests that cannot carry a decorator: the doctests."""

import pytest

# Doctests that fit for minutes on 2 cores; ``pytest -m "not slow"`` skips them.
_SLOW_DOCTESTS = {"rmr_sklearn._tiled.TiledRMR"}


def pytest_collection_modifyitems(items):
    for item in items:
        if isinstance(item, pytest.DoctestItem) and item.name in _SLOW_DOCTESTS:
            item.add_marker(pytest.mark.slow)
