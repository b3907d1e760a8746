"""The test suite's fixtures and shared helpers, in one module (``conftest.py`` imports
it, so pytest finds the fixtures from every folder; tests import the helpers from here).

Fixtures
--------
mk2_urdf : pathlib.Path
    ``robots/mk2.urdf`` (shipped in the package), the Eshed MK2 model of the paper.
mk2 : tocopt.Robot
    The MK2 loaded from that URDF (limits and friction from its tags). Session-scoped.
ur5 : tocopt.Robot
    The UR5 of ``example-robot-data`` (6 joints, no friction in its URDF). Session-scoped.
panda : tocopt.Robot
    The 7-DoF Franka Panda of ``example-robot-data`` with its two prismatic finger joints
    locked. Session-scoped.
random_chain_urdf : callable
    Factory writing a random serial-chain URDF into ``tmp_path`` and returning its path;
    see :func:`write_random_chain_urdf` for the parameters.
random_chain : tocopt.Robot
    A 4-joint random chain (seed 0) from that factory, with friction 0.2 N m s/rad.
mk2_result : tocopt.Solution
    The paper's MK2 case solved with the default settings, once per test process
    (:func:`mk2_solution`).

Helpers
-------
ROOT, MK2_URDF, TWO_LINK_URDF, MK2_QF; ``write_random_chain_urdf``; ``tocopt_command()`` and ``run()``
for the command line and the examples as subprocesses; ``temp_files(folder)`` (leftovers
of atomic writes); ``resimulated_error(solution)``.

Robots are immutable, so the session-scoped ones can be shared by every test; each test
that needs Pinocchio scratch memory creates its own ``Data``.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import robot_file

ROOT = Path(__file__).resolve().parents[1]
MK2_URDF = robot_file("mk2")  # shipped inside the package
TWO_LINK_URDF = robot_file("two_link")
MK2_QF = np.radians([90.0, -90.0, 90.0, 0.0, 0.0])

_AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


def edited_two_link_urdf(tmp_path: Path, old: str, new: str) -> Path:
    """The shipped two-link URDF with the first ``old`` replaced by ``new``, written to
    ``tmp_path / "arm.urdf"`` (the edit must find its text)."""
    text = TWO_LINK_URDF.read_text()
    assert text.count(old) >= 1, old
    path = tmp_path / "arm.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


def second_differences(phi, p: np.ndarray, idx: Sequence[int], steps: Sequence[float]) -> np.ndarray:
    """Central second differences of a scalar phi at p over the variables idx, with the
    step steps[a] for idx[a]: the (len(idx), len(idx)) Hessian estimate, O(h^2)."""
    H = np.empty((len(idx), len(idx)))
    for a, i in enumerate(idx):
        for b, j in enumerate(idx):
            ei, ej = np.zeros_like(p), np.zeros_like(p)
            ei[i], ej[j] = steps[a], steps[b]
            H[a, b] = (phi(p + ei + ej) - phi(p + ei - ej) - phi(p - ei + ej)
                       + phi(p - ei - ej)) / (4 * steps[a] * steps[b])
    return H


def random_box_inertia(rng: np.random.Generator, mass: float) -> tuple[float, float, float]:
    """Principal moments of a solid box of random size: they satisfy the triangle
    inequality (Ixx + Iyy >= Izz, ...) by construction, so every draw is physical."""
    a, b, c = rng.uniform(0.02, 0.3, size=3)
    return (
        mass * (b * b + c * c) / 12.0,
        mass * (a * a + c * c) / 12.0,
        mass * (a * a + b * b) / 12.0,
    )


def write_random_chain_urdf(
    path: Path,
    n_joints: int = 4,
    seed: int = 0,
    *,
    effort: float | Sequence[float] = 10.0,
    damping: float | Sequence[float] = 0.2,
    axes: Sequence[str] | None = None,
    name: str = "random_chain",
) -> Path:
    """Write a random fixed-base serial chain of revolute joints as a URDF.

    Parameters
    ----------
    path : Path
        The file to write.
    n_joints : int
        Number of revolute joints (one link each).
    seed : int
        Seed of the random draws (link lengths, joint origins and orientations, masses,
        centres of mass, inertias and their orientation, axes).
    effort, damping : float or sequence of float
        ``<limit effort>`` [N m] and ``<dynamics damping>`` [N m s/rad], per joint or one
        for all.
    axes : sequence of {'x', 'y', 'z'}, optional
        Joint axes; random among x/y/z if not given.
    name : str
        The robot's name.

    Returns
    -------
    Path
        ``path``.
    """
    rng = np.random.default_rng(seed)
    efforts = np.broadcast_to(np.asarray(effort, dtype=float), (n_joints,))
    dampings = np.broadcast_to(np.asarray(damping, dtype=float), (n_joints,))
    if axes is None:
        axes = [str(a) for a in rng.choice(list(_AXES), size=n_joints)]
    lines = ['<?xml version="1.0"?>', f'<robot name="{name}">', '  <link name="base"/>']
    parent = "base"
    previous_length = 0.0
    for i in range(n_joints):
        link = f"link{i + 1}"
        length = rng.uniform(0.1, 0.4)
        # The joint origin sits at the end of the previous link, turned at random.
        offset = rng.uniform(-0.05, 0.05, size=3)
        offset[0] += previous_length
        rpy = rng.uniform(-np.pi, np.pi, size=3)
        mass = rng.uniform(0.2, 2.0)
        com = np.array([length / 2, 0.0, 0.0]) + rng.uniform(-0.03, 0.03, size=3)
        ixx, iyy, izz = random_box_inertia(rng, mass)
        inertia_rpy = rng.uniform(-np.pi, np.pi, size=3)  # principal axes turned at random
        lines += [
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link}"/>',
            f'    <origin xyz="{offset[0]:.17g} {offset[1]:.17g} {offset[2]:.17g}" '
            f'rpy="{rpy[0]:.17g} {rpy[1]:.17g} {rpy[2]:.17g}"/>',
            f'    <axis xyz="{_AXES[axes[i]]}"/>',
            f'    <limit effort="{efforts[i]:.17g}" lower="-3.14159265" upper="3.14159265" '
            'velocity="100"/>',
            f'    <dynamics damping="{dampings[i]:.17g}" friction="0"/>',
            "  </joint>",
            f'  <link name="{link}">',
            "    <inertial>",
            f'      <origin xyz="{com[0]:.17g} {com[1]:.17g} {com[2]:.17g}" '
            f'rpy="{inertia_rpy[0]:.17g} {inertia_rpy[1]:.17g} {inertia_rpy[2]:.17g}"/>',
            f'      <mass value="{mass:.17g}"/>',
            f'      <inertia ixx="{ixx:.17g}" ixy="0" ixz="0" iyy="{iyy:.17g}" iyz="0" '
            f'izz="{izz:.17g}"/>',
            "    </inertial>",
            "  </link>",
        ]
        parent = link
        previous_length = length
    lines.append("</robot>")
    path = Path(path)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="session")
def mk2_urdf() -> Path:
    """Path of ``robots/mk2.urdf``."""
    return MK2_URDF


@pytest.fixture(scope="session")
def mk2() -> tocopt.Robot:
    """The MK2 robot, limits 15/10/5/5/5 N m and friction 0.5 N m s/rad from its URDF."""
    return tocopt.Robot.from_urdf(MK2_URDF)


@pytest.fixture(scope="session")
def ur5() -> tocopt.Robot:
    """The UR5 of example-robot-data (friction 0, as its URDF has no damping)."""
    return tocopt.Robot.from_example_robot_data("ur5")


@pytest.fixture(scope="session")
def panda() -> tocopt.Robot:
    """The 7-DoF Panda of example-robot-data, fingers locked."""
    return tocopt.Robot.from_example_robot_data("panda")


@pytest.fixture
def random_chain_urdf(tmp_path):
    """Factory: ``random_chain_urdf(n_joints=4, seed=0, **kw) -> Path`` in ``tmp_path``.

    Keyword arguments are those of :func:`write_random_chain_urdf` (``effort``,
    ``damping``, ``axes``, ``name``); each call writes a new file.
    """
    counter = iter(range(10**6))

    def make(n_joints: int = 4, seed: int = 0, **kwargs) -> Path:
        return write_random_chain_urdf(
            tmp_path / f"chain_{next(counter)}_{n_joints}_{seed}.urdf", n_joints, seed, **kwargs
        )

    return make


@pytest.fixture(scope="session")
def random_chain(tmp_path_factory) -> tocopt.Robot:
    """A 4-joint random serial chain (seed 0), effort 10 N m, friction 0.2 N m s/rad."""
    path = write_random_chain_urdf(tmp_path_factory.mktemp("chain") / "chain.urdf", 4, 0)
    return tocopt.Robot.from_urdf(path)


# ------------------------------------------------------------------ solved results, subprocesses
@functools.lru_cache(maxsize=None)
def mk2_solution():
    """The MK2 case of the paper (N = 20, dt in [0.005, 0.25] s), solved with defaults."""
    robot = tocopt.Robot.from_urdf(MK2_URDF)
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), MK2_QF, N=20, dt_bounds=(0.005, 0.25))
    return tocopt.solve(problem)


@pytest.fixture(scope="session")
def mk2_result():
    """The solved MK2 case (shared; ``mk2`` is the robot)."""
    return mk2_solution()


def tocopt_command() -> list[str]:
    """How to run the ``tocopt`` console script (the installed one, else the module)."""
    exe = shutil.which("tocopt")
    return [exe] if exe else [sys.executable, "-m", "tocopt.cli"]


def progress_line(line: str) -> bool:
    """A ``tocopt solve`` progress line: ``iter K ...``, tagged ``[START] `` where the solve
    may run more than one start."""
    return re.match(r"(\[[^\]]+\] )?iter +\d+ ", line) is not None


def start_command(args, out=None) -> subprocess.Popen:
    """``tocopt ARGS [--out OUT]`` started in the background, stdout and stderr piped."""
    env = dict(os.environ, MPLBACKEND="Agg")
    extra = [] if out is None else ["--out", str(out)]
    return subprocess.Popen(tocopt_command() + list(args) + extra, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def wait_for_progress(proc) -> list[str]:
    """Read ``proc``'s stderr up to its first progress line; the lines read. Raises
    AssertionError (with what it printed) if it ends before one."""
    seen = []
    for line in proc.stderr:
        seen.append(line)
        if progress_line(line):
            return seen
    raise AssertionError("".join(seen))


def finish(proc, timeout=120) -> tuple[str, str]:
    """``proc.communicate``; a process still running after it is killed."""
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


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


#: Headless Chromium for the page-rendering tests, or None.
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
#: The mark of a page-rendering test; conftest.py's setup hook skips it, or fails it
#: under CI, where there is no browser (:func:`missing_chromium_fails`).
needs_chromium = pytest.mark.needs_chromium
NO_CHROMIUM = "no Chromium to render the page (apt-get install chromium; .ci/run does)"


def missing_chromium_fails(environ=os.environ) -> bool:
    """Whether a page-rendering test without a browser is a failure rather than a skip:
    under CI (``CI`` set to anything but empty, ``0``, ``false`` or ``no``), as .ci/run
    installs Chromium and a skip there would hide that the pages went untested."""
    return environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")
