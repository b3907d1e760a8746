"""The path-constraint rows of the UR5 and Panda moves of ``benchmarks/limits.py``
(``ConstraintSet.linearize`` and the Newton differences' ``sample_jacobians``), built
by another revision's ``problem/constraints/base.py`` and by this checkout's, alternated
call by call in one process, at each move's solution.

Printed per move: the working set's size, the median CPU time of ``linearize`` with the
linearisation's kept substep Jacobians, the total CPU time of one difference per interval
along the reuse path of the Newton step, and whether both revisions give the same bytes.

Run: ``OPENBLAS_NUM_THREADS=1 python benchmarks/rows_replay.py REV [--calls 15]``
(REV e.g. ``main``).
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
from tocopt.problem.constraints import ConstraintSet


def alternated(calls, labels, run, T):
    for i in range(calls):
        for lab in (labels if i % 2 == 0 else labels[::-1]):
            c = time.process_time()
            out = run(lab, i)
            T[lab].append(time.process_time() - c)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revision")
    ap.add_argument("--calls", type=int, default=15)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="tocopt-rows-replay-") as tmp:
        other = module_at(args.revision, "src/tocopt/problem/constraints/base.py", tmp, "constraints_base_other")
        for name, (problem, its) in cases().items():
            sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=its))
            U, dt = sol.controls, sol.dt
            sets = {args.revision: other.ConstraintSet(problem.constraints()),
                    "this checkout": ConstraintSet(problem.constraints())}
            labels = list(sets)
            keep: dict = {}
            problem.linearize(U, dt, keep=keep)
            cv = sets["this checkout"].evaluate(problem, U, dt)
            T = {lab: [] for lab in labels}
            res = {}

            def lin(lab, i):
                res[lab] = sets[lab].linearize(problem, U, dt, cv, keep["G"])
                return res[lab]

            alternated(args.calls, labels, lin, T)
            same = all(np.array_equal(res[labels[0]].G, res[lab].G) for lab in labels)
            med = {lab: float(np.median(T[lab])) for lab in labels}
            cl = res[labels[0]]
            print(f"{name}: {cl.G.shape[0]} rows; linearize {med[labels[0]] * 1e3:.2f} ms "
                  f"({args.revision}), {med[labels[1]] * 1e3:.2f} ms (this checkout), ratio "
                  f"{med[labels[1]] / med[labels[0]]:.3f}; same bytes: {same}")
            reuse = {lab: {} for lab in labels}
            for lab in labels:
                sets[lab].sample_jacobians(problem, U, dt, cv.S, cl.samples, cl.rows,
                                           final=True, reuse=reuse[lab])
            T = {lab: [] for lab in labels}
            outs = {lab: [] for lab in labels}

            def diff(lab, i):
                Uq = U.copy()
                Uq[i % problem.N, 0] += 1e-6
                outs[lab].append(sets[lab].sample_jacobians(problem, Uq, dt, cv.S, cl.samples,
                                                            cl.rows, final=True,
                                                            reuse=reuse[lab]))

            alternated(2 * problem.N, labels, diff, T)
            same = all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
                       for a, b in zip(outs[labels[0]], outs[labels[1]]))
            tot = {lab: sum(T[lab]) for lab in labels}
            print(f"  {2 * problem.N} Newton differences: {tot[labels[0]]:.3f} s "
                  f"({args.revision}), {tot[labels[1]]:.3f} s (this checkout), ratio "
                  f"{tot[labels[1]] / tot[labels[0]]:.3f}; same bytes: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
