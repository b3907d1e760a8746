"""What each start of :mod:`tocopt.multistart.starts` finds on a problem set, and what a portfolio of
them would buy and cost.

Every problem of the set with a best-known t_f (and no knot bounds, as in ``run.py``) is
solved by the default settings, and by each named start alone: ``SolverSettings(starts=
(name,), abandon_after=0)``, so that a start runs to its own end and is never abandoned.
Printed:

- per problem: the default's and each start's gap to the best-known t_f (``*``: not
  converged), iterations and CPU time;
- per start: converged, within 0.1 % of the best-known t_f (and converged), iterations
  median / 90th percentile, CPU total;
- for every portfolio of up to ``--size`` of the starts: the share of problems where some
  member converged within 0.1 % (the best converged member is what a portfolio keeps), and
  its CPU: the members' sum, as the per-problem median of its ratio to the default's and
  of its ratio to IPOPT's (``--ipopt-times`` as in ``run.py``). A portfolio here is the
  members run to their ends, each from its start: the solver's own portfolio
  (``SolverSettings.starts``) also abandons and restarts, so its figures differ a little.

    nice -n 19 python benchmarks/suite/portfolio.py [--jobs 2] [--holdout | --set DIR]
        [--starts paper bang-bang random:1 random:2 random:3] [--size 3]
        [--ipopt-times FILE] [--out FILE] [--only ID ...]

The ``interpolated`` start is not in the default list: from it most moves creep to the
iteration limit (on two suite moves, 256 and 451 iterations against 14-24 from the
others), which makes a run of the set long.

Results go to ``--out`` (JSON, default ``portfolio.json`` beside the set's
``results/``); ``--resume`` keeps the rows already there.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import WITHIN, ipopt_entry  # noqa: E402
from suite import (  # noqa: E402
    add_set_options, build, load_problems, load_reference, problem_set, write_json,
)

DEFAULT = "default"


def solve_one(spec: dict, start: str) -> dict:
    """One problem with the default settings (``start == DEFAULT``) or one start alone."""
    import tocopt

    _robot, problem, _qb, _vl = build(spec)
    settings = (tocopt.SolverSettings() if start == DEFAULT
                else tocopt.SolverSettings(starts=(start,), abandon_after=0))
    c = time.process_time()
    try:
        sol = tocopt.solve(problem, settings)
    except Exception as exc:  # a crash is a result too: reported, not hidden
        return dict(id=spec["id"], start=start, t_final=float("nan"), status="crashed",
                    iterations=0, cpu=time.process_time() - c,
                    error=f"{type(exc).__name__}: {exc}")
    return dict(id=spec["id"], start=start, t_final=float(sol.t_final),
                status=sol.status.value, iterations=int(sol.iterations),
                cpu=time.process_time() - c)


def _warm_up() -> None:
    """Worker initialiser: the one-time costs of the imports and of a first solve stay out
    of the first problem's CPU (a short solve of the 2-DOF example)."""
    import tocopt
    from tocopt.problem.paper_cases import example_problem

    tocopt.solve(example_problem("2dof"), tocopt.SolverSettings(max_iterations=3))


def _job(args):
    spec, starts = args
    return [solve_one(spec, s) for s in starts]


def within(row: dict, best: float) -> bool:
    """Converged, and within 0.1 % of the best-known t_f (below counts as within)."""
    return row["status"] == "converged" and (row["t_final"] - best) / best <= WITHIN


