"""Speed of multiple shooting's flows: every interval integrated (and linearised) from its
own node, in one call of the robot kernel against one call per interval.

``Dynamics.rollout_apart`` / ``linearize_apart`` on a robot restart the RK4 kernel at each
node inside one call (``robot_rollout`` / ``robot_linearize`` with ``apart=True``); the
base class's versions, which the exponential scheme keeps, call the kernel once per
interval, and pay its setup (buffers, the stage products, the chain) N times. Both are
timed on the same random nodes and bang-bang torques, interleaved in one process
(median of ``--repeat`` runs), for the MK2, the UR5 and the Panda at N = 20, at each
problem's substeps for ``--dt``. The two give the same numbers
(``tests/unit/test_integration.py::test_flows_apart_are_the_one_interval_flows``).

    python benchmarks/flows_apart.py [--repeat 15] [--dt 0.02]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tocopt
from tocopt.model.dynamics import Dynamics

ROBOTS = ("mk2", "ur5", "panda")


def problem_of(name: str, N: int) -> tocopt.TimeOptimalProblem:
    if name == "mk2":
        return tocopt.example_problem("mk2", N=N)
    r = tocopt.Robot.from_example_robot_data(name, friction=0.5)
    mid = 0.5 * (r.model.lowerPositionLimit + r.model.upperPositionLimit)  # inside the ranges
    return tocopt.TimeOptimalProblem(r, mid, mid + 0.1, N=N)


def interleaved(kinds: dict, repeat: int) -> dict[str, float]:
    """Median wall time [s] of each callable of ``kinds``, the callables taking turns
    round after round so that machine load falls on all of them alike."""
    times: dict[str, list[float]] = {k: [] for k in kinds}
    for _ in range(repeat):
        for name, f in kinds.items():
            c = time.perf_counter()
            f()
            times[name].append(time.perf_counter() - c)
    return {k: float(np.median(v)) for k, v in times.items()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--dt", type=float, default=0.02)
    args = ap.parse_args()
    N = 20
    print(f"N = {N}, dt = {args.dt} s; median of {args.repeat} runs [ms]")
    print(f"{'robot':6s} {'S':>3s} | {'rollout: one call':>18s} {'per interval':>13s} {'ratio':>6s} | "
          f"{'linearize: one call':>20s} {'per interval':>13s} {'ratio':>6s}")
    for name in ROBOTS:
        problem = problem_of(name, N)
        r = problem.robot
        m = r.nq
        dyn = problem.workspace().dynamics
        S = problem.substeps(args.dt)
        rng = np.random.default_rng(0)
        X = np.concatenate((rng.uniform(-1, 1, (N, m)), rng.uniform(-2, 2, (N, m))), axis=1)
        U = np.where(rng.random((N, m)) < 0.5, r.torque_upper, r.torque_lower) * 0.7
        dt = args.dt
        kinds = {
            "r1": lambda: dyn.rollout_apart(X, U, dt, S),
            "rN": lambda: Dynamics.rollout_apart(dyn, X, U, dt, S),
            "l1": lambda: dyn.linearize_apart(X, U, dt, S),
            "lN": lambda: Dynamics.linearize_apart(dyn, X, U, dt, S),
        }
        interleaved(kinds, 2)  # warm-up
        t = interleaved(kinds, args.repeat)
        print(f"{name:6s} {S:3d} | {1e3 * t['r1']:18.2f} {1e3 * t['rN']:13.2f} {t['rN'] / t['r1']:6.2f} | "
              f"{1e3 * t['l1']:20.2f} {1e3 * t['lN']:13.2f} {t['lN'] / t['l1']:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
