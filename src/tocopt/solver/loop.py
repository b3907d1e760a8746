"""The run of one solve from one start: the paper's optimiser with a continuation on the
penalty weight.

The solve is a sequence of penalty stages. Each stage runs the switching rule
(:mod:`tocopt.solver.steps.switching`: CG / Gauss-Newton iterations) to its termination at
fixed weights Q. Then the stopping rules (:mod:`tocopt.solver.stopping`) decide from the
stage's outcome: grow Q (:mod:`tocopt.solver.steps.continuation`) and run another stage from
the current iterate, halve the RK4 substep and run another stage, or stop with a status.
A solution is ``converged`` only if the final state re-simulated with DOP853 is within
tolerance; when a refinement happened, the returned ``Solution.problem`` carries the
finer integrator.

Path constraints (the joint ranges and speed limits of a problem with
``state_limits=True``) are the problem's :class:`tocopt.problem.constraints.ConstraintSet`: the
loop hands their linearisation to the Gauss-Newton QP as rows and their violation to the
line search's merit, never looking at a kind. ``converged`` also requires the DOP853
re-simulation, sampled at 20 points per interval, to be within every limit (the stopping
rule :func:`tocopt.solver.stopping.within_limits`); where it is not (an overshoot
between RK4 substeps), the offending rows are tightened by a margin and the solve
continues (``Action.TIGHTEN``, up to :data:`MAX_TIGHTENINGS` times).
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace

import numpy as np

from tocopt.options import JacobianMethod, LineSearchKind, SolverMethod
from tocopt.solver import stopping
from tocopt.solver.steps.conjugate import conjugate_direction
from tocopt.solver.steps.continuation import PenaltyContinuation
from tocopt.problem.constraints import ConstraintSet, limits_report
from tocopt.problem.constraints.report import DENSE_POINTS
from tocopt.solver.steps.gauss_newton import GaussNewtonQP, QPRows
from tocopt.solver.steps.gradient import clip, projected_direction
from tocopt.solver.steps.linesearch import LineSearchResult, line_search, trust_region_alpha
from tocopt.model.integration import final_state_jacobian, relinearized_final_state_jacobian
from tocopt.solver.steps.newton import (NEWTON_BOX_RETRIES, NEWTON_CORRECTION, NEWTON_FAR_AFTER,
                             NEWTON_REACH, NEWTON_RELEASE, NEWTON_RESTORATION,
                             NEWTON_REUSE, NEWTON_SHARE,
                             free_variables, lagrange_multipliers, lagrangian_hessian,
                             least_norm_correction,
                             newton_correction_residual, newton_cut, newton_due,
                             newton_reach_now, newton_step, released_variables,
                             reweighted_hessian, terminal_multipliers)
from tocopt.solver.lifted.run import LiftedRun
from tocopt.solver.steps.objective import Evaluation, Objective
from tocopt.solver.stopping import Action, Decision, StageState
from tocopt.solver.steps.switching import SwitchingRule
from tocopt.multistart.policy import far_from_goal
from tocopt.problem.time_optimal import Linearization, TimeOptimalProblem
from tocopt.solver.settings import SolverSettings
from tocopt.solver.solution import FinalStateError, IterationRecord, Solution, Status

__all__ = ["SolverRun", "MAX_TIGHTENINGS", "NEWTON_TRIALS", "RESTORE_STEPS"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())

#: the most second differences (doubles) a Newton step keeps for reuse (32 MB)
_KEEP_MAX = 4_000_000
#: how many times the rows of a limit that the DOP853 check finds exceeded are tightened
#: before the solve stops with that limit exceeded
MAX_TIGHTENINGS = 6
#: the most trials of a Newton step's backtracking on J from alpha = 1 (halving each time)
NEWTON_TRIALS = 6
#: the step lengths tried, longest first, for each least-norm correction of a restore
RESTORE_STEPS = (1.0, 0.5, 0.25)


class SolverRun:
    """The run of one solve: scratch state, counters, history.

    ``self.current`` is the last accepted iterate (what an interrupt returns); only
    :meth:`_accept` sets it.
    """

    def __init__(self, problem: TimeOptimalProblem, settings: SolverSettings,
                 abandon_after: int = 0, on_goal: bool = False, start: str = "") -> None:
        """``abandon_after``: the iteration at which a start still far from the goal is
        given up (:func:`far_from_goal`; 0: never; :meth:`resume` goes on with
        it). ``on_goal``: the run starts on the goal (:data:`tocopt.multistart.starts.ON_GOAL`), so
        its rejected Newton trials are restored onto it
        (:data:`tocopt.solver.steps.newton.NEWTON_RESTORATION`). ``start``: the start's name in a
        multi-start solve, carried by every ``IterationRecord`` ('' for a lone solve)."""
        self.problem = problem
        self.settings = settings
        self.abandon_after = int(abandon_after)
        self.on_goal = bool(on_goal)
        self.start = str(start)
        self._abandoned = False
        # an abandoned stage's (stage, switching rule, d_old, prev_mode, J_stage), for
        # resume(), and when that run's solution was made
        self._paused = None
        self._paused_at = 0.0
        self.m = problem.m
        self.N = problem.N
        self.penalty = PenaltyContinuation(settings.penalty, problem.n)
        self.cs = ConstraintSet(problem.constraints()) if problem.is_robot else ConstraintSet(())
        # the limits' violation is priced like the goal (see methods/objective.py)
        self.obj = Objective(problem, self.penalty.weights, settings.jacobians,
                             constraints=self.cs, rho=float(np.max(self.penalty.weights)))
        self.tightenings = 0
        self.max_tightenings = MAX_TIGHTENINGS
        self._dense: tuple | None = None  # (p, t_dense, X_dense) of the last DOP853 check
        self._qp_rows = np.zeros(0, int)
        self.qp = GaussNewtonQP(problem.num_variables, problem.n, settings.gauss_newton)
        umax = np.maximum(np.abs(problem.u_lower), np.abs(problem.u_upper))
        self.du_max = settings.trust_region.du_fraction * umax
        self.ddt_max = settings.trust_region.ddt_max
        self.tr_box = np.concatenate((np.tile(self.du_max, self.N), [self.ddt_max]))
        self.history: list[IterationRecord] = []
        self.iteration = 0
        self.t_start = 0.0
        # Robots: positions [rad] then velocities [rad/s]. Other ODEs: every state is held
        # to the position tolerance.
        pen = settings.penalty
        if problem.is_robot:
            self.tol = np.concatenate(
                (np.full(problem.m, pen.tol_position), np.full(problem.m, pen.tol_velocity))
            )
        else:
            self.tol = np.full(problem.n, pen.tol_position)
        # how near the goal the Newton step is tried, and a start counts as on its way
        self.reach = NEWTON_REACH * self.tol
        self.guess: dict = {}
        self.refinements = 0
        self._last_gn_alpha = 1.0
        self._gn_alphas: list[float] = []  # this stage's Gauss-Newton alphas (newton_due)
        self._since_newton = 0
        self._newton_wait = settings.gauss_newton.newton_wait
        self._newton_cut = newton_cut(settings.gauss_newton, bool(self.cs))
        # (key, iteration, differences) of the last Newton step's Hessian (_cached_hessian)
        self._nt_differences = None
        self._stationary = False
        self._stalled = False  # the last stage was ended by stopping.stage_stalled
        self._check_qp: GaussNewtonQP | None = None
        # the last DOP853 check, (p, error): re-simulation is the costliest single call
        self._checked: tuple[np.ndarray, FinalStateError] | None = None
        # the stopping rules, and the measurements they may ask for (Decision.needs ->
        # a function of the iterate): a new rule goes into the one, its data into the other
        self.rules = stopping.RULES
        self._measures = {
            stopping.RESIMULATED_RESIDUAL:
                lambda ev: self._final_state_error(ev).residual_resimulated,
            stopping.GAUSS_NEWTON_GAIN: self._gauss_newton_gain,
            stopping.PATH_LIMITS: self._path_limits,
        }

    @property
    def abandoned(self) -> bool:
        """Whether the last run was given up for another start (:func:`far_from_goal`)."""
        return self._abandoned

    @property
    def weights(self) -> np.ndarray:
        """Diagonal of Q in force, shape (n,)."""
        return self.penalty.weights

    def _accept(self, current: Evaluation) -> Evaluation:
        """Make ``current`` the iterate an interrupt returns."""
        self.current = current
        return current

    # ------------------------------------------------------------------ one iteration
    def _cg_iteration(self, current: Evaluation, d_old: np.ndarray | None):
        lo, hi = self.obj.lower, self.obj.upper
        if current.gradient is None:
            current = self.obj.linearize(current.p, current.cvals)
        d_new = projected_direction(current.p, -current.gradient, lo, hi)
        d_prev = projected_direction(current.p, d_old, lo, hi) if d_old is not None else None
        d = conjugate_direction(d_new, d_prev)
        if float(current.gradient @ d) >= 0:  # not a descent direction: restart
            d = d_new
        alpha_max = trust_region_alpha(d, self.du_max, self.ddt_max, self.m)
        ls = line_search(self.obj, current, d, alpha_max, self.settings.cg_line_search,
                         min_step=self.settings.switching.tol)
        return ls, d

    def _gn_iteration(self, current: Evaluation):
        if current.lin is None:
            current = self.obj.linearize(current.p, current.cvals)
        S = current.lin.final_state_jacobian()
        lower, upper = self.step_box(current.p)
        rows = self._rows(current)
        d = self.qp.step(S, current.residual, self.weights, self.N, lower, upper,
                         scale=max(1.0, abs(current.J)), rows=rows)
        # which constraint row each multiplier of this QP belongs to (for messages)
        self._qp_rows = current.clin.rows if rows is not None else np.zeros(0, int)
        alpha_max = trust_region_alpha(d, self.du_max, self.ddt_max, self.m)
        gls = self.settings.gn_line_search
        if gls.kind == LineSearchKind.BACKTRACKING and gls.expand is not None:
            # start near the last accepted step (see LineSearchSettings.expand): the
            # first trial is then usually accepted, so it carries the Jacobians
            alpha_max = min(alpha_max, gls.expand * self._last_gn_alpha)
            lin_first = gls.linearize_first
        else:
            # Linearise the first trial only while full steps are being accepted: during
            # the globalisation phase most first trials from alpha = 1 are rejected.
            lin_first = gls.linearize_first and self._last_gn_alpha >= 1.0
        ls = line_search(self.obj, current, d, alpha_max, gls,
                         min_step=self.settings.switching.tol, linearize_first=lin_first)
        self._last_gn_alpha = ls.alpha if ls.alpha > 0 else 1.0
        gain = self.qp.predicted_decrease(S, current.residual, self.weights, self.N, d)
        self._stationary = gain <= self.settings.switching.ftol * max(1.0, abs(current.J))
        return ls, d

    def _newton_iteration(self, current: Evaluation) -> tuple[LineSearchResult, np.ndarray] | None:
        """The Newton step on the Lagrangian (:mod:`tocopt.solver.steps.newton`) with
        backtracking on J from alpha = 1; None where it is not taken or J does not fall.
        With path constraints their working set enters as linearised rows, and the rows
        within ten times their tolerance of binding bring their curvature."""
        lo, hi = self.obj.lower, self.obj.upper
        gn = self.settings.gauss_newton
        free = free_variables(current.p, lo, hi, NEWTON_SHARE)
        if free.size == 0:
            return None
        S = current.lin.final_state_jacobian()
        clin = current.clin
        near = None
        if clin is not None and clin.G.shape[0]:
            # the rows near binding bring their multipliers and curvature
            near = clin.g > -10.0 * self.cs.tolerance[clin.rows]
        multipliers = None  # (lambda, mu) of the free set, where the release made them
        if NEWTON_RELEASE is not None:
            free, multipliers = self._released(current, S, free, near, NEWTON_RELEASE)
        obj = self.obj
        dyn = obj.problem.workspace().dynamics
        x0 = np.array(obj.problem.x0)
        # the substep count held at p's: it steps with dt (problem.substeps), and a
        # difference across a step would measure the jump, not the curvature
        n_sub = obj.problem.substeps(float(current.p[-1]))
        if near is not None:
            # the near rows' differences take S and G from one chain of substep
            # Jacobians, at p and at each difference point, for the same samples
            samples, which = clin.samples[near], clin.rows[near]
            lam, mu = multipliers or lagrange_multipliers(S, clin.G[near], self.N, free)
            key = (free.tobytes(), n_sub, samples.tobytes(), which.tobytes())
            rows = (clin.G, -clin.g)
            at_p: dict = {}  # filled by the first call (at p): a difference along u_k
            # then relinearises and chains the substeps of intervals k .. N-1 only

            def jacobian(q):
                U, dt = obj.unpack(q)
                obj.linearizations += 1
                Gq, Sq = self.cs.sample_jacobians(obj.problem, U, dt, n_sub, samples, which,
                                                  final=True, reuse=at_p)
                return Sq, Gq

            def base():
                return jacobian(current.p)
        else:
            lam = multipliers[0] if multipliers else terminal_multipliers(S, self.N, free)
            mu = None
            key = (free.tobytes(), n_sub)
            rows = None
            U_p, dt_p = obj.unpack(current.p)
            at_p: list = []  # the analytic linearisation at p, made once

            def linearized_at_p():
                if not at_p:
                    # the iterate's own unless the problem asks for perturbation Jacobians
                    if (JacobianMethod.parse(obj.jacobians, "jacobians")
                            is JacobianMethod.ANALYTIC):
                        at_p.append(current.lin)
                    else:
                        obj.linearizations += 1
                        at_p.append(Linearization(*dyn.linearize(x0, U_p, dt_p, n_sub)))
                return at_p[0]

            def jacobian(q):
                # a difference along u_k relinearises intervals k .. N-1 only
                U, dt = obj.unpack(q)
                obj.linearizations += 1
                return relinearized_final_state_jacobian(dyn, linearized_at_p(), U_p, dt_p,
                                                         U, dt, n_sub)

            def base():
                lin = linearized_at_p()
                return final_state_jacobian(lin.A, lin.B, lin.c), None

        H = self._cached_hessian(key, lam, mu)
        if H is None:
            S_at_p, G_near = base()
            # the differences are kept for reuse only while they are small (|F|^2 (n + k)
            # doubles: 141^2 x 600 rows on the Panda move would be 95 MB)
            k = 0 if G_near is None else G_near.shape[0]
            keep = {} if free.size ** 2 * (S.shape[0] + k) <= _KEEP_MAX else None
            H = lagrangian_hessian(jacobian, current.p, S_at_p, lam, free, hi - lo,
                                   G=G_near, mu=mu, keep=keep)
            self._nt_differences = (key, self.iteration, keep) if keep is not None else None
        def solve_step(residual, radius=None):
            # radius: the step box in units of the trust region (None: the bounds alone)
            lo_d, hi_d = lo - current.p, hi - current.p
            if radius is not None:
                lo_d = np.maximum(lo_d, -radius * self.tr_box)
                hi_d = np.minimum(hi_d, radius * self.tr_box)
            return newton_step(S, residual, self.N, H, free, lo_d, hi_d,
                               floor=2.0 * gn.eps, rows=rows, scale=max(1.0, abs(current.J)))

        step = solve_step(current.residual)
        if step.solved:
            alpha = 1.0
            trials = 0
            for trial_no in range(1, NEWTON_TRIALS + 1):
                trial = self.obj.evaluate(np.clip(current.p + alpha * step.d, lo, hi))
                trials += 1
                if trial.J < current.J:
                    return LineSearchResult(alpha, trial, trials, True), step.d
                if self.on_goal and NEWTON_RESTORATION:
                    # from a start on the goal: back onto it along the least-norm
                    # correction, keeping the trial's dt (its t_f gain)
                    restored = self._restore(trial, current.J, NEWTON_RESTORATION)
                    if restored is not None:
                        return (LineSearchResult(alpha, restored, trials, True),
                                restored.p - current.p)
                if trial_no == 1 and NEWTON_CORRECTION and np.all(np.isfinite(trial.residual)):
                    # the whole step missed the goal by x_N's second-order term along it
                    # (the Maratos effect: the penalty then rejects a good SQP step); the
                    # same QP with the terminal condition shifted by that miss
                    # (newton_correction_residual) gives a step that lands, for one QP and
                    # one rollout
                    soc = solve_step(newton_correction_residual(trial.residual, S, step.d))
                    if soc.solved:
                        corrected = self.obj.evaluate(np.clip(current.p + soc.d, lo, hi))
                        trials += 1
                        if corrected.J < current.J:
                            return LineSearchResult(1.0, corrected, trials, True), soc.d
                alpha *= 0.5
            # the same QP in smaller boxes (NEWTON_BOX_RETRIES):
            # another direction where the model is flat along the step
            last = 2.0 * alpha * step.d  # the last step tried
            sized = self.tr_box > 0
            for _ in range(NEWTON_BOX_RETRIES if sized.any() else 0):
                radius = 0.25 * float(np.max(np.abs(last[sized]) / self.tr_box[sized]))
                smaller = solve_step(current.residual, radius)
                if not smaller.solved:
                    break  # the goal's linearisation cannot be met in that box
                trial = self.obj.evaluate(np.clip(current.p + smaller.d, lo, hi))
                trials += 1
                if trial.J < current.J:
                    return LineSearchResult(1.0, trial, trials, True), smaller.d
                last = smaller.d
        # not kept: the next try differences afresh
        self._nt_differences = None
        return None

    def _restore(self, trial: Evaluation, J_now: float, steps: int) -> Evaluation | None:
        """``trial`` moved back onto the goal by up to ``steps`` least-norm Newton steps
        on its final state (:func:`least_norm_correction` over the variables clear of
        their bounds, dt only where fewer torques than states are free, in units of the
        trust region), each halved at most twice and kept only if it at least halves
        the Q-weighted squared residual; the point, linearised, if its J is below
        ``J_now``, else None."""
        lo, hi = self.obj.lower, self.obj.upper
        w = self.weights
        e = trial
        size = float(e.residual @ (w * e.residual))
        for _ in range(steps):
            if not np.all(np.isfinite(e.residual)):
                return None
            if np.all(np.abs(e.residual) <= 0.1 * self.tol):
                break
            if e.lin is None:
                e = self.obj.linearize(e.p, e.cvals)
            S = e.lin.final_state_jacobian()
            free = (e.p > lo) & (e.p < hi)
            free[-1] = np.count_nonzero(free[:-1]) < S.shape[0]
            if not free.any():
                return None
            d = least_norm_correction(S, e.residual, e.p, lo, hi, self.tr_box, free, passes=1)
            for a in RESTORE_STEPS:
                moved = self.obj.evaluate(np.clip(e.p + a * d, lo, hi))
                r = moved.residual
                moved_size = float(r @ (w * r)) if np.all(np.isfinite(r)) else np.inf
                if moved_size < 0.5 * size:
                    break
            else:
                return None
            e, size = moved, moved_size
        if not e.J < J_now:
            return None
        return e if e.lin is not None else self.obj.linearize(e.p, e.cvals)

    def _released(self, current: Evaluation, S: np.ndarray, free: np.ndarray,
                  near: np.ndarray | None, tol: float) -> tuple[np.ndarray, tuple | None]:
        """``free`` with the variables at a bound whose multiplier has the wrong sign
        (:func:`released_variables`, ``NEWTON_RELEASE``), and the
        multipliers ``(lambda, mu)`` of ``free`` where it is returned unchanged (None
        where variables joined it: theirs differ)."""
        G = (current.clin.G[near] if near is not None
             else np.zeros((0, S.shape[1])))
        lam, mu = lagrange_multipliers(S, G, self.N, free)
        gradient = S.T @ lam + G.T @ mu
        gradient[-1] += self.N
        extra = released_variables(current.p, self.obj.lower, self.obj.upper, free,
                                   gradient, tol * self.N)
        if extra.size == 0:
            return free, (lam, mu)
        log.debug("Newton step: %d variables released from their bounds", extra.size)
        return np.union1d(free, extra), None

    def _cached_hessian(self, key: tuple, lam: np.ndarray, mu: np.ndarray | None):
        """H from the last Newton step's second differences, re-weighted by the current
        multipliers, if that step had the same free set, substep count and rows and was
        made at most ``NEWTON_REUSE`` iterations ago; else None."""
        cached = self._nt_differences
        reuse = NEWTON_REUSE
        if cached is None or cached[0] != key or self.iteration - cached[1] > reuse:
            return None
        return reweighted_hessian(cached[2]["S"], lam, cached[2]["G"], mu)

    def _rows(self, current: Evaluation) -> QPRows | None:
        """The path constraints' working set at ``current`` as QP rows ``G dp <= -g``."""
        if current.clin is None or current.clin.G.shape[0] == 0:
            return None
        # elastic price per unit of violation left (see GaussNewtonQP): the merit's slope
        # at the largest violation
        viol = max(float(current.clin.g.max()), 0.0)
        return QPRows(current.clin.G, -current.clin.g, rho=max(1.0, 2.0 * self.obj.rho * viol))

    def step_box(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on dp at p: the variable bounds and the trust region (eq. 13) combined."""
        return (np.maximum(self.obj.lower - p, -self.tr_box),
                np.minimum(self.obj.upper - p, self.tr_box))

    def _gauss_newton_gain(self, current: Evaluation) -> float:
        """Decrease of J that one more Gauss-Newton step predicts at ``current``.

        Solved in a QP of its own with eps at least ``tocopt.solver.stopping.STATIONARITY_EPS``
        (the paper's 1e-3; see there why).
        """
        if current.lin is None:
            current = self.obj.linearize(current.p, current.cvals)
        if self._check_qp is None:
            gn = self.settings.gauss_newton
            eps = max(gn.eps, stopping.STATIONARITY_EPS)
            self._check_qp = GaussNewtonQP(
                self.problem.num_variables, self.problem.n, replace(gn, eps=eps)
            )
        S = current.lin.final_state_jacobian()
        lower, upper = self.step_box(current.p)
        rows = self._rows(current)
        d = self._check_qp.step(S, current.residual, self.weights, self.N, lower, upper,
                                scale=max(1.0, abs(current.J)), rows=rows)
        if not self._check_qp.solved:
            return np.inf  # nothing certified: do not call it an optimum
        gain = self._check_qp.predicted_decrease(S, current.residual, self.weights, self.N, d)
        if current.violation > 0 and rows is not None:
            # the step also removes the linearised violation: the merit falls by that too
            left = np.square(np.maximum(current.clin.g + current.clin.G @ d, 0.0)).sum()
            gain += self.obj.rho * (current.violation - left)
        return gain

    def _path_limits(self, current: Evaluation) -> dict:
        """The PATH_LIMITS measurement: the DOP853 check of the path constraints."""
        t, X = self._dense_states(current)
        chk = self.cs.check(t, X)
        i = int(np.argmax(chk["excess"] / self.cs.tolerance))
        where = (f"{self.cs.labels[i]} exceeded by {chk['worst'][i]:.3g} at "
                 f"t = {chk['time'][i]:.4f} s (after {self.tightenings} tightenings)")
        return {"ok": chk["ok"], "where": where, "worst": chk["worst"],
                "tightenable": self.tightenings < self.max_tightenings}

    def _tighten(self, current: Evaluation, check: dict) -> Evaluation:
        """Raise the margins of the rows the dense check found violated; re-value."""
        sampled = (self.cs.raw_values(current.cvals.X_sub).max(axis=0)
                   if current.cvals is not None else np.full(self.cs.rows, -np.inf))
        self.cs.tighten(check["worst"], sampled)
        self.tightenings += 1
        log.info("limit violated between samples (%s): margin raised", check["where"])
        return self.obj.evaluate(current.p)

    def _binding_limits(self) -> str:
        """The path-constraint rows with the largest multipliers in the last
        Gauss-Newton QP (what holds the motion back), or ''."""
        lam = self.qp.last_multipliers
        rows = self._qp_rows
        if not (self.cs and lam.size and rows.size == lam.size and lam.max() > 0):
            return ""
        per_row: dict[int, float] = {}
        for r, l in zip(rows, lam):
            per_row[int(r)] = per_row.get(int(r), 0.0) + float(l)
        top = sorted(per_row.items(), key=lambda kv: -kv[1])[:2]
        return " and ".join(self.cs.labels[r] for r, _ in top)

    def _dense_states(self, current: Evaluation):
        if self._dense is None or not np.array_equal(self._dense[0], current.p):
            self._checked = None
            self._final_state_error(current)
        return self._dense[1], self._dense[2]

    # ------------------------------------------------------------------ one stage
    def _stage(self, current: Evaluation, stage: int, start_with_cg: bool) -> tuple[Evaluation, bool]:
        """Run the switching rule at fixed weights. Returns (iterate, terminated)."""
        sw = self.settings.switching
        if self._paused is not None:
            # a resumed run goes on exactly where it was abandoned
            _, rule, d_old, prev_mode, J_stage = self._paused
            self._paused = None
        else:
            rule = SwitchingRule(self.settings.method, sw.n_cg, sw.tol, start_with_cg,
                                 sw.skip_repeats)
            d_old = None
            prev_mode = None
            J_stage = [current.J]
            self._stalled = False
            self._gn_alphas.clear()
        while not rule.terminated:
            if self.iteration >= self.settings.max_iterations:
                return current, False
            mode = rule.current
            work_before = self.obj.rollouts + self.obj.linearizations
            # every iteration starts from a linearisation at the current point
            if current.lin is None:
                current = self.obj.linearize(current.p, current.cvals)
            self._stationary = False
            if mode == "CG":
                if prev_mode != "CG":
                    d_old = None
                ls, d = self._cg_iteration(current, d_old)
                d_old = d
            else:
                newton = None
                gn = self.settings.gauss_newton
                if newton_due(self._gn_alphas, self._since_newton, self._newton_wait,
                              self._newton_cut, current.residual,
                              newton_reach_now(self.reach, self.iteration,
                                               NEWTON_FAR_AFTER)):
                    self._since_newton = 0
                    newton = self._newton_iteration(current)
                    # a step kept: try again as soon as the steps are cut again; one not
                    # kept (far from the goal the linearised terminal condition is poor):
                    # wait twice as long, at most 16 times the base wait
                    self._newton_wait = (gn.newton_wait if newton is not None
                                         else min(2 * self._newton_wait, 16 * gn.newton_wait))
                if newton is not None:
                    ls, d = newton
                    mode = "NT"
                    self._gn_alphas.clear()
                else:
                    ls, d = self._gn_iteration(current)
                    self._gn_alphas.append(ls.alpha)
                    self._since_newton += 1
            new = ls.point
            step = float(np.linalg.norm(new.p - current.p))
            current = self._accept(new)
            rule.report(step, self._stationary)
            prev_mode = mode
            self.iteration += 1
            U, dt = self.obj.unpack(current.p)
            rec = IterationRecord(
                iteration=self.iteration,
                method=mode,
                J=current.J,
                t_final=self.N * dt,
                residual=float(np.max(np.abs(current.residual))),
                step=step,
                alpha=ls.alpha,
                rollouts=self.obj.rollouts + self.obj.linearizations - work_before,
                time=time.perf_counter() - self.t_start,
                stage=stage,
                q_max=float(self.weights.max()),
                start=self.start,
            )
            self.history.append(rec)
            log.debug("%s", rec)
            if self.settings.callback is not None:
                self.settings.callback(rec)
            J_stage.append(current.J)
            if far_from_goal(self.iteration, stage, current.residual, self.reach,
                                      self.abandon_after):
                self._abandoned = True
                self._paused = (stage, rule, d_old, prev_mode, J_stage)
                return current, False
            if (stopping.stage_stalled(J_stage, current.residual, self.tol,
                                       sw.stall_window, stopping.STALL_RTOL)
                    or (not self.on_goal  # see newton.NEWTON_RESTORATION
                        and stopping.newton_landed(mode, ls.alpha, current.residual, self.tol))):
                # end the stage only at a point the optimality QP accepts: a stalled
                # status is reserved for residuals above tolerance
                gain = self._gauss_newton_gain(current)
                if gain <= sw.stationarity_tol * max(1.0, abs(current.J)):
                    log.info("stage %d: goal met and %s; ending the stage", stage,
                             "a full Newton step landed" if mode == "NT" else "J stalled")
                    self._stalled = True
                    break
                J_stage = [current.J]  # not an optimum yet: judge after another window
        return current, True

    # ------------------------------------------------------------------ the solve
    def run(self, U0: np.ndarray, dt0: float) -> Solution:
        """Solve from the controls ``U0`` (N, m) [N m] and the interval ``dt0`` [s]."""
        if SolverMethod.parse(self.settings.method, "method") is SolverMethod.LIFTED:
            # never abandoned: a lifted run goes to its end
            return LiftedRun(self.problem, self.settings, start=self.start).run(U0, dt0)
        self.t_start = time.perf_counter()
        self.guess = {"controls": U0.tolist(), "dt": float(dt0)}
        p0 = clip(self.obj.pack(U0, dt0), self.obj.lower, self.obj.upper)
        return self._run(self._accept(self.obj.evaluate(p0)), 0)

    def resume(self, settings: SolverSettings) -> Solution:
        """Go on with this abandoned run where it stopped, never abandoning it again:
        the same iterate, switching rule, penalty weights and Newton-step state, the
        iterations counting on under ``settings`` (its ``max_iterations``). The clock
        leaves out the time the other starts ran."""
        self.settings = settings
        self.abandon_after = 0
        self._abandoned = False
        self.t_start += time.perf_counter() - self._paused_at
        return self._run(self.current, self._paused[0])

    def _run(self, current: Evaluation, stage: int) -> Solution:
        try:
            while True:
                start_cg = stage == 0 or self.settings.restart_with_cg
                current, terminated = self._stage(current, stage, start_cg)
                current = self._accept(current)
                if self._abandoned:
                    decision = stopping.abandoned(self.iteration, current.residual, self.reach)
                    break
                decision, state = self._decide(current, terminated)
                if decision.action is Action.STOP:
                    break
                if decision.action is Action.REFINE:
                    current = self._accept(self._refine_integrator(current))
                elif decision.action is Action.TIGHTEN:
                    check = state.measurements[stopping.PATH_LIMITS]
                    current = self._accept(self._tighten(current, check))
                elif decision.action is Action.GROW:
                    # the larger of the fixed-step and the re-simulated residual
                    r_ref = state.measurements.get(stopping.RESIMULATED_RESIDUAL, current.residual)
                    r = np.maximum(np.abs(current.residual), np.abs(r_ref))
                    weights = self.penalty.grow(r, self.tol)
                    current = self._accept(self.obj.reweight(weights, current))
                else:  # pragma: no cover - decide() answers only the actions above
                    raise AssertionError(f"unhandled stopping decision {decision}")
                stage += 1
        except KeyboardInterrupt:
            # the last accepted iterate: every accepted step lowered J at the weights then
            # in force, so it is the best point of the current stage
            current = self.current
            decision = stopping.interrupted()
        try:
            sol = self._solution(current, decision)
            self._paused_at = time.perf_counter()
            return sol
        except KeyboardInterrupt:
            # Ctrl-C during the wrap-up (the last rollout, the DOP853 check): the iterate
            # is kept, but a claim the wrap-up did not finish checking is not made
            return self._solution(current, stopping.interrupted())

    def _decide(self, current: Evaluation, terminated: bool) -> tuple[Decision, StageState]:
        """The stopping rules' decision at the end of a stage, with the state it was made
        on; the measurements the rules ask for are made here, each at most once."""
        dt = float(current.p[-1])
        st = self.settings.stopping
        state = StageState(
            terminated=terminated,
            residual=current.residual,
            tol=self.tol,
            J=current.J,
            horizon=self.N * dt,
            at_dt_max=dt >= self.problem.dt_bounds[1] * (1 - stopping.DT_MAX_RTOL),
            weight=self.penalty.largest,
            weight_limit=self.settings.penalty.q_max,
            refinements=self.refinements,
            max_refinements=st.max_refinements,
            stationarity_tol=self.settings.switching.stationarity_tol,
            method=self.settings.method,
            max_iterations=self.settings.max_iterations,
            path_constraints=bool(self.cs),
            binding=self._binding_limits(),
            stalled=self._stalled,
        )
        for _ in range(len(self._measures) + 1):
            decision = stopping.decide(state, self.rules)
            if decision.action is not Action.MEASURE:
                return decision, state
            if decision.needs in state.measurements or decision.needs not in self._measures:
                break
            state = state.with_measurement(decision.needs, self._measures[decision.needs](current))
        raise RuntimeError(f"stopping rules asked for an unknown or repeated measurement "
                           f"{decision.needs!r}")

    def _refine_integrator(self, current: Evaluation) -> Evaluation:
        """Continue on the same problem with half the RK4 substep."""
        self.problem = self.problem.replace(integrator=self.problem.integrator.halved())
        self.obj = self.obj.for_problem(self.problem)
        self.refinements += 1
        self._checked = None
        log.info("integration error above tolerance: RK4 substep halved (%d)", self.refinements)
        return self.obj.evaluate(current.p)

    def _final_state_error(self, current: Evaluation) -> FinalStateError:
        if self._checked is not None and np.array_equal(self._checked[0], current.p):
            return self._checked[1]
        U, dt = self.obj.unpack(current.p)
        st = self.settings.stopping
        # with path constraints the same DOP853 run samples the motion for their check
        dense = DENSE_POINTS if self.cs else 0
        X_ref, t_d, X_d = self.problem.resimulate(U, dt, dense_points=dense,
                                                  rtol=st.check_rtol, atol=st.check_atol)
        if dense:
            self._dense = (current.p.copy(), t_d, X_d)
        xf = np.array(self.problem.xf)
        res_ref = X_ref[-1] - xf
        m = self.problem.m if self.problem.is_robot else self.problem.n
        err = FinalStateError(
            residual=current.residual.copy(),
            residual_resimulated=res_ref,
            position=float(np.max(np.abs(res_ref[:m]))),
            velocity=float(np.max(np.abs(res_ref[m:]))) if self.problem.n > m else 0.0,
            integration=float(np.max(np.abs(current.residual - res_ref))),
        )
        self._checked = (current.p.copy(), err)
        return err

    def _qp_counts(self) -> dict:
        counts = dict(self.qp.counts)
        if self._check_qp is not None:
            for k, v in self._check_qp.counts.items():
                counts[k] += v
        return counts

    def _solution(self, current: Evaluation, decision: Decision) -> Solution:
        U, dt = self.obj.unpack(current.p)
        # the plain rollout, so that sol.states is exactly what problem.rollout gives
        states = self.problem.rollout(U, dt)
        err = self._final_state_error(current)
        if decision.status is Status.CONVERGED and not (
            np.all(np.abs(err.residual_resimulated) <= self.tol)
        ):  # pragma: no cover - guarded by the stopping rules; the last line of defence
            decision = stopping.not_verified()
        status, message = decision.status, decision.message
        limits = None
        if self.cs:
            t_d, X_d = self._dense_states(current)
            margins = {self.cs.labels[i]: float(self.cs.margin[i])
                       for i in np.flatnonzero(self.cs.margin)}
            limits = limits_report(self.problem.robot, t_d, X_d, margins=margins,
                                   enforced=bool(self.problem.state_limits))
            # with state_limits=False the set may hold only other kinds (clearance): the
            # joint limits are then measured, not required
            if status is Status.CONVERGED and limits.enforced and not limits.within:  # pragma: no cover - guarded
                status, message = Status.STALLED, f"re-simulated motion leaves a limit: {limits.worst}"
        return Solution(
            limits=limits,
            problem=self.problem,
            controls=U.copy(),
            dt=dt,
            states=states,
            status=status,
            message=message,
            final_state_error=err,
            iterations=self.iteration,
            history=tuple(self.history),
            rollouts=self.obj.rollouts,
            linearizations=self.obj.linearizations,
            qp_counts=self._qp_counts(),
            wall_time=time.perf_counter() - self.t_start,
            weights=self.weights.copy(),
            settings=self.settings.describe(),
            initial_guess=self.guess,
        )
