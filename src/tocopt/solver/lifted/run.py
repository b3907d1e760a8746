"""The run of one lifted solve from one start (``SolverSettings(method="lifted")``).

Each iteration linearises every interval at its node, condenses the lifted constraints
(:mod:`tocopt.solver.lifted.condensing`), solves the step QP with the goal as an equality
(:mod:`tocopt.solver.lifted.step_qp`), backtracks on the exact-penalty merit
(:mod:`tocopt.solver.lifted.merit`) and moves controls, dt and nodes together. The QP's
curvature is the Lagrangian's, block by block at the last step's multipliers
(:mod:`tocopt.solver.lifted.hessian`; the floor alone on the first iteration).

The run is converged when the QP step is below :data:`STEP_TOL` (scaled), the defects
and the goal are met to :data:`FEASIBILITY_TOL` with the nodes on the rollout of the
controls (the nodes are re-lifted onto it first if they are not), and the DOP853
re-simulation of the controls is within the penalty settings' tolerances; a failing
DOP853 check halves the RK4 substep (up to ``StoppingSettings.max_refinements``) and the
run goes on. The returned motion is always the plain rollout of the final controls.
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np

from tocopt.errors import InputError
from tocopt.options import QPSolver
from tocopt.solver.lifted.condensing import condense
from tocopt.solver.lifted.hessian import block_hessians, convexified
from tocopt.problem.constraints import ConstraintSet, limits_report
from tocopt.problem.constraints.report import DENSE_POINTS
from tocopt.solver.lifted.iterate import (LiftedIterate, evaluate, linearize, path_violation,
                                          rollout_nodes)
from tocopt.solver.lifted.merit import (ARMIJO, SHRINK, Backtrack, backtrack, merit,
                                        penalty_parameter)
from tocopt.solver.lifted.step_qp import solve_step
from tocopt.solver.settings import SolverSettings
from tocopt.solver.solution import FinalStateError, IterationRecord, Solution, Status

__all__ = ["LiftedRun", "STEP_TOL", "FEASIBILITY_TOL", "MAX_TRIALS", "CURVATURE_FLOOR",
           "interpolated_nodes"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

#: the largest scaled QP step (``|du_k| / u_max``, ``|ddt| / dt``, ``|dx_k|``) of a
#: converged run
STEP_TOL = 1e-9
#: the largest defect and goal residual of a converged run, in the discrete model
#: [rad, rad/s]
FEASIBILITY_TOL = 1e-10
#: trials of one backtracking line search (the last one at alpha 2^-(MAX_TRIALS - 1))
MAX_TRIALS = 30
#: the largest defect or goal residual [rad, rad/s] at which a rejected full step is
#: corrected (second-order correction) before backtracking takes over
SOC_BELOW = 1e-3
#: the merit's initial weight, in units of the longest horizon ``N dt_max`` per unit of
#: state: coming one rad (rad/s) nearer the goal is worth more than any t_f
NU_START = 1.0
#: the least curvature of every interval's block, relative to t_f and per unit of the
#: scaled variables (states, u / u_max, dt / dt_max): the proximal term that keeps the
#: step QP strictly convex
CURVATURE_FLOOR = 1e-3


def interpolated_nodes(problem, dt: float) -> np.ndarray:
    """Nodes on the interpolated start's path (:func:`tocopt.multistart.starts.interpolated_path`)
    of duration ``N dt``, shape (N, n), row 0 the start x_0."""
    from tocopt.multistart.starts import interpolated_path

    N = problem.N
    q, v = interpolated_path(problem, N * dt, np.arange(N) / N)
    X = np.hstack((q, v))
    X[0] = problem.x0
    return X


class LiftedRun:
    """One lifted solve (see the module).

    Parameters
    ----------
    problem : TimeOptimalProblem
        Its path constraints (joint limits, clearance) are linearised rows at the nodes
        (not at the substeps between them) and priced in the merit there; the DOP853
        check then measures them along the whole motion.
    settings : SolverSettings
        ``method == 'lifted'``; ``max_iterations``, ``trust_region``, ``penalty``
        (its ``tol_position`` and ``tol_velocity`` for the DOP853 check) and ``stopping``
        (the check's tolerances and ``max_refinements``) are used.
    start : str
        The start's name; ``'interpolated'`` puts the nodes on that start's path instead
        of on the rollout of its controls.
    """

    def __init__(self, problem, settings: SolverSettings, start: str = "") -> None:
        self.cs = ConstraintSet(problem.constraints()) if problem.is_robot else ConstraintSet(())
        self.problem = problem
        self.settings = settings
        self.start = str(start)
        self.N, self.m, self.n = problem.N, problem.m, problem.n
        pen = settings.penalty
        if problem.is_robot:
            self.tol = np.concatenate((np.full(self.m, pen.tol_position),
                                       np.full(self.m, pen.tol_velocity)))
        else:
            self.tol = np.full(self.n, pen.tol_position)
        umax = np.maximum(np.abs(problem.u_lower), np.abs(problem.u_upper))
        self.u_scale = umax
        self.tr = np.concatenate((np.tile(settings.trust_region.du_fraction * umax, self.N),
                                  [settings.trust_region.ddt_max]))
        self.lo = np.concatenate((np.tile(problem.u_lower, self.N), [problem.dt_bounds[0]]))
        self.hi = np.concatenate((np.tile(problem.u_upper, self.N), [problem.dt_bounds[1]]))
        self.rollouts = 0
        self.linearizations = 0
        self.qps = 0
        self.history: list[IterationRecord] = []
        self.iteration = 0
        self.refinements = 0
        #: the step QP's multipliers (N, n) at a converged end (None before):
        #: ``-multipliers[-1]`` is the sensitivity of the optimal t_f to the goal x_f
        self.multipliers = None

    # ------------------------------------------------------------------ evaluations
    def _linearize(self, U, dt, X) -> LiftedIterate:
        self.linearizations += 1
        return replace(linearize(self.problem, U, dt, X), path=path_violation(self.cs, X))

    def _evaluate(self, U, dt, X) -> LiftedIterate:
        self.rollouts += 1
        return replace(evaluate(self.problem, U, dt, X), path=path_violation(self.cs, X))

    def _rows(self, current: LiftedIterate, cond) -> tuple | None:
        """The path rows near binding at the nodes, condensed: (C (k, nv), u (k,)) with
        ``C dp <= u``, or None."""
        if not self.cs:
            return None
        X = current.X[1:]
        g = self.cs.raw_values(X) + self.cs.margin  # (N - 1, rows)
        near = g > -self.cs.near[None, :]
        if not near.any():
            return None
        G = self.cs.state_jacobian(X)  # (N - 1, rows, n)
        k, r = np.nonzero(near)
        Gk = G[k, r]  # (q, n)
        C = np.einsum("qi,qij->qj", Gk, cond.Sx[1:][k])
        u = -g[k, r] - np.einsum("qi,qi->q", Gk, cond.ex[1:][k])
        return C, u

    def initial_nodes(self, U: np.ndarray, dt: float) -> np.ndarray:
        """The nodes a run from (U, dt) starts with: on the rollout, or on the
        interpolated path for the ``'interpolated'`` start of a robot."""
        if self.start == "interpolated" and self.problem.is_robot:
            return interpolated_nodes(self.problem, dt)
        return rollout_nodes(self.problem, U, dt)

    def _blocks(self, current: LiftedIterate, lam: np.ndarray | None) -> np.ndarray:
        """The convexified Lagrangian Hessian blocks at ``current`` for the multipliers
        ``lam`` (N, n) (:mod:`tocopt.solver.lifted.hessian`); the floor alone without."""
        N, n, m = self.N, self.n, self.m
        scale = np.concatenate((np.ones(n), self.u_scale, [self.problem.dt_bounds[1]]))
        floor = CURVATURE_FLOOR * N * current.dt
        nz = n + m + 1
        if lam is None or not np.any(lam):
            return convexified(np.zeros((N, nz, nz)), scale, floor)
        Z = np.hstack((current.X, current.U, np.full((N, 1), current.dt)))
        substeps = self.problem.substeps(current.dt)

        def jacobians(Zp):
            self.linearizations += 1
            it = linearize(self.problem, Zp[:, n : n + m], Zp[:, -1], Zp[:, :n], substeps)
            return it.A, it.B, it.c

        H = block_hessians(jacobians, Z, lam, scale, (current.A, current.B, current.c))
        return convexified(H, scale, floor)

    # ------------------------------------------------------------------ the solve
    def run(self, U0: np.ndarray, dt0: float) -> Solution:
        """Solve from the controls ``U0`` (N, m) [N m] and the interval ``dt0`` [s]."""
        self.t_start = time.perf_counter()
        guess = {"controls": np.asarray(U0).tolist(), "dt": float(dt0)}
        p0 = np.clip(np.concatenate((np.ravel(U0), [dt0])), self.lo, self.hi)
        U, dt = p0[:-1].reshape(self.N, self.m), float(p0[-1])
        current = self._linearize(U, dt, self.initial_nodes(U, dt))
        self.current = current
        try:
            status, message = self._iterate(current)
        except KeyboardInterrupt:
            status, message = Status.INTERRUPTED, "interrupted by the user"
        return self._solution(self.current, status, message, guess)

    def _iterate(self, current: LiftedIterate) -> tuple[Status, str]:
        N, m, n = self.N, self.m, self.n
        lam = None
        horizon = N * self.problem.dt_bounds[1]
        nu = NU_START * horizon
        st = self.settings.stopping
        while True:
            if self.iteration >= self.settings.max_iterations:
                return Status.MAX_ITERATIONS, (
                    f"iteration limit {self.settings.max_iterations} reached")
            cond = condense(current.A, current.B, current.c, current.defects, current.residual)
            p = np.concatenate((current.U.ravel(), [current.dt]))
            lower = np.maximum(self.lo - p, -self.tr)
            upper = np.minimum(self.hi - p, self.tr)
            blocks = self._blocks(current, lam)
            rows = self._rows(current, cond)
            step = solve_step(cond, blocks, current.A, m, lower, upper, nu, rows)
            self.qps += 1
            dp, dX = step.dp, step.dX
            size = max(float(np.max(np.abs(dp[:-1]) / np.tile(self.u_scale, N))),
                       abs(dp[-1]) / current.dt, float(np.max(np.abs(dX))))
            if size <= STEP_TOL and current.infeasibility <= FEASIBILITY_TOL:
                # a KKT point of the lifted problem: the QP at dp = 0 is the NLP's
                # optimality system; its motion is the rollout of the controls
                X_roll = rollout_nodes(self.problem, current.U, current.dt)
                self.rollouts += 1
                if np.max(np.abs(X_roll - current.X)) > FEASIBILITY_TOL:
                    # the nodes off the rollout by the carried defects: re-lift onto it
                    current = self.current = self._linearize(current.U, current.dt, X_roll)
                    continue
                err = self.final_state_error(current)
                if np.all(np.abs(err.residual_resimulated) <= self.tol):
                    limits = self._limits(current)
                    if limits is not None and limits.enforced and not limits.within:
                        return Status.STALLED, (
                            f"re-simulated motion leaves a limit between the nodes: {limits.worst}")
                    self.multipliers = step.multipliers
                    return Status.CONVERGED, "converged: lifted SQP step below tolerance, goal met"
                if self.refinements >= st.max_refinements:
                    return Status.STALLED, (
                        f"integration error above tolerance after {self.refinements} "
                        f"refinements of the RK4 substep")
                self.problem = self.problem.replace(integrator=self.problem.integrator.halved())
                self.refinements += 1
                log.info("integration error above tolerance: RK4 substep halved (%d)",
                         self.refinements)
                current = self.current = self._linearize(current.U, current.dt, current.X)
                continue
            if np.abs(step.goal_gap).max() <= FEASIBILITY_TOL:
                # the exactness condition, where the QP met the goal: an elastic QP's
                # multipliers are capped at nu and say nothing about it
                nu = penalty_parameter(nu, step.multipliers)
            dU = dp[:-1].reshape(N, m)
            work = self.rollouts + self.linearizations

            def trial(alpha, first=[True]):
                args = (current.U + alpha * dU, current.dt + alpha * dp[-1], current.X + alpha * dX)
                if first[0]:
                    first[0] = False
                    return self._linearize(*args)
                return self._evaluate(*args)

            ls = backtrack(current, float(dp[-1]), step.goal_gap, nu, trial, 1)
            corrected = None
            if ls.alpha == 0.0 and current.infeasibility <= SOC_BELOW:
                corrected = self._second_order_correction(current, step, blocks, nu, lower, upper)
            if corrected is not None:
                ls, dp, dX, dU = corrected
            elif ls.alpha == 0.0:
                ls = backtrack(current, float(dp[-1]), step.goal_gap, nu, trial, MAX_TRIALS - 1,
                               alpha=SHRINK)
            if ls.alpha == 0.0:
                return Status.STALLED, "the lifted merit does not decrease along the QP step"
            new = ls.point if ls.point.A is not None else self._linearize(
                ls.point.U, ls.point.dt, ls.point.X)
            lam = step.multipliers
            current = self.current = new
            self.iteration += 1
            self._record(current, nu, ls.alpha, float(np.linalg.norm(ls.alpha * dp)),
                         self.rollouts + self.linearizations - work)

    def _second_order_correction(self, current, step, blocks, nu, lower, upper):
        """The second-order correction of a rejected full step near feasibility (the
        Maratos effect of the exact-penalty merit): the step QP again with the defects
        and goal residual of the full-step trial added, ``J dw' = -(c(w) + c(w + dw))``,
        and its point kept if it lowers the merit; (line search, dp, dX, dU) or None."""
        N, m = self.N, self.m
        # the full step's point, evaluated again (the line search's first trial is not kept)
        full = self._evaluate(current.U + step.dp[:-1].reshape(N, m), current.dt + step.dp[-1],
                              current.X + step.dX)
        soc = condense(current.A, current.B, current.c, current.defects + full.defects,
                       current.residual + full.residual)
        st = solve_step(soc, blocks, current.A, m, lower, upper, nu, self._rows(current, soc))
        self.qps += 1
        dU = st.dp[:-1].reshape(N, m)
        point = self._linearize(current.U + dU, current.dt + st.dp[-1], current.X + st.dX)
        if merit(point, nu) <= merit(current, nu) + ARMIJO * min(
                N * step.dp[-1] + nu * (float(np.abs(step.goal_gap).sum()) - current.violation), 0.0):
            return Backtrack(1.0, point, 1), st.dp, st.dX, dU
        return None

    def _record(self, current: LiftedIterate, nu: float, alpha: float, step: float,
                work: int) -> None:
        rec = IterationRecord(
            iteration=self.iteration, method="SQP", J=merit(current, nu),
            t_final=self.N * current.dt, residual=current.infeasibility, step=step,
            alpha=alpha, rollouts=work, time=time.perf_counter() - self.t_start,
            stage=self.refinements, q_max=nu, start=self.start)
        self.history.append(rec)
        log.debug("%s", rec)
        if self.settings.callback is not None:
            self.settings.callback(rec)

    # ------------------------------------------------------------------ the result
    def final_state_error(self, current: LiftedIterate) -> FinalStateError:
        """The final state of the rollout of ``current``'s controls against its DOP853
        re-simulation (the check tolerances of ``settings.stopping``)."""
        st = self.settings.stopping
        xf = np.array(self.problem.xf)
        res = self.problem.rollout(current.U, current.dt)[-1] - xf
        X_ref, _, _ = self.problem.resimulate(current.U, current.dt, rtol=st.check_rtol,
                                              atol=st.check_atol)
        res_ref = X_ref[-1] - xf
        mq = self.m if self.problem.is_robot else self.n
        return FinalStateError(
            residual=res, residual_resimulated=res_ref,
            position=float(np.max(np.abs(res_ref[:mq]))),
            velocity=float(np.max(np.abs(res_ref[mq:]))) if self.n > mq else 0.0,
            integration=float(np.max(np.abs(res - res_ref))),
        )

    def _limits(self, current: LiftedIterate):
        """The joint limits of the DOP853 re-simulation of ``current``'s controls
        (:func:`tocopt.problem.constraints.limits_report`), or None without path
        constraints."""
        if not self.cs:
            return None
        st = self.settings.stopping
        _, t_d, X_d = self.problem.resimulate(current.U, current.dt, dense_points=DENSE_POINTS,
                                              rtol=st.check_rtol, atol=st.check_atol)
        return limits_report(self.problem.robot, t_d, X_d,
                             enforced=bool(self.problem.state_limits))

    def _solution(self, current: LiftedIterate, status: Status, message: str,
                  guess: dict) -> Solution:
        counts = dict.fromkeys(QPSolver.names(), 0)
        counts["proxsuite"] = self.qps
        return Solution(
            problem=self.problem,
            controls=current.U.copy(),
            dt=current.dt,
            states=self.problem.rollout(current.U, current.dt),
            status=status,
            message=message,
            final_state_error=self.final_state_error(current),
            iterations=self.iteration,
            history=tuple(self.history),
            rollouts=self.rollouts,
            linearizations=self.linearizations,
            qp_counts=counts,
            wall_time=time.perf_counter() - self.t_start,
            weights=np.zeros(self.n),
            settings=self.settings.describe(),
            initial_guess=guess,
            limits=self._limits(current),
        )
