"""Several starts one after another, and at once in processes of their own (``workers``).

Each torque-bounded problem of the benchmark suite (``benchmarks/suite/problems.json``)
is solved with ``SolverSettings(starts=K)`` twice: ``workers=1`` (inline) and
``workers=K`` (one forked process per start, :mod:`tocopt.multistart.pool`), in alternating
order so that a drift in the machine's load falls on both. Printed per problem and in
all: the wall-time ratio parallel / inline, the CPU ratio (this process and its
children), and whether the two answers agree (the kept t_f, and every start's record).
The runs are the same; the Gauss-Newton QP's proxsuite fallback is repeatable only to
~1e-9 from one process to another (``tocopt.solver.steps.gauss_newton._aligned``), so a long
run may end a little apart.

    python benchmarks/parallel_starts.py [--starts 2] [--only ID ...] [--holdout | --set DIR]

Run it on an otherwise idle machine with at least K cores: the ratio is what the free
cores buy.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "suite"))

import suite  # noqa: E402

import tocopt  # noqa: E402


def _cpu() -> float:
    """CPU seconds of this process and of its children that have been waited for."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _timed(problem, settings):
    w0, c0 = time.perf_counter(), _cpu()
    sol = tocopt.solve(problem, settings)
    return sol, time.perf_counter() - w0, _cpu() - c0


def _records(sol):
    return [(r.name, r.status.value, r.iterations, r.abandoned) for r in sol.starts]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--only", nargs="+", default=None, metavar="ID")
    suite.add_set_options(ap)
    args = ap.parse_args(argv)
    problems_file, _ = suite.problem_set(args.holdout, args.set)
    specs = [s for s in suite.load_problems(problems_file) if not s.get("limits")]
    if args.only:
        specs = [s for s in specs if s["id"] in args.only]
    k = args.starts
    print(f"starts={k}: workers=1 against workers={k}, {len(specs)} problems")
    print(f"{'problem':30s} {'wall 1':>7s} {'wall K':>7s} {'ratio':>6s} {'cpu ratio':>9s}  same")
    rows = []
    for i, spec in enumerate(specs):
        _, problem, _, _ = suite.build(spec)
        inline = tocopt.SolverSettings(starts=k, workers=1)
        parallel = tocopt.SolverSettings(starts=k, workers=k)
        order = [("1", inline), ("K", parallel)]
        if i % 2:
            order.reverse()
        out = {name: _timed(problem, s) for name, s in order}
        (a, wa, ca), (b, wb, cb) = out["1"], out["K"]
        same_t = a.t_final == b.t_final
        near_t = abs(a.t_final - b.t_final) <= 1e-9 * a.t_final
        same_runs = _records(a) == _records(b)
        rows.append((wb / wa, cb / ca, same_t, near_t, same_runs))
        print(f"{spec['id']:30s} {wa:7.2f} {wb:7.2f} {wb / wa:6.2f} {cb / ca:9.2f}  "
              f"t_f {'=' if same_t else ('~' if near_t else 'DIFFERS')}"
              f"{'' if same_t else f' ({b.t_final / a.t_final - 1:+.1e})'} "
              f"runs {'=' if same_runs else 'DIFFER'}", flush=True)
    ratio = np.array([r[0] for r in rows])
    cpu = np.array([r[1] for r in rows])
    print(f"\nwall ratio workers={k} / workers=1: median {np.median(ratio):.2f}, "
          f"10th pct {np.percentile(ratio, 10):.2f}, 90th pct {np.percentile(ratio, 90):.2f}")
    print(f"CPU ratio: median {np.median(cpu):.2f}")
    print(f"kept t_f identical on {sum(r[2] for r in rows)} of {len(rows)}, within 1e-9 on "
          f"{sum(r[3] for r in rows)}; every start's status, iterations and abandonment the "
          f"same on {sum(r[4] for r in rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
