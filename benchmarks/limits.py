"""Joint limits: constrained solves of the UR5 and Panda moves against the same moves
unconstrained (iterations, wall time, t_f, peak speed over limit), the MK2 paper case with
and without its (non-binding) limits, alternated, and, where CasADi and the knot-bounded
IPOPT baseline are available (``benchmarks/ipopt_baseline.py``'s ``solve_best_of`` with
``q_bounds`` / ``v_limit``), IPOPT on the same discrete problem with the limits at the knots. Beside it, the IPOPT
optimum with the limits held at every RK4 substep too, where tocopt's constraint rows
sample the motion (``solve_best_of(..., samples="substeps")``): read from
``benchmarks/results/limits_ipopt.json`` (cases ``ur5-substeps``, ``panda-substeps``,
written by ``ipopt_baseline.py --limits --samples substeps``), or re-solved with
``--ipopt-substeps`` (slow: minutes per start). With ``--no-ipopt`` nothing is solved by
IPOPT and both recorded optima are printed.

Run: ``python benchmarks/limits.py [--repeat R] [--no-ipopt] [--ipopt-substeps]`` (a few
minutes). Every figure is measured in this one process; on a shared machine compare the
ratios.
Set ``OPENBLAS_NUM_THREADS=1`` on a loaded machine: the small SVDs of the constrained QP
are ~100x slower when OpenBLAS threads compete for two busy cores.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np

import tocopt
from tocopt.problem.constraints import solution_limits
from tocopt.problem.paper_cases import example_problem

UR5_Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
UR5_QF = UR5_Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
PANDA_Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
PANDA_QF = np.array([1.0, 0.3, 0.2, -1.5, 0.3, 2.4, 0.5])


def cases():
    ur5 = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    panda = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    return {
        # examples/ur5_move.py
        "ur5": (tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10, dt_bounds=(0.005, 0.25)), 400),
        "panda": (tocopt.TimeOptimalProblem(panda, PANDA_Q0, PANDA_QF, N=20), 400),
    }


def run(problem, max_iterations):
    t, c = time.perf_counter(), time.process_time()
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=max_iterations))
    return sol, time.perf_counter() - t, time.process_time() - c


def describe(label, sol, wall):
    rep = sol.limits if sol.limits is not None else solution_limits(sol)
    worst = int(np.argmax(rep.speed_ratio))
    rng = np.minimum(rep.lower_clearance, rep.upper_clearance)
    print(f"  {label:13s} {sol.status.value:15s} t_f = {sol.t_final:.6f} s  "
          f"{sol.iterations:4d} it  {wall:7.2f} s  peak |v|/limit {rep.speed_ratio.max():6.3f} "
          f"({rep.joint_names[worst]})  worst range clearance {rng.min():+.3f} rad")


RECORDED = Path(__file__).resolve().parent / "results" / "limits_ipopt.json"


def recorded(name, problem):
    """The IPOPT case ``name`` of limits_ipopt.json, if it is this problem (same N, dt
    bounds, friction, q0, qf); else None."""
    if not RECORDED.is_file():
        return None
    rec = json.loads(RECORDED.read_text()).get("cases", {}).get(name)
    if rec is None:
        return None
    same = (rec["N"] == problem.N
            and np.allclose(rec["dt_bounds"], problem.dt_bounds, rtol=0, atol=1e-12)
            and np.allclose(rec["friction"], problem.robot.friction, rtol=0, atol=1e-12)
            and np.allclose(rec["q0"], problem.x0[: problem.m], rtol=0, atol=1e-12)
            and np.allclose(rec["qf"], problem.xf[: problem.m], rtol=0, atol=1e-12))
    return rec if same else None


def ipopt(problem, log, samples="knots"):
    try:
        import ipopt_baseline as ib
    except SystemExit:  # casadi missing: the baseline exits with a message
        return None
    if not hasattr(ib, "solve_best_of"):
        log("  IPOPT: this checkout's benchmarks/ipopt_baseline.py has no knot-bounded "
            "solve_best_of (it comes with the benchmark-suite work); skipped")
        return None
    robot = problem.robot
    vlim = np.where(np.isfinite(robot.velocity_limit), robot.velocity_limit, 1e6)
    t = time.perf_counter()
    kw = {} if samples == "knots" else {"samples": samples}  # an older baseline has no samples
    out = ib.solve_best_of(problem, q_bounds=(robot.position_lower, robot.position_upper),
                           v_limit=vlim, log=lambda *_: None, **kw)
    return out["best"], time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2, help="alternated MK2 runs per variant")
    ap.add_argument("--no-ipopt", action="store_true",
                    help="no IPOPT solve; print the recorded IPOPT optima instead")
    ap.add_argument("--ipopt-substeps", action="store_true",
                    help="also re-solve the substep-bounded IPOPT problem (slow) instead of "
                         "reading it from benchmarks/results/limits_ipopt.json")
    args = ap.parse_args()
    print(f"tocopt {tocopt.__version__}, Python {platform.python_version()}, {cpu_model()}, "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print("\nUR5 and Panda moves: limits enforced (default) vs state_limits=False")
    for name, (problem, its) in cases().items():
        print(f"{name}:")
        sol_c, w_c, cpu_c = run(problem, its)
        describe("constrained", sol_c, w_c)
        print(f"  constrained CPU time {cpu_c:.2f} s")
        sol_u, w_u, _ = run(problem.replace(state_limits=False), its)
        describe("unconstrained", sol_u, w_u)
        print(f"  ratios: t_f {sol_c.t_final / sol_u.t_final:.3f}, iterations "
              f"{sol_c.iterations / max(1, sol_u.iterations):.2f}, wall time {w_c / w_u:.2f}")
        for samples, where in (("knots", "at the knots"), ("substeps", "at every substep")):
            solve_it = not args.no_ipopt and (samples == "knots" or args.ipopt_substeps)
            res = ipopt(problem, print, samples) if solve_it else None
            if res is not None:
                best, w_i = res
                print(f"  IPOPT (limits {where}): t_f = {best['t_final']:.6f} s, "
                      f"{best['iterations']} it, {w_i:.2f} s (best of its starts, all counted); "
                      f"tocopt/IPOPT: t_f {sol_c.t_final / best['t_final']:.5f}, "
                      f"time {w_c / w_i:.3f}")
                print(f"    its kept start alone: {best['wall']:.2f} s wall, {best['cpu']:.2f} s "
                      f"CPU; tocopt/IPOPT CPU {cpu_c / best['cpu']:.3f}")
                continue
            key = name if samples == "knots" else f"{name}-substeps"
            rec = recorded(key, problem)
            if rec is not None:
                print(f"  IPOPT (limits {where}), recorded in {RECORDED.name} [{key}]: "
                      f"t_f = {rec['t_final']:.6f} s (M = {rec['M']}, {rec['status']}); "
                      f"tocopt/IPOPT: t_f {sol_c.t_final / rec['t_final']:.5f}; its kept start "
                      f"took {rec['cpu_s']:.1f} s CPU then (another run: compare with care)")
    print("\nMK2 paper case (limits +-pi, 100 rad/s: not binding), alternated runs")
    times = {"limits on": [], "limits off": []}
    for _ in range(args.repeat):
        for label, flag in (("limits on", True), ("limits off", False)):
            problem = example_problem("mk2").replace(state_limits=flag)
            sol, wall, _ = run(problem, 500)
            times[label].append(wall)
            tf = sol.t_final
    for label, ts in times.items():
        print(f"  {label:10s} median {np.median(ts):.3f} s (min {min(ts):.3f}, max {max(ts):.3f}), "
              f"t_f = {tf:.6f} s")
    print(f"  ratio on/off: {np.median(times['limits on']) / np.median(times['limits off']):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
