"""Lifted Gauss-Newton on the penalised problem, with a filter line search: a measurement
prototype, not a method of tocopt.

The default solver is single shooting: every iterate is a rollout of its controls, and
its Gauss-Newton QP minimises ``N dt + |r + S dp|_Q^2 + eps |dp|^2`` in a trust box. This
prototype keeps that objective, that QP (:class:`tocopt.solver.steps.gauss_newton.GaussNewtonQP`),
the trust box and the continuation of Q, and lifts the node states x_1 .. x_{N-1}:

- each interval is integrated from its own node (``tocopt.solver.lifted.iterate``), so
  the defects ``d_k = F(x_k, u_k, dt) - x_{k+1}`` may be nonzero;
- the QP's residual is the lifted one, ``r + sum_k Phi_{N,k+1} d_k``
  (``tocopt.solver.lifted.condensing.condense``); its S is single shooting's, so a point
  with zero defects gets single shooting's step exactly;
- the nodes move by the linear prediction ``dx_k = Sx_k dp + ex_k``;
- a step is accepted by a filter on the pair (``sum |d_k|``, ``N dt + |r|_Q^2``)
  (Fletcher and Leyffer 2002; the switching rule and the margins of Waechter and Biegler
  2006, with theta_min = 1e-4), with one second-order correction of a rejected full step;
  ``--merit l1`` uses ``N dt + |r|_Q^2 + nu sum |d_k|`` with Armijo backtracking instead
  (nu kept above the largest defect multiplier by ``tocopt.solver.lifted.merit.penalty_parameter``);
- where a step is shorter than 1/64, or the QP predicts no gain while defects remain, the
  nodes are put back on the rollout of the controls (the defects are then zero);
- a Q stage ends where the QP predicts a gain below 1e-8 |J| with every defect below 1e-9;
  Q grows as in the default (``PenaltySettings``) until the fixed-step residual is within
  tolerance.

It ignores path constraints (joint limits, obstacles), so it runs on the benchmark suite's
torque-bounded moves only. After at most ``--lifted-iterations`` iterations the controls
are handed to ``tocopt.solve(problem, initial_guess=(U, dt))`` with the default settings,
whose run checks the answer with DOP853 (and finishes it where the lifted phase did not);
the iterations reported are the sum of both.

    python benchmarks/lifted_gn_prototype.py [--holdout | --set DIR] [--only ID ...]
        [--lifted-iterations 40] [--merit filter|l1] [--jobs 2]
        [--reset-after K] [--theta-cap T] [--cut-after C] [--interpolated]
        [--node-radius R] [--handover-near F] [--linearize-full-step]

(the options on the last two lines are variants the notes measured; none is kept).

Figures: ``benchmarks/notes/2026-12-24-suite-cpu-and-qps.md`` and
``benchmarks/notes/2026-12-24-lifted-node-radius.md`` (``--node-radius``, ``--handover-near``).
"""

from __future__ import annotations

import argparse
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "suite"))

import tocopt  # noqa: E402
from suite import add_set_options, torque_bounded  # noqa: E402
import suite  # noqa: E402
from tocopt.multistart.starts import make_start  # noqa: E402
from tocopt.solver.lifted.condensing import condense  # noqa: E402
from tocopt.solver.lifted.iterate import evaluate, linearize, rollout_nodes  # noqa: E402
from tocopt.solver.lifted.merit import penalty_parameter  # noqa: E402
from tocopt.solver.lifted.run import interpolated_nodes  # noqa: E402
from tocopt.solver.loop import SolverRun  # noqa: E402
from tocopt.solver.steps.continuation import grown_weights  # noqa: E402

#: a step shorter than this puts the nodes back on the rollout
RESET_BELOW = 1.0 / 64
#: the filter's switching rule asks for an Armijo decrease of f only below this violation
THETA_MIN = 1e-4
GAMMA = 1e-5  # the filter's margins on theta and f
ARMIJO = 1e-4
#: ``--node-radius``: the radius halves to half the step's node move where the step made
#: defects above this share of that move, and doubles where a whole (unshortened) step
#: made defects below NODE_GROW of it
NODE_SHRINK, NODE_GROW, NODE_RADIUS_MAX = 0.5, 0.1, 100.0
#: ``--handover-near``: the largest defect with which the phase hands over near the goal
NEAR_DEFECT = 1e-4