def portfolio_figures(rows: dict, members: tuple, pids: list, refs: dict,
                      ipopt: dict) -> dict:
    """The portfolio of ``members`` run to their ends: share within, CPU ratios.

    ``rows[(pid, start)]`` are the solves; the portfolio keeps the best converged member.
    """
    hits, ratio_default, ratio_ipopt, cpu = 0, [], [], 0.0
    for pid in pids:
        best = refs[pid]["t_final"]
        rs = [rows[pid, s] for s in members]
        hits += any(within(r, best) for r in rs)
        c = sum(r["cpu"] for r in rs)
        cpu += c
        ratio_default.append(c / max(rows[pid, DEFAULT]["cpu"], 1e-9))
        if pid in ipopt:
            ratio_ipopt.append(c / max(ipopt[pid], 1e-9))
    return dict(members=list(members), within=hits, n=len(pids), cpu_total=cpu,
                ratio_default_median=float(np.median(ratio_default)),
                ratio_ipopt_median=float(np.median(ratio_ipopt)) if ratio_ipopt else float("nan"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", nargs="+",
                    default=["paper", "bang-bang", "random:1", "random:2", "random:3"])
    ap.add_argument("--size", type=int, default=3, help="largest portfolio tabulated")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--only", nargs="*", help="these problem ids")
    add_set_options(ap)
    ap.add_argument("--ipopt-times", metavar="FILE",
                    help="IPOPT's runs from FILE instead of reference.json (see run.py)")
    ap.add_argument("--out", default=None, help="results JSON (default portfolio.json in "
                                                "the set's results/)")
    ap.add_argument("--resume", action="store_true", help="keep the rows already in --out")
    args = ap.parse_args(argv)
    from tocopt.multistart import starts as gen

    gen.check_spec(tuple(args.starts))
    problems_path, reference_path = problem_set(args.holdout, args.set)
    out = Path(args.out) if args.out else problems_path.parent / "results" / "portfolio.json"
    problems = load_problems(problems_path)
    refs = load_reference(reference_path)
    timing = load_reference(Path(args.ipopt_times)) if args.ipopt_times else refs
    if args.only:
        problems = [p for p in problems if p["id"] in args.only]
    problems = [p for p in problems if not p.get("limits") and p["id"] in refs]
    pids = [p["id"] for p in problems]
    ipopt = {pid: ipopt_entry(timing[pid])["cpu"] for pid in pids if pid in timing}
    names = [DEFAULT] + list(args.starts)

    rows: dict = {}
    if args.resume and out.is_file():
        for r in json.loads(out.read_text())["rows"]:
            rows[r["id"], r["start"]] = r

    def save():  # write_json makes the folder and writes atomically
        write_json(out, {"starts": names, "rows": list(rows.values())})

    todo = [(p, [s for s in names if (p["id"], s) not in rows]) for p in problems]
    todo = [(p, ss) for p, ss in todo if ss]
    print(f"# {len(pids)} problems, solvers: {', '.join(names)}; "
          f"{sum(len(ss) for _, ss in todo)} solves to run", flush=True)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs), initializer=_warm_up) as pool:
        for result in pool.map(_job, todo):
            for r in result:
                rows[r["id"], r["start"]] = r
            save()

    print("\n## Per problem: gap to the best-known t_f (* not converged), iterations, CPU s")
    print(f"{'problem':30s}" + "".join(f" | {s[:12]:>12s} {'it':>4s} {'cpu':>5s}" for s in names))
    for pid in pids:
        best = refs[pid]["t_final"]
        text = f"{pid:30s}"
        for s in names:
            r = rows[pid, s]
            g = 100 * (r["t_final"] - best) / best
            mark = " " if r["status"] == "converged" else "*"
            text += f" | {g:+11.3f}{mark} {r['iterations']:4d} {r['cpu']:5.1f}"
        print(text)

    print("\n## Per solver")
    for s in names:
        rs = [rows[pid, s] for pid in pids]
        its = [r["iterations"] for r in rs]
        conv = sum(r["status"] == "converged" for r in rs)
        hit = sum(within(rows[pid, s], refs[pid]["t_final"]) for pid in pids)
        print(f"{s:14s} converged {conv}/{len(pids)}, within 0.1 % {hit}/{len(pids)}, "
              f"iterations median {np.median(its):.0f} / 90th pct {np.percentile(its, 90):.0f}, "
              f"CPU total {sum(r['cpu'] for r in rs):.1f} s")

    print(f"\n## Portfolios of up to {args.size} starts, run to their ends (the best converged "
          f"member kept); CPU = the members' sum")
    d = portfolio_figures(rows, (DEFAULT,), pids, refs, ipopt)
    table = [d]
    for k in range(1, args.size + 1):
        for members in itertools.combinations(args.starts, k):
            table.append(portfolio_figures(rows, members, pids, refs, ipopt))
    table.sort(key=lambda f: (-f["within"], f["cpu_total"]))
    print(f"{'portfolio':44s} {'within':>8s} {'CPU s':>7s} {'/ default':>9s} {'/ IPOPT':>8s}")
    for f in table:
        print(f"{' + '.join(f['members']):44s} {f['within']:3d}/{f['n']:<4d} "
              f"{f['cpu_total']:7.1f} {f['ratio_default_median']:9.2f} "
              f"{f['ratio_ipopt_median']:8.3f}")
    write_json(out, {"starts": names, "rows": list(rows.values()), "portfolios": table})
    print(f"\nrows and portfolios: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
