"""The benchmark suite's UR5 and Panda random moves with their URDF joint limits on.

The suite (``benchmarks/suite/problems.json``) holds these moves torque-bounded only,
as their IPOPT references are. Built here with ``limits: true`` (the URDF ranges and
speed limits, enforced over the whole motion as by default), each is solved once with
the default settings; printed per move: status, t_f, iterations, CPU seconds and the
QP solvers used, then the totals. There is no reference t_f for these: compare two
revisions by running this script on each, side by side.

    python benchmarks/limits_suite.py [--only ID ...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "suite"))
from suite import build, load_problems  # noqa: E402

import tocopt  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="these problem ids")
    args = ap.parse_args(argv)
    specs = [p for p in load_problems()
             if p["id"].startswith(("ur5-random-", "panda-random-"))
             and (not args.only or p["id"] in args.only)]
    print(f"tocopt {tocopt.__version__}: {len(specs)} suite moves with their URDF joint limits on")
    iterations, cpu, converged = 0, 0.0, 0
    for spec in specs:
        problem = build(dict(spec, limits=True))[1]
        c = time.process_time()
        sol = tocopt.solve(problem, tocopt.SolverSettings())
        dt = time.process_time() - c
        iterations += sol.iterations
        cpu += dt
        converged += sol.status is tocopt.Status.CONVERGED
        print(f"{spec['id']:18s} {sol.status.value:15s} t_f {sol.t_final:.6f} s  "
              f"it {sol.iterations:4d}  CPU {dt:6.2f} s  QPs {sol.qp_counts}", flush=True)
    print(f"total: converged {converged}/{len(specs)}, iterations {iterations}, CPU {cpu:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
