"""Why Gauss-Newton steps are cut to alpha ~ 0.01 late in a solve: J along one step.

Solves a suite problem for a given number of iterations (default settings without the
Newton step on the Lagrangian, ``newton_wait = 0``: this is the diagnosis that led to
it), then at that iterate takes the Gauss-Newton step d of those settings and prints:

- |d|, |S d| and d_dt: how much of the step lies in the null space of S (moves that the
  linearised final state does not see);
- S d against central differences of the rollout (S is exact: the cut is not a bad
  Jacobian);
- J(p + alpha d) - J(p) against the Gauss-Newton model's prediction for a range of alpha,
  and the excess curvature ``(J - model) / alpha^2`` per unit |d|^2: the second derivative
  of x_N along d, weighted by the costate 2 Q r, that the model leaves out. Compare it with
  the QP's eps (the only curvature the model has in the null space).

Run: ``python benchmarks/suite/curvature.py [ID] [--iterations K]``
(default ``ur5-random-04`` at 300 iterations, about half a minute).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from suite import build, load_problems  # noqa: E402

import tocopt  # noqa: E402
from tocopt.solver.loop import SolverRun  # noqa: E402
from tocopt.solver.settings import GaussNewtonSettings  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("id", nargs="?", default="ur5-random-04")
    ap.add_argument("--iterations", type=int, default=300)
    args = ap.parse_args(argv)
    spec = {p["id"]: p for p in load_problems()}[args.id]
    _robot, problem, _qb, _vl = build(spec)
    gn_only = tocopt.SolverSettings(gauss_newton=GaussNewtonSettings(newton_wait=0))
    early = tocopt.solve(problem, gn_only.replace(max_iterations=args.iterations))
    solver = SolverRun(problem, gn_only)
    obj = solver.obj
    p = obj.pack(early.controls, early.dt)
    cur = obj.linearize(p)
    S = cur.lin.final_state_jacobian()
    lower, upper = solver.step_box(p)
    d = solver.qp.step(S, cur.residual, solver.weights, solver.N, lower, upper,
                       scale=abs(cur.J))
    Sd = S @ d
    print(f"{args.id} after {args.iterations} iterations: J {cur.J:.8f}, t_f {early.t_final:.6f} s, "
          f"|r|_inf {np.abs(cur.residual).max():.2e}, Q {solver.weights.max():.0e}, "
          f"eps {solver.settings.gauss_newton.eps:g}")
    print(f"step: |d| {np.linalg.norm(d):.3g}, |S d|_inf {np.abs(Sd).max():.2e}, d_dt {d[-1]:+.2e} s")
    h = 1e-4
    Up, dtp = obj.unpack(p + h * d)
    Um, dtm = obj.unpack(p - h * d)
    fd = (problem.rollout(Up, dtp)[-1] - problem.rollout(Um, dtm)[-1]) / (2 * h)
    print(f"S d against central differences (h = {h:g}): |diff|_inf {np.abs(fd - Sd).max():.1e} "
          f"of |S d|_inf {np.abs(Sd).max():.1e}")
    print(f"{'alpha':>8s} {'J - J(p)':>12s} {'model':>12s} {'excess / alpha^2 |d|^2':>24s}")
    n2 = float(d @ d)
    for a in (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001):
        q = np.clip(p + a * d, obj.lower, obj.upper)
        e = obj.evaluate(q)
        r1 = cur.residual + S @ (q - p)
        model = obj.value_of(float(q[-1]), r1) - cur.J
        print(f"{a:8.3f} {e.J - cur.J:+12.3e} {model:+12.3e} {(e.J - cur.J - model) / (a * a * n2):24.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
