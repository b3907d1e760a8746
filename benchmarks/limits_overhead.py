"""What the (non-binding) joint limits cost the MK2 paper case: the default solve with
``state_limits`` on and off, alternated in one process, in process CPU time, and a
cProfile of each (process CPU as its timer) split into the parts that differ.

The limits (+-pi, 100 rad/s) never come near: the two solves make the same iterates (see
``tests/solve/test_limits_solve.py``), so every difference is the constraints' own work:
their values at every RK4 substep, the (empty) working set, and the DOP853 check sampled
at 20 points per interval with the limits report.

Run: ``python benchmarks/limits_overhead.py [--rounds 9]`` (about 20 s).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time

import numpy as np

import tocopt
from tocopt.problem.paper_cases import example_problem

# (label, file suffix, function name) of the parts reported from the profile
PARTS = [
    ("linearisations (robot_linearize)", "integration.py", "robot_linearize"),
    ("rollouts (robot_rollout)", "integration.py", "robot_rollout"),
    ("DOP853 check (resimulate)", "integration.py", "resimulate"),
    ("  of which DOP853 dense output", "rk.py", "_dense_output_impl"),
    ("constraint values (values_of)", "base.py", "values_of"),
    ("working set (ConstraintSet.linearize)", "base.py", "linearize"),
    ("limits report", "report.py", "limits_report"),
]


def profile(problem) -> tuple[float, dict]:
    pr = cProfile.Profile(time.process_time)
    pr.enable()
    tocopt.solve(problem)
    pr.disable()
    stats = pstats.Stats(pr).stats
    cum = {}
    for label, suffix, func in PARTS:
        cum[label] = sum(v[3] for k, v in stats.items() if k[0].endswith(suffix) and k[2] == func)
    total = sum(v[2] for v in stats.values())
    return total, cum


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=9, help="alternated solves per variant")
    args = ap.parse_args()
    on = example_problem("mk2")
    off = on.replace(state_limits=False)
    a, b = tocopt.solve(on), tocopt.solve(off)  # warm-up: first allocations
    same = np.array_equal(a.controls, b.controls) and a.dt == b.dt
    cpu = {"on": [], "off": []}
    for _ in range(args.rounds):
        for name, problem in (("on", on), ("off", off)):
            t = time.process_time()
            tocopt.solve(problem)
            cpu[name].append(time.process_time() - t)
    on_t, off_t = np.array(cpu["on"]), np.array(cpu["off"])
    print(f"## MK2 paper case, state_limits on / off, {args.rounds} alternated solves each")
    print(f"t_f {a.t_final:.6f} s, {a.iterations} iterations; same controls and dt: {same}")
    print(f"process CPU per solve: on {np.median(on_t) * 1e3:.1f} ms "
          f"[{on_t.min() * 1e3:.1f}-{on_t.max() * 1e3:.1f}], off {np.median(off_t) * 1e3:.1f} ms "
          f"[{off_t.min() * 1e3:.1f}-{off_t.max() * 1e3:.1f}]; on / off: median of the pairs "
          f"{np.median(on_t / off_t):.3f}, of the minima {on_t.min() / off_t.min():.3f}")
    total_on, parts_on = profile(on)
    total_off, parts_off = profile(off)
    print("\n## cProfile of one solve each (process CPU, profiler overhead included) [ms]")
    print(f"{'part':40s} {'on':>8s} {'off':>8s}")
    print(f"{'total':40s} {total_on * 1e3:8.1f} {total_off * 1e3:8.1f}")
    for label, _, _ in PARTS:
        print(f"{label:40s} {parts_on[label] * 1e3:8.1f} {parts_off[label] * 1e3:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
