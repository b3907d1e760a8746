"""Which local optimum each start reaches, on a small evaluation set, against an
independent optimum.

Problems: rest-to-rest moves of the planar two-link arm without friction (seeded random
goals), the same arm with its friction (the paper's 2-DOF case), the MK2 paper case and a
random MK2 move. Every problem is solved by tocopt from each start of
:mod:`tocopt.starts` separately (default settings otherwise); the reference is scipy's
SLSQP on the same discrete problem with the terminal state as a hard equality
(``tests/_reference.direct_min_time``), started from every tocopt answer and from every
start, the best feasible one kept (|x_N - x_f| <= 1e-7). Prints, per problem and start:
status, t_f, its excess over the reference, iterations and wall time; then per start and
for the portfolio of all starts: the share converged and the share within 0.1 %.

Run: ``python benchmarks/starts_eval.py [--moves 6] [--max-iterations 300]
[--starts paper,random:1] [--q-initial 1e4,10] [--mk2-nofric]``: every start is run at
every initial penalty weight.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import tocopt  # noqa: E402
from tocopt import starts as gen  # noqa: E402
from tocopt.examples import ROBOTS_DIR, example_problem  # noqa: E402
from _reference import direct_min_time  # noqa: E402


def problems(moves: int, nofric_mk2: bool):
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    rng = np.random.default_rng(12)
    for i in range(moves):
        qf = rng.uniform(-2.0, 2.0, size=2)
        yield f"2link-nofric-{i}", tocopt.TimeOptimalProblem(arm, [0, 0], qf, N=20, dt_bounds=(0.005, 0.15))
    yield "2dof", example_problem("2dof")
    mk2 = tocopt.Robot.from_urdf(ROBOTS_DIR / "mk2.urdf")
    yield "mk2", example_problem("mk2", robot=mk2)
    yield "mk2-0.5", tocopt.TimeOptimalProblem(mk2, np.zeros(5), [0.5, 0.5, 0.5, 0, 0], N=20)
    if nofric_mk2:
        mk2f = tocopt.Robot.from_urdf(ROBOTS_DIR / "mk2.urdf", friction=0.0)
        yield "mk2-nofric", example_problem("mk2", robot=mk2f)


def reference(problem, guesses) -> float:
    best = np.inf
    for U, dt in guesses:
        r = direct_min_time(problem, U, dt, maxiter=300)
        if r.constraint_violation <= 1e-7 and r.t_final < best:
            best = r.t_final
    return best


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--moves", type=int, default=6)
    ap.add_argument("--max-iterations", type=int, default=300)
    ap.add_argument("--starts", default="paper,interpolated,bang-bang,random:1")
    ap.add_argument("--q-initial", default="1e4",
                    help="comma-separated PenaltySettings.q_initial values, each run")
    ap.add_argument("--mk2-nofric", action="store_true", help="add the MK2 without friction")
    args = ap.parse_args()
    runs = [(f"{name}@{q:g}", name, q) for q in map(float, args.q_initial.split(","))
            for name in args.starts.split(",")]
    names = [r[0] for r in runs]
    base = tocopt.SolverSettings(max_iterations=args.max_iterations)
    rows = []
    for label, problem in problems(args.moves, args.mk2_nofric):
        sols = {}
        for key, name, q in runs:
            settings = base.replace(penalty=replace(base.penalty, q_initial=q))
            t0 = time.perf_counter()
            sols[key] = (tocopt.solve(problem, settings, starts=(name,)), time.perf_counter() - t0)
        guesses = [(s.controls, s.dt) for s, _ in sols.values()]
        guesses += [gen.make_start(problem, name) for name in sorted({r[1] for r in runs})]
        ref = reference(problem, guesses)
        for name, (s, wall) in sols.items():
            excess = s.t_final / ref - 1
            rows.append((label, name, s.converged, excess, s.iterations, wall))
            print(f"{label:16s} {name:18s} {s.status.value:15s} t_f {s.t_final:.5f} "
                  f"(ref {ref:.5f}, {100 * excess:+.2f} %) it {s.iterations:4d} {wall:6.1f} s",
                  flush=True)
    print()
    labels = sorted({r[0] for r in rows})
    for name in names:
        mine = [r for r in rows if r[1] == name]
        conv = sum(r[2] for r in mine)
        within = sum(r[2] and r[3] <= 1e-3 for r in mine)
        print(f"{name:18s}: {conv}/{len(mine)} converged, {within}/{len(mine)} within 0.1 %, "
              f"median iterations {np.median([r[4] for r in mine]):.0f}, "
              f"total time {sum(r[5] for r in mine):.1f} s")
    within = 0
    for lab in labels:
        mine = [r for r in rows if r[0] == lab and r[2]]
        within += bool(mine) and min(r[3] for r in mine) <= 1e-3
    print(f"portfolio of all {len(names)}: {within}/{len(labels)} within 0.1 % "
          f"(time: the sum of its starts')")


if __name__ == "__main__":
    main()
