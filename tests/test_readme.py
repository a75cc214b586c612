"""The README speaks to a user: no paths only developers have, a fast test
subset that exists."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _user_part():
    readme = ROOT / "README.md"
    if not readme.exists():
        pytest.skip("no README beside the tests (an installed package)")
    return readme.read_text().split("## Development")[0]


def test_the_readme_points_to_nothing_a_user_does_not_have():
    text = _user_part()
    for dev_only in (".ci/run", "../shared", "DESIGN.md"):
        assert dev_only not in text, dev_only


def test_the_fast_subset_it_names_is_a_registered_marker(pytestconfig):
    assert 'pytest -m "not slow"' in _user_part()
    markers = pytestconfig.getini("markers")
    assert any(marker.startswith("slow:") for marker in markers)