def lifted_phase(problem, max_iterations: int, merit: str = "filter", reset_after: int = 0,
                 theta_cap: float = 0.0, cut_after: int = 0, interpolated: bool = False,
                 linearize_full_step: bool = False, node_radius: float = 0.0,
                 handover_near: float = 0.0, start=None):
    """Run the lifted Gauss-Newton iteration; returns a dict with the controls ``U``,
    ``dt``, ``status`` ('converged', 'max_iterations', 'cut' or 'near'), ``iterations``,
    ``resets``, ``corrections`` and the last point's largest defect. ``reset_after`` > 0: the nodes
    also go back on the rollout when the sum of the defects has not halved in that many
    iterations. ``theta_cap`` > 0: the largest sum of defects the filter accepts (else
    ``1e4 max(1, theta)``). ``cut_after`` > 0: the phase ends ('cut') after that many
    steps in a row shorter than 1. ``interpolated``: start from the ``interpolated``
    start's controls with the nodes on its path (``tocopt.solver.lifted.run.interpolated_nodes``).
    ``linearize_full_step``: the first trial (alpha 1, or the node radius's alpha) is
    linearised at once (it is usually taken), as the default's line search does
    (``linearize_first``); the shorter ones are only rolled out. ``node_radius`` > 0: a
    trust radius on the node steps (max norm over every node state, rad and rad/s),
    starting there: each step starts its line search at ``min(1, radius / |dX|)``, and
    the radius follows the defects the accepted step made beyond the linear prediction
    ``(1 - alpha) d`` (``NODE_SHRINK``, ``NODE_GROW``).
    ``handover_near`` > 0: the phase ends ('near') once every defect is at most
    ``NEAR_DEFECT`` and every goal residual at most ``handover_near`` times its
    tolerance. ``start``: the controls and dt ``(U, dt)`` to start from, the nodes on
    their rollout (instead of the paper's start, or the ``interpolated`` one)."""
    settings = tocopt.SolverSettings()
    run = SolverRun(problem, settings)  # its bounds, trust box, tolerances and QP
    lo, hi, box = run.obj.lower, run.obj.upper, run.tr_box
    N, m, n = problem.N, problem.m, problem.n
    w = settings.penalty.initial_weights(n)
    tol = run.tol
    U, dt = start if start is not None else make_start(
        problem, "interpolated" if interpolated else "paper")
    U, dt = np.array(U, float), float(dt)
    X = interpolated_nodes(problem, dt) if interpolated else rollout_nodes(problem, U, dt)
    L = linearize(problem, U, dt, X)
    status, it, resets, corrections, nu = "max_iterations", 0, 0, 0, 1.0
    filt: list[tuple[float, float]] = []
    mark = (0, 0.0)  # (iteration, sum of defects) the next halving is measured from
    cut = 0  # steps in a row shorter than 1
    radius = float(node_radius)

    def f_of(P):
        return N * P.dt + float(P.residual @ (w * P.residual))

    def theta_of(P):
        return float(np.abs(P.defects).sum())

    def moved(d, dX, a, with_jacobians=False):
        Ut = np.clip(U + a * d[:-1].reshape(N, m), lo[:-1].reshape(N, m), hi[:-1].reshape(N, m))
        dtt = float(np.clip(dt + a * d[-1], lo[-1], hi[-1]))
        Xt = X + a * dX
        Xt[0] = X[0]
        at = (linearize if with_jacobians else evaluate)(problem, Ut, dtt, Xt)
        return Ut, dtt, Xt, at

    def reset(Ut, dtt):
        nonlocal U, dt, X, L, filt, resets, mark
        U, dt = Ut, dtt
        X = rollout_nodes(problem, U, dt)
        L = linearize(problem, U, dt, X)
        filt = []
        resets += 1
        mark = (it, 0.0)

    while it < max_iterations:
        it += 1
        cond = condense(L.A, L.B, L.c, L.defects, L.residual)
        p = np.concatenate((U.ravel(), [dt]))
        lower, upper = np.maximum(lo - p, -box), np.minimum(hi - p, box)
        f0, theta0 = f_of(L), theta_of(L)
        dp = run.qp.step(cond.S, cond.r_lift, w, N, lower, upper, scale=max(1.0, abs(f0)))
        dX = cond.node_steps(dp)
        pred = cond.r_lift + cond.S @ dp
        gain = float(L.residual @ (w * L.residual)) - N * dp[-1] - float(pred @ (w * pred))
        slope = N * dp[-1] + 2.0 * float(L.residual @ (w * (pred - L.residual)))
        if gain <= 1e-8 * max(1.0, abs(f0)):
            if np.abs(L.defects).max(initial=0.0) > 1e-9:
                reset(U, dt)
                continue
            r = np.abs(L.residual)
            if np.all(r <= tol):
                status = "converged"
                break
            w = grown_weights(w, r, tol, settings.penalty)
            filt = []
            continue
        if merit == "l1":
            # the defects' multipliers, Phi_{N,k+1}^T 2W (predicted residual), k = N-2 .. 0
            lam, mults = 2.0 * w * pred, []
            for k in range(N - 1, 0, -1):
                lam = L.A[k].T @ lam
                mults.append(lam)
            nu = penalty_parameter(nu, np.concatenate(mults) if mults else np.zeros(0))
            phi0 = f0 + nu * theta0
            D = slope - nu * theta0

        def acceptable(P, a, commit):
            th, ft = theta_of(P), f_of(P)
            if merit == "l1":
                return ft + nu * th <= phi0 + ARMIJO * a * min(D, 0.0)
            cap = theta_cap if theta_cap > 0 else 1e4 * max(1.0, theta0)
            if th > cap or any(th >= a_ and ft >= b_ for a_, b_ in filt):
                return False
            if theta0 <= THETA_MIN and slope < 0 and (-a * slope) ** 2.3 > theta0 ** 1.1:
                return ft <= f0 + ARMIJO * a * slope  # an f-type step
            ok = th <= (1 - GAMMA) * theta0 or ft <= f0 - GAMMA * theta0
            if ok and commit:
                filt.append(((1 - GAMMA) * theta0, f0 - GAMMA * theta0))
            return ok

        dx_max = float(np.abs(dX).max(initial=0.0))
        a0 = min(1.0, radius / dx_max) if radius > 0 and dx_max > 0 else 1.0
        a, accepted = a0, None
        for _ in range(30):
            trial = moved(dp, dX, a, with_jacobians=linearize_full_step and a == a0)
            if np.all(np.isfinite(trial[3].ends)):
                if acceptable(trial[3], a, commit=True):
                    accepted = trial
                    break
                if a == a0 and merit == "filter":
                    # second-order correction: the same linearisation with the defects the
                    # full step left added to the current ones
                    c2 = condense(L.A, L.B, L.c, L.defects + trial[3].defects, L.residual)
                    d2 = run.qp.step(c2.S, c2.r_lift, w, N, lower, upper, scale=max(1.0, abs(f0)))
                    trial2 = moved(d2, c2.node_steps(d2), 1.0)
                    if np.all(np.isfinite(trial2[3].ends)) and acceptable(trial2[3], 1.0, True):
                        accepted = trial2
                        corrections += 1
                        break
            a *= 0.5
        if accepted is None or a < RESET_BELOW * a0:
            reset(*(accepted[:2] if accepted is not None else (U, dt)))
            continue
        U, dt, X, at = accepted
        if radius > 0:
            made = float(np.abs(at.defects - (1.0 - a) * L.defects).max(initial=0.0))
            moved_by = a * dx_max
            if made > NODE_SHRINK * moved_by:
                radius = max(1e-3, 0.5 * moved_by)
            elif made < NODE_GROW * moved_by and a == a0:
                radius = min(NODE_RADIUS_MAX, 2.0 * radius)
        L = at if at.A is not None else linearize(problem, U, dt, X)
        if handover_near > 0 and float(np.abs(L.defects).max(initial=0.0)) <= NEAR_DEFECT \
                and np.all(np.abs(L.residual) <= handover_near * tol):
            status = "near"
            break
        cut = cut + 1 if a < 1.0 else 0
        if cut_after and cut >= cut_after:
            status = "cut"
            break
        th = float(np.abs(L.defects).sum())
        if th <= 0.5 * mark[1] or th > THETA_MIN and mark[1] <= THETA_MIN:
            mark = (it, th)
        elif reset_after and th > THETA_MIN and it - mark[0] >= reset_after:
            reset(U, dt)
    return dict(U=U, dt=dt, status=status, iterations=it, resets=resets,
                corrections=corrections, defect=float(np.abs(L.defects).max(initial=0.0)))


