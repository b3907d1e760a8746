"""The integration kernels of two git revisions, alternated call by call in one process.

``benchmarks/revisions.py`` times whole solves in separate processes; on a shared machine
its rounds spread by tens of percent (two revisions of identical source once came out
1.00 and 1.36 of each other's CPU in 7 rounds), too much to see a change of a few percent
in the linearisation. Here the ``integration.py`` of each revision is loaded side by side
into this process (its relative imports resolve against the tocopt on ``PYTHONPATH``) and
their ``robot_linearize`` and ``robot_rollout`` are called in turn on the same inputs, so
that load falls on both alike: the MK2 (N = 20, dt = 0.023 s), the UR5 and Panda moves of
``benchmarks/limits.py`` at random controls. Each line gives the median CPU time
(``time.process_time``) per call and the second revision's ratio to the first's.

Run: ``python benchmarks/kernel_revisions.py REV_A REV_B [--calls 30]``, e.g.
``python benchmarks/kernel_revisions.py main HEAD`` (about a minute).
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import tocopt
from tocopt.problem.paper_cases import robot_file

from limits import cases  # benchmarks/ is sys.path[0] when run as a script

ROOT = Path(__file__).resolve().parents[1]
KERNELS = ("robot_linearize", "robot_rollout")


def load(rev: str, path: str, folder: Path, index: int):
    """``path`` of revision ``rev`` as a module of the tocopt package."""
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True,
                            capture_output=True, text=True).stdout
    file = folder / f"integration_{index}.py"
    file.write_text(source)
    name = f"tocopt._kernel_revision_{index}"
    spec = importlib.util.spec_from_file_location(name, file)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up while it is built
    spec.loader.exec_module(module)
    return module


def problems():
    """(name, problem, dt): the MK2 of benchmarks/speed.py and the moves of limits.py."""
    mk2 = tocopt.Robot.from_urdf(robot_file("mk2"))
    yield "mk2", tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.radians([90, -90, 90, 0, 0]),
                                           N=20), 0.023
    moves = cases()
    yield "ur5", moves["ur5"][0], 0.035
    yield "panda", moves["panda"][0], 0.025


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revisions", nargs=2, metavar="REV", help="two git revisions")
    ap.add_argument("--calls", type=int, default=30, help="timed calls per kernel and revision")
    ap.add_argument("--path", default="src/tocopt/integration.py",
                    help="the kernels' file inside the repository")
    args = ap.parse_args()
    rev_a, rev_b = args.revisions
    with tempfile.TemporaryDirectory(prefix="tocopt-kernels-") as tmp:
        mods = [load(rev, args.path, Path(tmp), i) for i, rev in enumerate(args.revisions)]
    print(f"## {args.path} of {rev_a} and {rev_b}, alternated call by call; median CPU of "
          f"{args.calls} calls")
    print(f"{'problem':8s} {'kernel':16s} {'substeps':>8s} {rev_a:>14s} {rev_b:>14s}  ratio")
    for name, problem, dt in problems():
        rng = np.random.default_rng(0)
        U = rng.uniform(-1, 1, (problem.N, problem.m)) * problem.robot.torque_upper
        S = problem.substeps(dt)
        dyn = problem.workspace().dynamics
        x0 = np.array(problem.x0)
        for kernel in KERNELS:
            fns = [getattr(mod, kernel) for mod in mods]
            for fn in fns:  # warm-up: first allocations
                fn(dyn, x0, U, dt, S)
            times: list[list[float]] = [[], []]
            for _ in range(args.calls):
                for fn, acc in zip(fns, times):
                    start = time.process_time()
                    fn(dyn, x0, U, dt, S)
                    acc.append(time.process_time() - start)
            a, b = (float(np.median(t)) for t in times)
            print(f"{name:8s} {kernel:16s} {S:8d} {a * 1e3:11.2f} ms {b * 1e3:11.2f} ms  "
                  f"{b / a:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
