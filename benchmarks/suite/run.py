"""Run the benchmark suite: tocopt (default settings and the paper preset) against the
best-known optima of ``reference.json``.

For every problem of ``problems.json`` with a reference, tocopt solves it from its own
start with ``SolverSettings()`` and with ``SolverSettings.paper(max_iterations=CAP)``
(the paper preset's 42-rollout line search makes it slow; ``--paper-cap``, default 30
iterations). Printed:

- per problem: t_f and its gap to the best-known t_f, status, iterations, CPU time and
  its ratio to IPOPT's (IPOPT's single solve from the ``interpolated`` start, recorded by
  make_reference.py);
- per solver: the share converged, the share within 0.1 % of the best-known t_f (below it
  counts as within), iterations (median, 90th percentile, max: the kept start's, and
  over all starts where a start was abandoned for a restart), wall and CPU time, the
  per-problem time ratio to IPOPT (median, 90th percentile);
- how the misses fail: at the iteration limit, stalled or unreachable, or converged at a
  local optimum above the best-known t_f.

Times are CPU seconds of the solving process (``time.process_time``), since the machine
is shared; wall seconds are printed beside them. A Dolan-More performance profile (PNG)
of tocopt default, the paper preset and IPOPT is written, with success meaning within
0.1 % of the best-known t_f (and, for tocopt, status ``converged``; for IPOPT, its
success status), cost the CPU time. Results go to ``--out`` (``results.json``,
``profile.png``).

    nice -n 19 python benchmarks/suite/run.py [--only ID ...] [--jobs 2] [--skip-paper]
        [--ipopt-times FILE] [--holdout | --set DIR]

``--holdout`` runs the holdout set instead (``holdout/problems.json`` against
``holdout/reference.json``, results to ``holdout/results``): problems drawn like the
suite's random groups from another seed, for checking that what a change did on the suite
carries over. ``--set DIR`` runs the set in DIR instead (``DIR/problems.json`` against
``DIR/reference.json``, results to ``DIR/results``): a fresh draw made by
``make_suite.py --holdout --seed S --out DIR`` and ``make_reference.py --problems``.

IPOPT's times in ``reference.json`` are those of the machine that made it (its
``machine`` entry). On another machine the ratios mean little: re-time IPOPT's
``interpolated`` start there with ``make_reference.py --starts interpolated --force
--output FILE`` (the best-known t_f stays that of ``reference.json``) and pass
``--ipopt-times FILE``.

Problems with ``limits`` (knot-bounded) are not run here: their IPOPT optima are in
``benchmarks/results/limits_ipopt.json``, and ``benchmarks/limits.py`` compares tocopt's
constrained solves with them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from suite import (  # noqa: E402
    add_set_options, build, load_problems, load_reference, problem_set, write_json,
)

WITHIN = 1e-3  # 0.1 %
IPOPT_START = "interpolated"


def settings_with(base, changes: dict | None):
    """``base`` (a SolverSettings) with ``changes``: field -> value, a dict for a nested field."""
    if not changes:
        return base
    fields = {}
    for key, value in changes.items():
        old = getattr(base, key)
        fields[key] = (dataclasses.replace(old, **value) if isinstance(value, dict)
                       and dataclasses.is_dataclass(old) else value)
    return base.replace(**fields)


def solve_one(spec: dict, solver: str, paper_cap: int, changes: dict | None = None) -> dict:
    """Solve one problem with one tocopt configuration, in this process.

    ``changes`` (JSON-like: field -> value, a dict for a nested field) alter the default
    settings, e.g. ``{"method": "gn"}`` or ``{"gauss_newton": {"eps": 1e-6}}``.
    """
    import tocopt

    _robot, problem, _qb, _vl = build(spec)
    settings = (settings_with(tocopt.SolverSettings(), changes) if solver == "default"
                else tocopt.SolverSettings.paper(max_iterations=paper_cap))
    t, c = time.perf_counter(), time.process_time()
    sol = tocopt.solve(problem, settings)
    wall, cpu = time.perf_counter() - t, time.process_time() - c
    return dict(id=spec["id"], solver=solver, t_final=float(sol.t_final), dt=float(sol.dt),
                status=sol.status.value, iterations=int(sol.iterations), wall=wall, cpu=cpu,
                final_state_error=float(sol.final_state_error.max),
                # every start's iterations (an abandoned start and its restart both count)
                iterations_all=int(sum(r.iterations for r in sol.starts) or sol.iterations),
                starts=[r.to_dict() for r in sol.starts])


def _job(args):
    spec, solver, cap, changes = args
    try:
        return solve_one(spec, solver, cap, changes)
    except Exception as exc:  # a crash is a result too: reported, not hidden
        return dict(id=spec["id"], solver=solver, t_final=float("nan"), status="crashed",
                    iterations=0, wall=0.0, cpu=0.0, error=f"{type(exc).__name__}: {exc}")


def _problem_job(args):
    spec, solvers, cap, changes = args
    return [_job((spec, s, cap, changes)) for s in solvers]


def ipopt_entry(ref: dict) -> dict:
    """IPOPT as one solver of the comparison: its single run from IPOPT_START."""
    run = next((r for r in ref["runs"] if r["start"] == IPOPT_START), None)
    if run is None:
        run = min(ref["runs"], key=lambda r: r["t_final"])
    return dict(t_final=run["t_final"], status=run["status"], iterations=run["iterations"],
                wall=run["wall"], cpu=run.get("cpu", run["wall"]),
                ok=bool(run["success"]))


def gap(t, best):
    return (t - best) / best


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


def classify(r: dict, best: float) -> str:
    if r["status"] != "converged":
        return r["status"]
    g = gap(r["t_final"], best)
    if g > WITHIN:
        return f"local optimum +{100 * g:.2f} %"
    return "ok"


def profile_png(path: Path, costs: dict, labels: list) -> None:
    """Dolan-More performance profile: share of problems a solver solves within a factor
    tau of the best solver's cost on that problem."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    C = np.array([costs[s] for s in labels], dtype=float)  # (solvers, problems), inf = fail
    best = np.min(C, axis=0)
    solved = np.isfinite(best)
    R = np.where(np.isfinite(C) & solved, C / np.where(solved, best, 1.0), np.inf)
    finite = R[np.isfinite(R)]
    tmax = max(2.0, float(finite.max()) * 1.5) if finite.size else 2.0
    taus = np.logspace(0, np.log10(tmax), 400)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    n = C.shape[1]
    for label, r in zip(labels, R):
        ax.step(taus, [(r <= t).sum() / n for t in taus], where="post", label=label)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("tau: CPU time / best solver's CPU time on the problem")
    ax.set_ylabel("share of problems solved within tau")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"Performance profile, {n} problems (solved: within 0.1 % of best-known t_f)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    from tocopt.io.atomic import atomic_write

    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110), binary=True)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="these problem ids")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--skip-paper", action="store_true", help="tocopt default settings only")
    ap.add_argument("--paper-cap", type=int, default=30,
                    help="max_iterations of the paper preset (default 30)")
    ap.add_argument("--resume", action="store_true",
                    help="keep the problems already in --out/results.json (same paper cap)")
    ap.add_argument("--out", default=None,
                    help="results directory (default results/, holdout/results/ with --holdout)")
    add_set_options(ap)
    ap.add_argument("--ipopt-times", metavar="FILE",
                    help="IPOPT's runs from FILE instead of reference.json (the best-known "
                         "t_f stays): a re-timing on this machine by make_reference.py "
                         "--starts interpolated --force --output FILE")
    ap.add_argument("--settings", type=json.loads, default=None, metavar="JSON",
                    help='changes to the default settings, e.g. \'{"method": "gn"}\' or '
                         '\'{"gauss_newton": {"eps": 1e-6}}\'')
    args = ap.parse_args(argv)
    import tocopt

    problems_path, reference_path = problem_set(args.holdout, args.set)
    if args.out is None:
        args.out = str(problems_path.parent / "results")
    problems = load_problems(problems_path)
    refs = load_reference(reference_path)
    ipopt_source = "make_reference.py's run"
    if args.ipopt_times:
        timing = load_reference(Path(args.ipopt_times))
        # the time ratios only mean something against IPOPT timed on the same machine
        refs = {pid: (dict(ref, runs=timing[pid]["runs"]) if pid in timing else ref)
                for pid, ref in refs.items()}
    if args.only:
        unknown = set(args.only) - {p["id"] for p in problems}
        if unknown:
            raise SystemExit(f"unknown problem ids: {sorted(unknown)}")
        problems = [p for p in problems if p["id"] in args.only]
    skipped_limits = [p["id"] for p in problems if p.get("limits")]
    no_ref = [p["id"] for p in problems if not p.get("limits") and p["id"] not in refs]
    problems = [p for p in problems if not p.get("limits") and p["id"] in refs]
    if args.ipopt_times:
        # a ratio to a time from another machine would be mixed in silently otherwise
        recorded = [p["id"] for p in problems if p["id"] not in timing]
        ipopt_source = (f"re-timed in {args.ipopt_times} on {len(problems) - len(recorded)} "
                        f"of {len(problems)} problems"
                        + (f"; recorded times for {', '.join(recorded)}" if recorded else ""))
    solvers = ["default"] + ([] if args.skip_paper else ["paper"])
    name = (f"set {args.set}" if args.set else "holdout set" if args.holdout else "suite")
    print(f"# tocopt benchmark {name}: {len(problems)} "
          f"problems with a best-known t_f "
          f"(tocopt {getattr(tocopt, '__version__', '?')}, solvers: {', '.join(solvers)}"
          f"{'' if args.skip_paper else f'; paper preset capped at {args.paper_cap} iterations'})")
    if skipped_limits:
        print(f"skipped, knot-bounded (see benchmarks/limits.py): {', '.join(skipped_limits)}")
    if no_ref:
        print(f"skipped, no reference yet: {', '.join(no_ref)}")
    if not problems:
        return 0

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    previous = {}
    if args.resume and (out / "results.json").is_file():
        old = json.loads((out / "results.json").read_text())
        if old.get("paper_cap") == args.paper_cap:
            previous = {(r["id"], r["solver"]): r for r in old["results"]}
    by = dict(previous)

    print("\n## Per problem, as they finish (gap = t_f / best-known - 1; ratio = CPU time / "
          "IPOPT's)")
    head = f"{'problem':26s} {'best t_f':>9s} {'ipopt s':>7s}"
    for s in solvers:
        head += f" | {s:>7s} {'gap':>8s} {'it':>4s} {'cpu s':>6s} {'ratio':>6s} {'status':<16s}"
    print(head, flush=True)

    def line(p):
        ref = refs[p["id"]]
        best = ref["t_final"]
        ip = ipopt_entry(ref)
        text = f"{p['id']:26s} {best:9.5f} {ip['cpu']:7.1f}"
        for s in solvers:
            r = by[p["id"], s]
            g = gap(r["t_final"], best)
            text += (f" | {r['t_final']:7.4f} {100 * g:+7.2f}% {r['iterations']:4d} "
                     f"{r['cpu']:6.2f} {r['cpu'] / ip['cpu']:6.3f} {classify(r, best):<16s}")
        return text

    def save():
        write_json(out / "results.json", dict(paper_cap=args.paper_cap, results=list(by.values())))

    todo = [p for p in problems if any((p["id"], s) not in by for s in solvers)]
    for p in problems:
        if p not in todo:
            print(line(p), flush=True)
    tasks = [(p, solvers, args.paper_cap, args.settings) for p in todo]
    t0 = time.perf_counter()
    if args.jobs > 1:
        pool = ProcessPoolExecutor(max_workers=args.jobs)
        finished = pool.map(_problem_job, tasks)
    else:
        pool = None
        finished = map(_problem_job, tasks)
    try:
        for p, rs in zip(todo, finished):
            for r in rs:
                by[r["id"], r["solver"]] = r
            save()  # resumable: each problem is kept as it finishes
            print(line(p), flush=True)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    elapsed = time.perf_counter() - t0
    results = [by[p["id"], s] for p in problems for s in solvers]

    # ---- per solver
    print(f"\n## Summary ({len(problems)} problems)")
    summary = {}
    costs = {}
    ipopt_ok = []
    ipopt_cost = []
    for p in problems:
        ref = refs[p["id"]]
        ip = ipopt_entry(ref)
        ok = ip["ok"] and gap(ip["t_final"], ref["t_final"]) <= WITHIN
        ipopt_ok.append(ok)
        ipopt_cost.append(ip["cpu"] if ok else np.inf)
    costs[f"IPOPT (from '{IPOPT_START}')"] = ipopt_cost
    for s in solvers:
        rs = [by[p["id"], s] for p in problems]
        best = [refs[p["id"]]["t_final"] for p in problems]
        conv = np.array([r["status"] == "converged" for r in rs])
        within = np.array([gap(r["t_final"], b) <= WITHIN for r, b in zip(rs, best)])
        its = np.array([r["iterations"] for r in rs])
        its_all = np.array([r.get("iterations_all", r["iterations"]) for r in rs])
        restarted = sum(1 for r in rs if any(x.get("abandoned") for x in r.get("starts", ())))
        cpu = np.array([r["cpu"] for r in rs])
        wall = np.array([r["wall"] for r in rs])
        ratio = np.array([r["cpu"] / ipopt_entry(refs[p["id"]])["cpu"] for r, p in zip(rs, problems)])
        kinds = {}
        for r, b in zip(rs, best):
            k = classify(r, b)
            k = "local optimum" if k.startswith("local optimum") else k
            if k != "ok":
                kinds[k] = kinds.get(k, 0) + 1
        n = len(rs)
        summary[s] = dict(
            converged=int(conv.sum()), within=int(within.sum()),
            converged_and_within=int((conv & within).sum()), n=n,
            iterations=[float(np.median(its)), pct(its, 90), int(its.max())],
            iterations_all=[float(np.median(its_all)), pct(its_all, 90), int(its_all.max())],
            restarted=restarted,
            cpu_median=float(np.median(cpu)), cpu_total=float(cpu.sum()),
            wall_median=float(np.median(wall)), wall_total=float(wall.sum()),
            ratio_median=float(np.median(ratio)), ratio_p90=pct(ratio, 90),
            misses=kinds,
        )
        label = "tocopt default" if s == "default" else f"tocopt paper preset (cap {args.paper_cap})"
        costs[label] = [r["cpu"] if (c and w) else np.inf for r, c, w in zip(rs, conv, within)]
        m = summary[s]
        print(f"{label}:")
        print(f"  converged {m['converged']}/{n} ({100 * m['converged'] / n:.0f} %); within 0.1 % "
              f"of best-known {m['within']}/{n} ({100 * m['within'] / n:.0f} %); both "
              f"{m['converged_and_within']}/{n}")
        print(f"  iterations median {m['iterations'][0]:.0f}, 90th pct {m['iterations'][1]:.0f}, "
              f"max {m['iterations'][2]} (the kept start's)")
        if m["restarted"]:
            print(f"  restarted after an abandoned start: {m['restarted']}; iterations over all "
                  f"starts median {m['iterations_all'][0]:.0f}, 90th pct "
                  f"{m['iterations_all'][1]:.0f}, max {m['iterations_all'][2]}")
        print(f"  CPU time median {m['cpu_median']:.2f} s, total {m['cpu_total']:.1f} s; wall median "
              f"{m['wall_median']:.2f} s, total {m['wall_total']:.1f} s")
        print(f"  time / IPOPT's per problem: median {m['ratio_median']:.3f}, 90th pct "
              f"{m['ratio_p90']:.3f}")
        print("  misses: " + (", ".join(f"{k} {v}" for k, v in sorted(kinds.items())) or "none"))
    n = len(problems)
    ip_cpu = np.array([ipopt_entry(refs[p["id"]])["cpu"] for p in problems])
    ip_it = np.array([ipopt_entry(refs[p["id"]])["iterations"] for p in problems])
    print(f"IPOPT from '{IPOPT_START}' ({ipopt_source}): within 0.1 % of best-known "
          f"{sum(ipopt_ok)}/{n}; iterations median {np.median(ip_it):.0f}, 90th pct "
          f"{pct(ip_it, 90):.0f}, max {ip_it.max()}; CPU time median {np.median(ip_cpu):.1f} s")
    print(f"\nsuite run took {elapsed:.0f} s wall with {args.jobs} job(s)")

    write_json(out / "results.json", dict(paper_cap=args.paper_cap, ipopt_times=ipopt_source,
                                          summary=summary, results=results))
    profile_png(out / "profile.png", costs, list(costs))
    print(f"written: {out / 'results.json'}, {out / 'profile.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