def one(job):
    (spec, best, k, merit, reset_after, theta_cap, cut_after, interpolated, radius, near,
     full) = job
    problem = suite.build(spec)[1]
    c = time.process_time()
    ph = lifted_phase(problem, k, merit, reset_after=reset_after, theta_cap=theta_cap,
                      cut_after=cut_after, interpolated=interpolated, node_radius=radius,
                      handover_near=near, linearize_full_step=full)
    sol = tocopt.solve(problem, tocopt.SolverSettings(), initial_guess=(ph["U"], ph["dt"]))
    fe = sol.final_state_error
    return dict(id=spec["id"], lifted=ph["status"], lifted_it=ph["iterations"],
                status=sol.status.value, gap=100.0 * (sol.t_final / best - 1.0),
                it=ph["iterations"] + sol.iterations, after=sol.iterations,
                cpu=time.process_time() - c, error=max(fe.position, fe.velocity))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_options(ap)
    ap.add_argument("--only", nargs="+", default=None)
    ap.add_argument("--lifted-iterations", type=int, default=40)
    ap.add_argument("--merit", choices=("filter", "l1"), default="filter")
    ap.add_argument("--reset-after", type=int, default=0, metavar="K",
                    help="put the nodes back on the rollout when the defects have not halved in K iterations")
    ap.add_argument("--theta-cap", type=float, default=0.0, metavar="T",
                    help="the largest sum of defects the filter accepts (0: 1e4 max(1, theta))")
    ap.add_argument("--cut-after", type=int, default=0, metavar="C",
                    help="hand over after C steps in a row shorter than 1")
    ap.add_argument("--interpolated", action="store_true",
                    help="start from the interpolated start, the nodes on its path")
    ap.add_argument("--node-radius", type=float, default=0.0, metavar="R",
                    help="a trust radius on the node steps, starting at R (0: none)")
    ap.add_argument("--handover-near", type=float, default=0.0, metavar="F",
                    help="hand over once the defects are at most NEAR_DEFECT and the goal "
                         "residual at most F times its tolerance (0: after the iterations)")
    ap.add_argument("--linearize-full-step", action="store_true",
                    help="linearise the first trial of each line search at once")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    specs, ref = torque_bounded(args)
    jobs = [(s, ref[s["id"]]["t_final"], args.lifted_iterations, args.merit, args.reset_after,
             args.theta_cap, args.cut_after, args.interpolated, args.node_radius,
             args.handover_near, args.linearize_full_step) for s in specs]
    with Pool(args.jobs) as pool:
        rows = pool.map(one, jobs, chunksize=1)
    for r in rows:
        print(f"{r['id']:32s} lifted {r['lifted']:14s} {r['lifted_it']:3d} | {r['status']:14s} "
              f"{r['gap']:+8.3f}% {r['it']:4d} it ({r['after']:3d} after) {r['cpu']:6.2f} s "
              f"DOP853 {r['error']:.1e}")
    its = np.array([r["it"] for r in rows])
    print(f"{len(rows)} problems: converged {sum(r['status'] == 'converged' for r in rows)}, "
          f"within 0.1 % {sum(r['gap'] <= 0.1 for r in rows)}, the lifted phase converged on "
          f"{sum(r['lifted'] == 'converged' for r in rows)}; iterations median {np.median(its):g}, "
          f"90th pct {np.percentile(its, 90):.0f}; CPU total {sum(r['cpu'] for r in rows):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
