"""pytest's entry to the fixtures of :mod:`fixtures` (from every test folder), and the
``slow`` marker of whole solves."""

from __future__ import annotations

from pathlib import Path

import pytest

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
