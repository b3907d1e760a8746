"""The Gauss-Newton QP: proxsuite's dense solver against tocopt's structured interior point.

For the MK2 at N = 20, 40, 80 and 160, one default solve records every Gauss-Newton QP it
poses (S, residual, weights, box). Each recorded sequence is then replayed with

- ``proxsuite``: one dense proxsuite QP object, warm-started from the previous QP, as
  ``GaussNewtonSettings(qp_solver="proxsuite")`` does;
- ``interior-point``: :func:`tocopt.solver.steps.interior_point.solve_box_qp` alone;

and the table gives the time per QP (median and range), iterations, how many QPs the
interior point certified, and the largest difference of the two values relative to
``max(1, |J|)`` over the certified QPs. Both solve the same QP; the solver falls back to proxsuite for QPs the
interior point does not certify.

Run: ``python benchmarks/qp.py`` (about 2 minutes; ``--quick`` stops at N = 80).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np

import tocopt
from tocopt.problem.paper_cases import robot_file
from tocopt.solver.steps import gauss_newton
from tocopt.solver.steps.interior_point import solve_box_qp
from tocopt.solver.settings import GaussNewtonSettings

ROOT = Path(__file__).resolve().parents[1]
MK2 = robot_file("mk2")  # shipped inside the package


def record_qps(N: int) -> tuple[list[dict], tocopt.Solution]:
    """The QPs of one default MK2 solve at N intervals (the final check's excluded)."""
    robot = tocopt.Robot.from_urdf(MK2)
    problem = tocopt.TimeOptimalProblem(
        robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=N, dt_bounds=(0.005 * 20 / N, 0.25)
    )
    recorded: list[dict] = []
    original = gauss_newton.GaussNewtonQP.step

    def step(self, S, residual, weights, N_, lower, upper, scale=None):
        # the solve's own QPs: not the eps = 1e-3 optimality check, nor the reduced QPs
        # proxsuite answers for the interior point
        if self.settings.eps < 1e-3 and self.settings.qp_solver == "interior-point":
            recorded.append(dict(S=S.copy(), r=residual.copy(), w=weights.copy(), N=N_,
                                 lo=lower.copy(), hi=upper.copy(), eps=self.settings.eps,
                                 scale=scale))
        return original(self, S, residual, weights, N_, lower, upper, scale)

    gauss_newton.GaussNewtonQP.step = step
    try:
        sol = tocopt.solve(problem)
    finally:
        gauss_newton.GaussNewtonQP.step = original
    return recorded, sol


def value(q: dict, d: np.ndarray) -> float:
    y = q["r"] + q["S"] @ d
    return float(q["N"] * d[-1] + y @ (q["w"] * y) + q["eps"] * d @ d)


def replay(qps: list[dict], limit: int | None) -> dict:
    qps = qps[:limit] if limit else qps
    nv, n = qps[0]["S"].shape[1], qps[0]["S"].shape[0]
    prox = gauss_newton.GaussNewtonQP(nv, n, GaussNewtonSettings(qp_solver="proxsuite"))
    t_prox, t_ipm, it_prox, it_ipm, cert, diff = [], [], [], [], 0, 0.0
    for q in qps:
        t = time.perf_counter()
        d_prox = prox.step(q["S"], q["r"], q["w"], q["N"], q["lo"], q["hi"])
        t_prox.append(time.perf_counter() - t)
        it_prox.append(prox.last_iterations)
        t = time.perf_counter()
        res = solve_box_qp(q["S"], q["r"], q["w"], q["N"], q["eps"], q["lo"], q["hi"],
                           scale=q["scale"] or 1.0)
        t_ipm.append(time.perf_counter() - t)
        it_ipm.append(res.iterations)
        cert += res.certified
        J = max(1.0, q["scale"] or 1.0)
        if res.certified:  # the solver asks proxsuite about the others
            # positive: proxsuite's value above the certified interior point's
            diff = max(diff, abs(value(q, res.x) - value(q, d_prox)) / J)
    return dict(count=len(qps), t_prox=t_prox, t_ipm=t_ipm, it_prox=it_prox, it_ipm=it_ipm,
                cert=cert, diff=diff)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 20, 40, 80 only")
    args = ap.parse_args()
    Ns = [20, 40, 80] if args.quick else [20, 40, 80, 160]
    print("machine:", cpu_model())
    print("\n## Gauss-Newton QP per call, MK2, QPs recorded from one default solve")
    print(f"{'N':>4} {'vars':>5} {'QPs':>4} {'proxsuite [ms]':>24} {'iters':>6} "
          f"{'interior point [ms]':>24} {'iters':>6} {'certified':>9} {'ratio':>6} {'|dJ|/J':>8}")
    for N in Ns:
        qps, sol = record_qps(N)
        # proxsuite's dense QP at N = 160 takes seconds per call: replay the first five
        r = replay(qps, 5 if N >= 160 else None)
        mp, mi = np.median(r["t_prox"]), np.median(r["t_ipm"])
        print(f"{N:4d} {qps[0]['S'].shape[1]:5d} {r['count']:4d} "
              f"{mp * 1e3:9.2f} [{min(r['t_prox']) * 1e3:.1f}-{max(r['t_prox']) * 1e3:.1f}] "
              f"{np.median(r['it_prox']):6.0f} "
              f"{mi * 1e3:9.2f} [{min(r['t_ipm']) * 1e3:.1f}-{max(r['t_ipm']) * 1e3:.1f}] "
              f"{np.median(r['it_ipm']):6.0f} {r['cert']:4d}/{r['count']:<4d} {mp / mi:6.1f} "
              f"{r['diff']:8.1e}   (solve: t_f {sol.t_final:.6f} s, {sol.status.value}, "
              f"QPs {sol.qp_counts})")


if __name__ == "__main__":
    main()
