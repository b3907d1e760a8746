"""Best-known t_f of every suite problem by an independent method: CasADi + IPOPT.

Each problem of ``problems.json`` is transcribed by ``benchmarks/ipopt_baseline.py``
(multiple shooting of tocopt's discrete problem: same N, dt bounds and torque bounds,
RK4 with tocopt's substep rule ``problem.substeps(dt)`` at the optimum, hard terminal
constraint, knot bounds on q and v where the problem has ``limits``; the dynamics built
symbolically from the Pinocchio model and checked against ``pinocchio.aba``). IPOPT
(interpreted, limited-memory Hessian) is started from each of:

- ``interpolated``: states on a smoothstep path over a rough move time, inverse-dynamics
  controls along it;
- ``simulated``: the same controls, states simulated by the RK4 map;
- ``bang-bang``: each joint pushed to its goal, then braked, simulated;
- ``random``: seeded uniform random controls, states on the smoothstep path;
- (``paper``: u = 0, dt = dt_min, states interpolated linearly; with ``--starts``).

None of them is tocopt's answer. The best feasible result is kept with how it was
obtained (start, iterations, status, wall and CPU time, substeps M), every start's
result, the distinct optima, and a DOP853 re-simulation of the kept controls.

The costly problems (N M m^2 above ``--coarse-above``: the MK2, UR5 and Panda moves, the
larger chains) run their starts on a coarser RK4 (h lambda <= 2, inside RK4's stability
bound, substeps <= 8 ms), and the best of them is re-solved from its own answer with
tocopt's substep count: the kept t_f is always that of tocopt's discrete problem.

Resumable: each problem is written to ``reference.json`` (atomically) as it finishes, and
finished problems are skipped. The cheap problems go first (cost ~ N M m^2).

    nice -n 19 python benchmarks/suite/make_reference.py [--only ID ...] [--force]
    nice -n 19 python benchmarks/suite/make_reference.py --problems benchmarks/suite/holdout/problems.json \
        --output benchmarks/suite/holdout/reference.json      # the holdout set
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

try:
    import casadi  # noqa: F401
except ImportError:
    print("make_reference.py needs CasADi (`pip install -e .[bench]`).")
    sys.exit(0)

import ipopt_baseline as ib  # noqa: E402
from suite import PROBLEMS, REFERENCE, build, load_problems, write_json  # noqa: E402

STARTS = ("interpolated", "simulated", "bang-bang", "random")


def cost(spec) -> float:
    """A rough IPOPT cost, to order the problems (cheap first)."""
    _robot, problem, q_bounds, v_limit = build(spec)
    tr = ib.Transcription.__new__(ib.Transcription)  # only the dt guess is needed
    tr.problem, tr.N, tr.m = problem, problem.N, problem.m
    tr.x0, tr.xf = np.asarray(problem.x0), np.asarray(problem.xf)
    return problem.N * problem.substeps(tr._dt_guess()) * problem.m**2


def reference_one(spec, starts, tol, max_iter, max_cpu_time, coarse=False, log=print) -> dict:
    robot, problem, q_bounds, v_limit = build(spec)
    f = ib.dynamics_function(robot)
    gap_abs, gap_rel = ib.check_dynamics(robot, f, samples=20)
    t0, c0 = time.perf_counter(), time.process_time()
    res = ib.solve_best_of(problem, starts, q_bounds=q_bounds, v_limit=v_limit, tol=tol,
                           max_iter=max_iter, max_wall_time=None, max_cpu_time=max_cpu_time,
                           seed=int(spec.get("seed") or 0), f=f, coarse=coarse, log=log)
    total_wall, total_cpu = time.perf_counter() - t0, time.process_time() - c0
    best = res["best"]
    chk = ib.dense_check(robot, problem.x0, problem.xf, best["U"], best["dt"], q_bounds,
                         v_limit, points=1 if q_bounds is None else 20)
    feasible = [r for r in res["runs"] if r["success"]]
    distinct = []
    for r in sorted(feasible, key=lambda r: r["t_final"]):
        if not distinct or r["t_final"] > distinct[-1] * (1 + 1e-4):
            distinct.append(r["t_final"])
    return dict(
        t_final=best["t_final"], dt=best["dt"], start=best["start"], M=best["M"],
        iterations=best["iterations"], status=best["status"], success=best["success"],
        defect=best["defect"], wall_s=best["wall"], cpu_s=best["cpu"],
        total_wall_s=total_wall, total_cpu_s=total_cpu,
        starts=list(starts), feasible_starts=len(feasible),
        distinct_optima_s=distinct,
        dynamics_check_max_gap=gap_abs,
        dop853=chk,
        controls=best["U"],
        runs=[{k: r[k] for k in ("start", "M", "t_final", "dt", "iterations", "status",
                                 "success", "wall", "cpu", "defect")} for r in res["runs"]],
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="these problem ids")
    ap.add_argument("--force", action="store_true", help="redo problems already done")
    ap.add_argument("--starts", nargs="*", default=list(STARTS))
    ap.add_argument("--tol", type=float, default=1e-7)
    ap.add_argument("--max-iter", type=int, default=1500)
    ap.add_argument("--max-cpu-time", type=float, default=600.0,
                    help="IPOPT's CPU-time cap per start [s]")
    ap.add_argument("--coarse-above", type=float, default=1500.0,
                    help="problems costlier than this (N M m^2) run their starts on a coarser "
                         "RK4 and re-solve the best with tocopt's substeps")
    ap.add_argument("--problems", default=str(PROBLEMS), help="the problem list (problems.json)")
    ap.add_argument("--output", default=str(REFERENCE))
    args = ap.parse_args(argv)
    out = Path(args.output)
    data = json.loads(out.read_text()) if out.is_file() else {}
    data["about"] = (
        f"Best-known t_f: CasADi + IPOPT (interpreted, limited-memory Hessian, tol {args.tol:g}, "
        f"at most {args.max_iter} iterations and {args.max_cpu_time:g} s CPU per start), the "
        "best feasible of the starts listed per problem; written by "
        "benchmarks/suite/make_reference.py, never by hand"
    )
    data.setdefault("problems", {})
    problems = load_problems(Path(args.problems))
    if args.only:
        unknown = set(args.only) - {p["id"] for p in problems}
        if unknown:
            raise SystemExit(f"unknown problem ids: {sorted(unknown)}")
        problems = [p for p in problems if p["id"] in args.only]
    todo = [p for p in problems if args.force or p["id"] not in data["problems"]]
    todo.sort(key=cost)
    print(f"{len(todo)} problems to do ({len(problems) - len(todo)} already in {out})", flush=True)
    for i, spec in enumerate(todo, 1):
        print(f"[{i}/{len(todo)}] {spec['id']} ({spec['note']})", flush=True)
        expensive = cost(spec) > args.coarse_above
        rec = reference_one(spec, tuple(args.starts), args.tol, args.max_iter, args.max_cpu_time,
                            coarse=expensive, log=lambda s: print(s, flush=True))
        rec["coarse_starts"] = expensive
        data = json.loads(out.read_text()) if out.is_file() else data  # others may have run
        data.setdefault("problems", {})[spec["id"]] = rec
        data["machine"] = ib.machine()
        write_json(out, data)
        print(f"  kept t_f = {rec['t_final']:.6f} s from '{rec['start']}' ({rec['iterations']} "
              f"iterations, {rec['status']}, {rec['cpu_s']:.1f} s CPU); distinct optima "
              f"{[round(x, 5) for x in rec['distinct_optima_s']]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
