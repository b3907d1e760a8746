"""The MK2 and 2-DOF figures the documentation quotes are the ones the solves print.

``docs/getting-started.md`` shows the summary of ``tocopt solve --example mk2``, and
``README.md`` and ``docs/benchmarks.md`` quote the t_f and iterations of the paper's two
cases. Each is compared here with the summary of a fresh solve (the wall time, which
depends on the machine, left out), so the pages cannot drift from the program's output.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
WALL = re.compile(r"wall time: [^,]*$")


def _printed_block(page: Path, after: str) -> list[str]:
    """The lines of the first ```text block that follows the line containing ``after``."""
    text = page.read_text()
    start = text.index(after)
    block = re.search(r"```text\n(.*?)```", text[start:], re.S)
    assert block is not None, f"{page}: no output block after {after!r}"
    return block[1].rstrip("\n").splitlines()


@pytest.fixture(scope="module")
def mk2():
    return tocopt.solve(example_problem("mk2"))


@pytest.fixture(scope="module")
def two_dof():
    return tocopt.solve(example_problem("2dof"))


def test_getting_started_shows_the_mk2_summary_as_printed(mk2):
    shown = _printed_block(ROOT / "docs" / "getting-started.md", "--example mk2 --no-replay")
    assert shown[-1].startswith("written to ")
    expected = [WALL.sub("wall time: -", line) for line in mk2.summary().splitlines()]
    assert [WALL.sub("wall time: -", line) for line in shown[:-1]] == expected


def test_readme_and_benchmarks_quote_the_paper_cases_as_solved(mk2, two_dof):
    readme = (ROOT / "README.md").read_text()
    bench = (ROOT / "docs" / "benchmarks.md").read_text()
    mk2_row = f"**t_f = {mk2.t_final:.6f} s**, dt = {mk2.dt:.6f} s, {mk2.iterations} iterations"
    assert mk2_row in bench
    assert f"**t_f = {mk2.t_final:.6f} s**, {mk2.iterations} iterations" in readme
    two_dof_row = f"t_f = {two_dof.t_final:.6f} s, {two_dof.iterations} iterations"
    assert two_dof_row in bench
    assert f"t_f = {two_dof.t_final:.6f} s" in readme
