"""The constrained Gauss-Newton QPs of the UR5 and Panda moves of ``benchmarks/limits.py``,
recorded once and solved again by this checkout's interior point and by another
revision's, alternated QP by QP in one process.

A change to :mod:`tocopt.solver.steps.interior_point` is judged here on exactly the QPs
the solver meets, without the noise of whole solves: per move the CPU time of each
revision's ``solve_qp`` on the same inputs (two rounds, the order swapped in the second),
how many QPs each certifies, and the largest difference of the answers. The QPs are
recorded with this checkout's solver (every QP with rows that the Gauss-Newton step
hands to the interior point).

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/qp_replay.py REV [--moves ur5 panda]``
(REV: the revision whose ``interior_point.py`` is compared, e.g. ``main``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time

import numpy as np

from limits import cases  # benchmarks/ is sys.path[0] when run as a script
from revisions import module_at

import tocopt
import tocopt.solver.steps.gauss_newton as gauss_newton
from tocopt.solver.steps import interior_point


def record(problem, max_iterations):
    """The (args, kwargs) of every solve_qp call of the Gauss-Newton steps of one solve."""
    calls = []
    solve = gauss_newton.solve_qp

    def recording(*args, **kwargs):
        calls.append((args, kwargs))
        return solve(*args, **kwargs)

    gauss_newton.solve_qp = recording
    try:
        tocopt.solve(problem, tocopt.SolverSettings(max_iterations=max_iterations))
    finally:
        gauss_newton.solve_qp = solve
    return calls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revision", help="the revision to compare this checkout's interior point with")
    ap.add_argument("--moves", nargs="+", default=["ur5", "panda"], choices=["ur5", "panda"])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="tocopt-qp-replay-") as tmp:
        other = module_at(args.revision, "src/tocopt/solver/steps/interior_point.py", tmp, "interior_point_other")
        solvers = {args.revision: other.solve_qp, "this checkout": interior_point.solve_qp}
        for name in args.moves:
            problem, its = cases()[name]
            calls = record(problem, its)
            cpu = dict.fromkeys(solvers, 0.0)
            certified = dict.fromkeys(solvers, 0)
            diff = 0.0
            for rnd in range(2):
                order = list(solvers) if rnd == 0 else list(solvers)[::-1]
                for a, kw in calls:
                    xs = {}
                    for label in order:
                        c = time.process_time()
                        res = solvers[label](*a, **kw)
                        cpu[label] += time.process_time() - c
                        certified[label] += res.certified
                        xs[label] = res.x
                    x0, x1 = xs.values()
                    diff = max(diff, float(np.abs(x0 - x1).max() / max(np.abs(x0).max(), 1e-300)))
            ref = cpu[args.revision]
            print(f"{name}: {len(calls)} QPs x 2 rounds")
            for label in solvers:
                print(f"  {label:14s} CPU {cpu[label]:7.3f} s ({cpu[label] / ref:.3f} of "
                      f"{args.revision}'s), certified {certified[label]} of {2 * len(calls)}")
            print(f"  largest difference of the answers (relative to the largest entry): {diff:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
