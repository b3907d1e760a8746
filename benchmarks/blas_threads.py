"""Solve time with the BLAS/OpenMP thread pools at one thread against their default.

The Gauss-Newton QPs factor small dense matrices (tens to a few hundred rows), where a
pool of BLAS threads costs more in hand-offs than it gains, and far more when the
machine's cores are busy with other work. Each case is solved with the pools limited to
one thread (:func:`threadpoolctl.threadpool_limits`) and with the pools as found,
alternating round by round in one process so that machine load falls on both alike.

Run: ``python benchmarks/blas_threads.py [--rounds 3]``. Prints wall and CPU seconds per
case and their ratio (limited / as found). Load the machine (another solve beside it) to
see the case that matters on a shared machine.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

import tocopt
from tocopt.problem.paper_cases import robot_file


def cases():
    mk2 = tocopt.Robot.from_urdf(robot_file("mk2"))
    yield "MK2 paper case", tocopt.TimeOptimalProblem(
        mk2, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=20), None
    ur5 = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
    yield "UR5 move, joint limits", tocopt.TimeOptimalProblem(
        ur5, q0, q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0]), N=10), None
    panda = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    yield "Panda move, joint limits (40 iterations)", tocopt.TimeOptimalProblem(
        panda, [0, -0.3, 0, -2.2, 0, 2.0, 0.8], [1.0, 0.3, 0.2, -1.5, 0.3, 2.4, 0.5], N=20), 40


def timed(problem, cap):
    settings = tocopt.SolverSettings() if cap is None else tocopt.SolverSettings(max_iterations=cap)
    w, c = time.perf_counter(), time.process_time()
    sol = tocopt.solve(problem, settings)
    return time.perf_counter() - w, time.process_time() - c, sol


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    pools = ", ".join(f"{p['internal_api']} x{p['num_threads']}" for p in threadpool_info())
    print(f"thread pools as found: {pools}; cores {os.cpu_count()}; "
          f"load average {os.getloadavg()[0]:.2f}")
    print(f"{'case':42s} {'1 thread wall / cpu':>22s} {'as found wall / cpu':>22s} {'wall ratio':>10s}")
    for name, problem, cap in cases():
        one, many = [], []
        for _ in range(args.rounds):
            with threadpool_limits(limits=1):
                one.append(timed(problem, cap))
            many.append(timed(problem, cap))
        w1, c1 = np.median([r[0] for r in one]), np.median([r[1] for r in one])
        wm, cm = np.median([r[0] for r in many]), np.median([r[1] for r in many])
        same = one[0][2].t_final == many[0][2].t_final
        print(f"{name:42s} {w1:10.2f} / {c1:8.2f} s {wm:10.2f} / {cm:8.2f} s {w1 / wm:10.2f}"
              f"   t_f {one[0][2].t_final:.6f} ({'same' if same else 'differs: ' + format(many[0][2].t_final, '.6f')})")


if __name__ == "__main__":
    main()
