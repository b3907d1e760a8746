"""The example scripts run headless, as a user runs them, and write a usable result."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import tocopt
from fixtures import ROOT, TWO_LINK_URDF, resimulated_error, run, temp_files

EXPECTED = ["controls.png", "positions.png", "replay.html", "result.csv", "result.json", "velocities.png"]


@pytest.mark.parametrize("script, converges", [
    ("mk2_paper.py", True),
    ("two_link.py", True),
    ("ur5_move.py", False),   # capped at 150 iterations to stay short; checked below
    ("panda_move.py", False),
])
def test_example(script, converges, tmp_path):
    out = tmp_path / Path(script).stem
    proc = run([sys.executable, str(ROOT / "examples" / script), str(out)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    if script == "two_link.py" and not TWO_LINK_URDF.is_file():
        assert "skipped" in proc.stdout
        return
    assert "status: " in proc.stdout and f"written to {out}" in proc.stdout
    assert sorted(p.name for p in out.iterdir()) == EXPECTED
    assert temp_files(out) == []
    sol = tocopt.load(out / "result.json")
    if converges:
        assert sol.status is tocopt.Status.CONVERGED
    # whatever the status, the written controls reach the goal (independent DOP853 check)
    pos, vel = resimulated_error(sol)
    assert pos < 1e-3 and vel < 1e-2
    assert 0 < sol.t_final <= sol.problem.N * sol.problem.dt_bounds[1]
