"""The measurements behind two default settings, on the README's cases.

- ``GaussNewtonSettings.eps``: iterations to convergence (and t_f) for eps = 1e-6, 1e-7
  and 1e-8 under an iteration cap of 400.
- ``LineSearchSettings.expand`` of the Gauss-Newton backtracking: 2 (default) against
  ``None`` (start at alpha = 1): wall time, iterations, rollouts, t_f.

Cases: the MK2 at N = 20 and N = 40 (paper goal), the 2-DOF arm, and the UR5 and Panda
moves of ``examples/``. One solve per setting and case, the settings alternated within a
case; compare ratios from one run on a shared machine.

Run: ``python benchmarks/defaults.py [--quick]`` (``--quick``: the MK2 and 2-DOF only).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import tocopt
from tocopt.problem.paper_cases import example_problem

ROOT = Path(__file__).resolve().parents[1]


def cases(quick: bool):
    mk2 = tocopt.Robot.from_urdf(ROOT / "src" / "tocopt" / "robots" / "mk2.urdf")
    goal = np.radians([90, -90, 90, 0, 0])
    out = [
        ("MK2", tocopt.TimeOptimalProblem(mk2, np.zeros(5), goal, N=20)),
        ("2-DOF", example_problem("2dof")),
        ("MK2/40", tocopt.TimeOptimalProblem(mk2, np.zeros(5), goal, N=40,
                                             dt_bounds=(0.0025, 0.25))),
    ]
    if quick:
        return out
    ur5 = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
    out.append(("UR5", tocopt.TimeOptimalProblem(ur5, q0, q0 + [1.0, -0.8, 0.8, 0, 0, 0], N=10)))
    panda = tocopt.Robot.from_example_robot_data("panda", friction=0.1)
    p0 = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    out.append(("Panda", tocopt.TimeOptimalProblem(panda, p0, p0 + [1.0, 0.5, 0, 0.5, 0, 0, 0],
                                                   N=10)))
    return out


def run(problem, settings):
    t = time.perf_counter()
    sol = tocopt.solve(problem, settings)
    return time.perf_counter() - t, sol


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the MK2 and 2-DOF cases only")
    args = ap.parse_args()
    base = tocopt.SolverSettings()
    todo = cases(args.quick)

    print("## Gauss-Newton eps: iterations to convergence (cap 400)")
    epss = (1e-6, 1e-7, 1e-8)
    print(f"{'case':<8}" + "".join(f"{f'eps {e:g}':>22}" for e in epss))
    for name, problem in todo:
        cells = []
        for eps in epss:
            s = replace(base, max_iterations=400,
                        gauss_newton=replace(base.gauss_newton, eps=eps))
            _, sol = run(problem, s)
            its = f"{sol.iterations}" if sol.converged else f">{sol.iterations - 1}"
            cells.append(f"{its} (t_f {sol.t_final:.6f})")
        print(f"{name:<8}" + "".join(f"{c:>22}" for c in cells), flush=True)

    print("\n## Gauss-Newton backtracking: expand = 2 (default) against None")
    print(f"{'case':<8} {'expand':>7} {'wall s':>8} {'iterations':>11} {'rollouts':>9} "
          f"{'linearisations':>15} {'t_f s':>10}")
    for name, problem in todo:
        for expand in (2.0, None):
            s = replace(base, gn_line_search=replace(base.gn_line_search, expand=expand))
            wall, sol = run(problem, s)
            print(f"{name:<8} {str(expand):>7} {wall:8.2f} {sol.iterations:>11} "
                  f"{sol.rollouts:>9} {sol.linearizations:>15} {sol.t_final:10.6f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
