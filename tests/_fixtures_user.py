"""Shared pieces of the user-side tests (results, plots, replay, command line, examples).

``mk2_solution()`` solves the paper's MK2 case once per test process (cached), so every
module that needs a solved result reuses the same one instead of solving again.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tocopt.examples import robot_file

REPO = Path(__file__).resolve().parents[1]
MK2_URDF = robot_file("mk2")
MK2_QF = np.radians([90.0, -90.0, 90.0, 0.0, 0.0])


@functools.lru_cache(maxsize=None)
def mk2_solution():
    """The MK2 case of the paper (N = 20, dt in [0.005, 0.25] s), solved with defaults."""
    import tocopt

    robot = tocopt.Robot.from_urdf(MK2_URDF)
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), MK2_QF, N=20, dt_bounds=(0.005, 0.25))
    return tocopt.solve(problem)


@pytest.fixture(scope="session")
def mk2_result():
    """The solved MK2 case (shared; ``mk2`` in conftest.py is the robot)."""
    return mk2_solution()


def tocopt_command() -> list[str]:
    """How to run the ``tocopt`` console script (the installed one, else the module)."""
    exe = shutil.which("tocopt")
    return [exe] if exe else [sys.executable, "-m", "tocopt.cli"]


def run(args, cwd=None, timeout=300, **kwargs) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env, **kwargs)


def temp_files(folder: Path) -> list[str]:
    """Leftovers of atomic writes (``.NAME.XXXX.tmp``)."""
    return sorted(p.name for p in Path(folder).iterdir() if p.name.endswith(".tmp") or p.name.startswith("."))


def resimulated_error(solution) -> tuple[float, float]:
    """Independent check of a result: re-integrate its controls with DOP853 and measure
    the distance of the final state to the goal (position [rad], velocity [rad/s])."""
    X, _, _ = solution.problem.resimulate(solution.controls, solution.dt)
    m = solution.controls.shape[1]
    r = X[-1] - np.asarray(solution.problem.xf)
    return float(np.max(np.abs(r[:m]))), float(np.max(np.abs(r[m:])))
