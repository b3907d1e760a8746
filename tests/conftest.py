"""pytest's entry to the fixtures of :mod:`fixtures` (from every test folder), the
``slow`` marker of whole solves, and the ``needs_chromium`` marker of the page-rendering
tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from fixtures import CHROMIUM, NO_CHROMIUM, missing_chromium_fails
from fixtures import (  # noqa: F401 - fixtures, registered by being imported here
    mk2,
    mk2_result,
    mk2_urdf,
    panda,
    random_chain,
    random_chain_urdf,
    ur5,
)


def pytest_collection_modifyitems(config, items):
    """Everything under tests/solve/ (whole solves, examples, CLI, browser) is ``slow``."""
    solve_dir = Path(__file__).parent / "solve"
    for item in items:
        if solve_dir in item.path.parents:
            item.add_marker(pytest.mark.slow)


def pytest_configure(config):
    config.addinivalue_line(
        "markers", "needs_chromium: renders a page in headless Chromium; without one the "
        "test is skipped, or fails under CI=true")


def pytest_runtest_setup(item):
    """A ``needs_chromium`` test without a browser: a skip, or under CI a failure, decided
    before its fixtures run (no solve is made for a test that cannot render)."""
    if CHROMIUM is None and item.get_closest_marker("needs_chromium") is not None:
        if missing_chromium_fails():
            pytest.fail(f"CI is set but there is {NO_CHROMIUM}", pytrace=False)
        pytest.skip(NO_CHROMIUM)
