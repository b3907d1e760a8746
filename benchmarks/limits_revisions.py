"""The constrained UR5 and Panda moves of ``benchmarks/limits.py`` at several git
revisions of tocopt, alternated in one run.

As ``benchmarks/revisions.py`` does for the MK2: each revision is checked out into a
temporary git worktree and every solve runs in a fresh Python process with
``PYTHONPATH=<worktree>/src``, the revisions taking turns move by move and round after
round, so that machine load falls on all of them alike. The moves are defined here (the
same as ``limits.py``'s), so that every revision solves the same problems. Printed per
move and revision: the median process CPU and wall time of the solve (the robot's
loading excluded), t_f, iterations, status and the DOP853 verdicts (the joint limits over
the re-simulated motion, 20 samples per interval, and the final-state error).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/limits_revisions.py REV [REV ...]
[--rounds 3] [--moves ur5 panda]`` (a few minutes a round on a free machine).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

from revisions import checked_out  # benchmarks/ is sys.path[0] when run as a script

CHILD = r"""
import json, sys, time
import numpy as np
import tocopt
from tocopt.problem.constraints import solution_limits
name = sys.argv[1]
if name == "ur5":
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    problem = tocopt.TimeOptimalProblem(robot, q0, q0 + np.array([1.0, -0.8, 0.8, 0, 0, 0]),
                                        N=10, dt_bounds=(0.005, 0.25))
else:
    robot = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    problem = tocopt.TimeOptimalProblem(robot, np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8]),
                                        np.array([1.0, 0.3, 0.2, -1.5, 0.3, 2.4, 0.5]), N=20)
t, c = time.perf_counter(), time.process_time()
sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=400))
wall, cpu = time.perf_counter() - t, time.process_time() - c
rep = sol.limits if sol.limits is not None else solution_limits(sol)
e = sol.final_state_error
print(json.dumps({"wall": wall, "cpu": cpu, "t_f": sol.t_final, "iterations": sol.iterations,
                  "status": sol.status.value, "limits_within": bool(rep.within),
                  "peak_speed_ratio": float(np.max(rep.speed_ratio)),
                  "final_state_error": [float(e.position), float(e.velocity)]}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revisions", nargs="+", help="git revisions (hashes, tags, HEAD)")
    ap.add_argument("--rounds", type=int, default=3, help="timed solves per move and revision")
    ap.add_argument("--moves", nargs="+", default=["ur5", "panda"], choices=["ur5", "panda"])
    args = ap.parse_args()
    with checked_out(args.revisions, prefix="tocopt-limits-revisions-") as trees:
        results = {(move, rev): [] for move in args.moves for rev in args.revisions}
        for r in range(args.rounds):
            for move in args.moves:
                for rev, path in trees.items():
                    env = dict(os.environ, PYTHONPATH=str(path / "src"))
                    out = subprocess.run([sys.executable, "-c", CHILD, move], env=env,
                                         check=True, capture_output=True, text=True)
                    res = json.loads(out.stdout.strip().splitlines()[-1])
                    results[(move, rev)].append(res)
                    print(f"  round {r + 1} {move:5s} {rev:10s} CPU {res['cpu']:7.3f} s  "
                          f"wall {res['wall']:7.3f} s  t_f {res['t_f']:.9f}", flush=True)
    print(f"\n## Constrained moves by revision, {args.rounds} alternated rounds (medians)")
    for move in args.moves:
        print(f"{move}:")
        first_cpu = None
        for rev in args.revisions:
            runs = results[(move, rev)]
            cpus = [r["cpu"] for r in runs]
            med_cpu = float(np.median(cpus))
            first_cpu = first_cpu or med_cpu
            last = runs[-1]
            t_f = {r["t_f"] for r in runs}
            print(f"  {rev:10s} CPU {med_cpu:7.3f} s [{min(cpus):.3f}-{max(cpus):.3f}] "
                  f"({med_cpu / first_cpu:.3f} of the first's)  wall "
                  f"{float(np.median([r['wall'] for r in runs])):7.3f} s  "
                  f"t_f {last['t_f']:.9f} s{'' if len(t_f) == 1 else ' (varies)'}  "
                  f"{last['iterations']} it  {last['status']}  DOP853: limits "
                  f"{'within' if last['limits_within'] else 'VIOLATED'} (peak |v|/limit "
                  f"{last['peak_speed_ratio']:.4f}), final-state error "
                  f"{last['final_state_error'][0]:.1e} rad, {last['final_state_error'][1]:.1e} rad/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
