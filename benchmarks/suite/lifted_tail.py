"""How ``method="lifted"`` spends its iterations on one suite move: the step size, the
share of whole steps (alpha 1), t_f and the largest defect or goal residual, per band of
iterations.

``--floor F`` replaces the curvature floor of the step QP
(``tocopt.solver.lifted.run.CURVATURE_FLOOR``, 1e-3) for this run, to see what the
proximal term does to the end of a solve.

    python benchmarks/suite/lifted_tail.py planar3-friction-01 [--floor 1e-6]

Figures: ``benchmarks/notes/2026-12-24-ipopt-start.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import tocopt  # noqa: E402
import tocopt.solver.lifted.run as lifted_run  # noqa: E402
import suite  # noqa: E402

BANDS = (0, 10, 50, 100, 200, 300, 400, 500)


def bands(history, edges=BANDS) -> list[dict]:
    """Per band [lo, hi) of iterations: the median alpha, the share of whole steps, the
    median step norm, and t_f and the residual at the band's last iteration."""
    alpha = np.array([h.alpha for h in history])
    step = np.array([h.step for h in history])
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        if lo >= len(history):
            break
        last = history[min(hi, len(history)) - 1]
        out.append(dict(lo=lo, hi=hi, alpha=float(np.median(alpha[lo:hi])),
                        whole=float(np.mean(alpha[lo:hi] == 1.0)),
                        step=float(np.median(step[lo:hi])), t_final=last.t_final,
                        residual=last.residual))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", help="a suite problem id")
    ap.add_argument("--floor", type=float, default=None)
    args = ap.parse_args()
    spec = next((s for s in suite.load_problems() if s["id"] == args.problem), None)
    if spec is None:
        print(f"no suite problem {args.problem!r}")
        return 2
    if args.floor is not None:
        lifted_run.CURVATURE_FLOOR = args.floor
    best = suite.load_reference()[args.problem]["t_final"]
    problem = suite.build(spec)[1]
    c = time.process_time()
    sol = tocopt.solve(problem, tocopt.SolverSettings(method="lifted"))
    print(f"{args.problem}: {sol.status.value}, {sol.iterations} iterations, "
          f"{100 * (sol.t_final / best - 1):+.4f} % of the best-known t_f, "
          f"CPU {time.process_time() - c:.1f} s")
    for b in bands(sol.history):
        print(f"  iterations {b['lo']:3d}-{b['hi']:3d}: alpha median {b['alpha']:.3g}, whole "
              f"{b['whole']:.2f}, step median {b['step']:.2e}; then t_f {b['t_final']:.7f} s, "
              f"residual {b['residual']:.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
