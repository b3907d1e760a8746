"""Where the default solve's iterations go, problem by problem: each iteration of the
kept start of ``tocopt.solve(problem)`` (``Solution.history``) sorted by its
``IterationRecord``.

- ``CG``: a conjugate-gradient iteration;
- ``GN whole``: a Gauss-Newton step taken whole (alpha = 1);
- ``GN cut``: a Gauss-Newton step the line search shortened (alpha < 1), split into those
  that ended within Newton's reach of the goal (every ``|x_N - x_f|`` at most
  ``NEWTON_REACH`` times the position tolerance, where the Newton step may be tried:
  ``tocopt.solver.steps.newton.newton_due``) and those farther away;
- ``NT``: a Newton step on the Lagrangian.

The moves with knot bounds (``limits``) are left out, as in ``lifted_gn_prototype.py``.

    python benchmarks/suite/iteration_kinds.py [--holdout | --set DIR] [--only ID ...] [--jobs 2]
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from multiprocessing import Pool
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import tocopt  # noqa: E402
import suite  # noqa: E402
from suite import add_set_options, torque_bounded  # noqa: E402
from tocopt.solver.steps.newton import NEWTON_REACH  # noqa: E402

KINDS = ("CG", "GN whole", "GN cut, near", "GN cut, far", "NT")


def kind(record, reach: float) -> str:
    """The column of one ``IterationRecord``; ``reach``: the residual [rad or rad/s] within
    which a cut Gauss-Newton step counts as near the goal."""
    if record.method != "GN":
        return record.method
    if record.alpha >= 1.0:
        return "GN whole"
    return "GN cut, near" if record.residual <= reach else "GN cut, far"


def one(spec: dict) -> tuple[str, str, int, Counter]:
    problem = suite.build(spec)[1]
    settings = tocopt.SolverSettings()
    sol = tocopt.solve(problem, settings)
    reach = NEWTON_REACH * settings.penalty.tol_position
    return spec["id"], sol.status.value, sol.iterations, Counter(kind(h, reach) for h in sol.history)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_options(ap)
    ap.add_argument("--only", nargs="+", default=None)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    specs, ref = torque_bounded(args)
    with Pool(args.jobs) as pool:
        rows = pool.map(one, specs, chunksize=1)
    total: Counter = Counter()
    print(f"{'problem':30s} {'status':10s} {'it':>4s} | " + " | ".join(f"{k:>12s}" for k in KINDS))
    for pid, status, iterations, counts in rows:
        total.update(counts)
        print(f"{pid:30s} {status:10s} {iterations:4d} | "
              + " | ".join(f"{counts.get(k, 0):12d}" for k in KINDS))
    n = sum(total.values())
    print(f"{'all ' + str(len(rows)):30s} {'':10s} {n:4d} | "
          + " | ".join(f"{total.get(k, 0):5d} ({100 * total.get(k, 0) / max(n, 1):3.0f} %)" for k in KINDS))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
