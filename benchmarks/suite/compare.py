"""Two revisions of tocopt on the benchmark suite, side by side.

Each revision is checked out into a temporary git worktree (``.`` is this checkout as it
stands, uncommitted changes included) and solves the suite's problems with the default
settings in a Python process of its own (``PYTHONPATH=<tree>/src``). The two processes
run at the same time, so that the machine's load falls on both alike: on a shared
machine, runs made one after the other differ by 20-50 % in CPU time with the same
iterations. The problems, their best-known t_f and ``suite.build`` are this checkout's.

Printed:
- per problem, where the status, the iterations or t_f (beyond 1e-6 relative) differ:
  each revision's status, gap to the best-known t_f, iterations and CPU seconds;
- per revision: converged, within 0.1 % of the best-known t_f, at the iteration limit,
  the kept start's iterations (median, 90th percentile), CPU total;
- the per-problem ratio of CPU times, B / A (median, 10th and 90th percentiles).

    nice -n 19 python benchmarks/suite/compare.py REV_A REV_B [--only ID ...] [--out FILE]
        [--holdout]            # the holdout set instead of the suite
        [--set DIR]            # the set in DIR (make_suite.py --holdout --seed S --out DIR)

Two processes, one per revision: on a 2-core machine the whole suite takes about as long
as one ``run.py --jobs 2 --skip-paper``. The knot-bounded problems are left out, as in
``run.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

from run import WITHIN, classify, gap, pct, solve_one  # noqa: E402
from suite import (  # noqa: E402
    add_set_options, load_problems, load_reference, problem_set, write_json,
)

#: relative change of t_f that counts as a difference
T_RTOL = 1e-6


def _worker(ids: list[str], holdout: bool = False, where: str | None = None,
            changes: dict | None = None) -> int:
    """Solve the problems ``ids`` in this process, one JSON line each on stdout."""
    specs = {s["id"]: s for s in load_problems(problem_set(holdout, where)[0])}
    for pid in ids:
        try:
            row = solve_one(specs[pid], "default", 0, changes)
        except Exception as exc:  # a crash is a result too: reported, not hidden
            row = dict(id=pid, status="crashed", t_final=float("nan"), iterations=0,
                       cpu=0.0, error=f"{type(exc).__name__}: {exc}")
        print(json.dumps(dict(id=row["id"], status=row["status"], t_final=row["t_final"],
                              iterations=row["iterations"], cpu=row["cpu"])), flush=True)
    return 0


def _totals(rows: dict, ref: dict) -> dict:
    its = [r["iterations"] for r in rows.values()]
    return dict(
        converged=sum(r["status"] == "converged" for r in rows.values()),
        within=sum(r["status"] == "converged"
                   and gap(r["t_final"], ref[i]["t_final"]) <= WITHIN for i, r in rows.items()),
        at_limit=sum(r["status"] == "max_iterations" for r in rows.values()),
        iterations_median=pct(its, 50), iterations_p90=pct(its, 90),
        cpu_total=float(sum(r["cpu"] for r in rows.values())))


def _differs(a: dict, b: dict) -> bool:
    if a["status"] != b["status"] or a["iterations"] != b["iterations"]:
        return True
    ta, tb = a["t_final"], b["t_final"]
    return not (np.isfinite(ta) and np.isfinite(tb) and abs(tb - ta) <= T_RTOL * abs(ta))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revisions", nargs=2, metavar="REV",
                    help="two git revisions (hashes, tags, HEAD), or . for this checkout")
    ap.add_argument("--only", nargs="*", help="these problem ids")
    ap.add_argument("--out", type=Path, help="write both revisions' rows to this JSON file")
    add_set_options(ap)
    ap.add_argument("--settings-a", type=json.loads, default=None, metavar="JSON",
                    help='changes to the default settings for A, e.g. \'{"method": "gn"}\'')
    ap.add_argument("--settings-b", type=json.loads, default=None, metavar="JSON",
                    help="the same for B")
    ap.add_argument("--settings", type=json.loads, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--worker", nargs="*", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.set is not None:
        args.set = str(Path(args.set).resolve())  # the workers run in the checkout
    if args.worker is not None:
        return _worker(args.worker, args.holdout, args.set, args.settings)

    problems_path, reference_path = problem_set(args.holdout, args.set)
    ref = load_reference(reference_path)
    ids = [s["id"] for s in load_problems(problems_path)
           if s["id"] in ref and not s.get("limits") and (not args.only or s["id"] in args.only)]
    if not ids:
        raise SystemExit("no problem with a best-known t_f matches --only")
    # the costliest first, so that neither process idles at the end
    ids.sort(key=lambda i: -ref[i].get("cpu_s", 0.0))
    a_rev, b_rev = args.revisions
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="tocopt-compare-") as tmp:
        trees, added = {}, []
        try:
            for k, rev in enumerate(args.revisions):
                if rev == ".":
                    trees[k] = ROOT
                    continue
                path = Path(tmp) / f"{k}-{rev.replace('/', '_')}"
                subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f",
                                str(path), rev], check=True, capture_output=True)
                trees[k], added = path, added + [path]
            procs = {k: subprocess.Popen(
                [sys.executable, str(Path(__file__).resolve()), ".", ".",
                 *(["--holdout"] if args.holdout else []),
                 *(["--set", args.set] if args.set else []),
                 *(["--settings", json.dumps(c)] if (c := (args.settings_a, args.settings_b)[k])
                   else []),
                 "--worker", *ids],
                env=dict(os.environ, PYTHONPATH=str(tree / "src")), cwd=str(ROOT),
                stdout=subprocess.PIPE, text=True) for k, tree in trees.items()}
            outs = {k: p.communicate()[0] for k, p in procs.items()}
            for k, p in procs.items():
                if p.returncode:
                    raise SystemExit(f"revision {args.revisions[k]}: the worker exited "
                                     f"with {p.returncode}")
        finally:
            for path in added:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(path)], capture_output=True)
    for k, out in outs.items():
        rows[k] = {r["id"]: r for r in map(json.loads, out.strip().splitlines())}
    A, B = rows[0], rows[1]

    print(f"## The suite at {a_rev} (A) and {b_rev} (B), side by side ({len(ids)} problems)")
    print(f"{'problem':24s} | {'A status':15s} {'gap':>8s} {'it':>4s} {'cpu s':>6s} | "
          f"{'B status':15s} {'gap':>8s} {'it':>4s} {'cpu s':>6s}")
    for i in ids:
        if _differs(A[i], B[i]):
            best = ref[i]["t_final"]
            cells = [f"{r['status']:15s} {100 * gap(r['t_final'], best):+7.3f}% "
                     f"{r['iterations']:4d} {r['cpu']:6.2f}" for r in (A[i], B[i])]
            print(f"{i:24s} | {cells[0]} | {cells[1]}")
    for name, rev, R in (("A", a_rev, A), ("B", b_rev, B)):
        t = _totals(R, ref)
        print(f"{name} {rev}: converged {t['converged']}, within 0.1 % {t['within']}, "
              f"at the limit {t['at_limit']}; iterations median {t['iterations_median']:.0f}, "
              f"90th pct {t['iterations_p90']:.0f}; CPU total {t['cpu_total']:.1f} s")
    ratio = [B[i]["cpu"] / A[i]["cpu"] for i in ids if A[i]["cpu"] > 0 and B[i]["cpu"] > 0]
    print(f"CPU B / A per problem: median {pct(ratio, 50):.3f}, 10th pct {pct(ratio, 10):.3f}, "
          f"90th pct {pct(ratio, 90):.3f}")
    misses = {name: sorted(i for i, r in R.items() if classify(r, ref[i]["t_final"]) != "ok")
              for name, R in (("A", A), ("B", B))}
    print(f"misses A: {', '.join(misses['A']) or 'none'}")
    print(f"misses B: {', '.join(misses['B']) or 'none'}")
    if args.out:
        write_json(args.out, dict(revisions=[a_rev, b_rev], A=A, B=B))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
