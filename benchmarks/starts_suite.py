"""The benchmark suite (``benchmarks/suite/``) solved with one start and with two.

For every problem of ``benchmarks/suite/problems.json`` that has a best-known t_f in
``reference.json`` (and no joint limits), tocopt solves it with ``starts=1`` (the paper's
start, the default) and ``starts=2`` (paper and bang-bang; paper and random:1 before
the count's order changed, when the README's figures were taken), at most ``--max-iterations``
each, and prints per problem the status, the gap to the best-known t_f, the kept start's
iterations and the wall time; then the share converged and within 0.1 % for each, and
the total wall time (the cost of the second start). Needs the suite's files
(``benchmarks/suite/suite.py``, ``problems.json``, ``reference.json``, its robots).

Run: ``python benchmarks/starts_suite.py [--max-iterations 200]``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

SUITE = Path(__file__).resolve().parent / "suite"
sys.path.insert(0, str(SUITE))

import tocopt  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-iterations", type=int, default=200)
    args = ap.parse_args()
    try:
        from suite import build, load_problems, load_reference
    except ImportError:
        print(f"needs the benchmark suite in {SUITE}; skipping")
        return
    ref = load_reference()
    settings = tocopt.SolverSettings(max_iterations=args.max_iterations)
    rows = []
    for spec in load_problems():
        pid = spec["id"]
        if pid not in ref or spec.get("limits"):
            continue
        best = ref[pid]["t_final"]
        _, problem, _, _ = build(spec)
        out = []
        for k in (1, 2):
            t = time.perf_counter()
            s = tocopt.solve(problem, settings, starts=k)
            wall = time.perf_counter() - t
            ok = s.converged and s.t_final <= best * (1 + 1e-3)
            out.append((k, s.status.value, s.t_final / best - 1, s.iterations, wall, ok))
        rows.append(out)
        print(pid, " | ".join(f"starts={k} {st} {100 * g:+.2f} % it {it} {w:.1f} s "
                              f"{'OK' if ok else '--'}" for k, st, g, it, w, ok in out),
              flush=True)
    for i, k in enumerate((1, 2)):
        print(f"starts={k}: converged and within 0.1 % {sum(r[i][5] for r in rows)}/{len(rows)}, "
              f"converged {sum(r[i][1] == 'converged' for r in rows)}/{len(rows)}, "
              f"total wall {sum(r[i][4] for r in rows):.0f} s")


if __name__ == "__main__":
    main()
