"""``tocopt.solve``: the paper's optimiser with a continuation on the penalty weight.

Each penalty stage runs the switching rule (CG / Gauss-Newton) to its termination at
fixed weights Q. If the final-state residual is then above tolerance, the weights grow
(see :class:`tocopt.settings.PenaltySettings`) and the next stage starts from the current
iterate. The result is checked by re-simulating the controls with DOP853: a solution is
``converged`` only if that re-simulated final state is within tolerance. When the gap
between the fixed-step and the re-simulated final state is itself above half the
tolerance, the RK4 substep is halved (up to three times) and the solve continues; the
returned ``Solution.problem`` then carries the finer integrator.

Path constraints (the joint ranges and speed limits of a problem with
``state_limits=True``) are the problem's :class:`tocopt.constraints.ConstraintSet`: the
loop hands their linearisation to the Gauss-Newton QP as rows and their violation to the
line search's merit, never looking at a kind. ``converged`` also requires the DOP853
re-simulation, sampled at 20 points per interval, to be within every limit; where it is
not (an overshoot between RK4 substeps), the offending rows are tightened by a margin
and the solve continues (up to ``max_tightenings`` times).
"""

from __future__ import annotations

import logging
import time
from dataclasses import replace
from typing import Any

import numpy as np

from .errors import InputError
from .methods.conjugate import conjugate_direction
from .constraints import ConstraintSet, limits_report
from .constraints.report import DENSE_POINTS
from .methods.gauss_newton import GaussNewtonQP, QPRows
from .methods.gradient import clip, projected_direction
from .methods.linesearch import line_search, trust_region_alpha
from .methods.objective import Evaluation, Objective
from .methods.switching import SwitchingRule
from .problem import TimeOptimalProblem
from .settings import SolverSettings
from .solution import FinalStateError, IterationRecord, Solution, Status

__all__ = ["solve", "initial_guess"]

log = logging.getLogger(__name__)
log.addHandler(logging.NullHandler())


def initial_guess(problem: TimeOptimalProblem) -> tuple[np.ndarray, float]:
    """The paper's start: ``u = 0`` (clipped into the bounds) and ``dt = dt_min``."""
    U = np.clip(np.zeros((problem.N, problem.m)), problem.u_lower, problem.u_upper)
    return U, float(problem.dt_bounds[0])


def _check_guess(problem, guess) -> tuple[np.ndarray, float]:
    if guess is None:
        return initial_guess(problem)
    if isinstance(guess, Solution):
        guess = (guess.controls, guess.dt)
    try:
        controls, dt = guess
    except (TypeError, ValueError):
        raise InputError("initial_guess must be (controls (N, m), dt) or a Solution") from None
    U, t = problem.check_controls(controls, dt)
    U = np.clip(U, problem.u_lower, problem.u_upper)
    t = float(np.clip(t, *problem.dt_bounds))
    return U, t


def solve(
    problem: TimeOptimalProblem,
    settings: SolverSettings | str | None = None,
    initial_guess: Any = None,
) -> Solution:
    """Find the time-optimal piecewise-constant controls of ``problem``.

    Parameters
    ----------
    problem : TimeOptimalProblem
    settings : SolverSettings or {'default', 'paper'}, optional
        ``'paper'`` reproduces section 3 of the paper exactly.
    initial_guess : (controls (N, m), dt) or Solution, optional
        Default: the paper's ``u = 0``, ``dt = dt_min``.

    Returns
    -------
    Solution
        Always returned, also when the solve does not converge or is interrupted: its
        ``status`` says how it ended and it holds the best iterate.

    Raises
    ------
    InputError
        Bad problem, settings or initial guess (before any work).
    """
    if not isinstance(problem, TimeOptimalProblem):
        raise InputError(f"problem must be a tocopt.TimeOptimalProblem, got {type(problem).__name__}")
    if settings is None:
        settings = SolverSettings()
    elif isinstance(settings, str):
        settings = SolverSettings.preset(settings)
    elif not isinstance(settings, SolverSettings):
        raise InputError("settings must be a tocopt.SolverSettings or 'default' / 'paper'")
    settings.validate(problem.n)
    U0, dt0 = _check_guess(problem, initial_guess)
    return _Solver(problem, settings).run(U0, dt0)


class _Solver:
    """The run of one solve: scratch state, counters, history."""

    def __init__(self, problem: TimeOptimalProblem, settings: SolverSettings) -> None:
        self.problem = problem
        self.settings = settings
        self.m = problem.m
        self.N = problem.N
        self.weights = settings.initial_weights(problem.n)
        self.cs = ConstraintSet(problem.constraints()) if problem.is_robot else ConstraintSet(())
        self.obj = Objective(problem, self.weights, settings.jacobians, constraints=self.cs,
                             rho=float(self.weights.max()))
        self.tightenings = 0
        self.max_tightenings = 6
        self._dense: tuple | None = None  # (p, t_dense, X_dense) of the last DOP853 check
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
        self.guess: dict = {}
        self.refinements = 0
        self._last_gn_alpha = 1.0
        self._stationary = False
        self._last_gain = 0.0
        self._check_qp: GaussNewtonQP | None = None
        self.max_refinements = 3
        # the last DOP853 check, (p, error): re-simulation is the costliest single call
        self._checked: tuple[np.ndarray, FinalStateError] | None = None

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

    def _rows(self, current: Evaluation) -> QPRows | None:
        """The path constraints' working set at ``current`` as QP rows ``G dp <= -g``."""
        if current.clin is None or current.clin.G.shape[0] == 0:
            return None
        # elastic price per unit of violation left (see GaussNewtonQP): the merit's slope
        # at the largest violation
        viol = max(float(current.clin.g.max()), 0.0)
        return QPRows(current.clin.G, -current.clin.g, rho=max(1.0, 2.0 * self.obj.rho * viol))

    def _gn_iteration(self, current: Evaluation):
        if current.lin is None:
            current = self.obj.linearize(current.p, current.cvals)
        S = current.lin.final_state_jacobian()
        lower, upper = self._step_box(current.p)
        rows = self._rows(current)
        d = self.qp.step(S, current.residual, self.weights, self.N, lower, upper,
                         scale=max(1.0, abs(current.J)), rows=rows)
        # which constraint row each multiplier of this QP belongs to (for messages)
        self._qp_rows = current.clin.rows if rows is not None else np.zeros(0, int)
        alpha_max = trust_region_alpha(d, self.du_max, self.ddt_max, self.m)
        gls = self.settings.gn_line_search
        if gls.kind == "backtracking" and gls.expand is not None:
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

    def _step_box(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds on dp at p: the variable bounds and the trust region (eq. 13) combined."""
        return (np.maximum(self.obj.lower - p, -self.tr_box),
                np.minimum(self.obj.upper - p, self.tr_box))

    def _gauss_newton_gain(self, current: Evaluation) -> float:
        """Decrease of J that one more Gauss-Newton step predicts at ``current``.

        Solved with the paper's eps = 1e-3 (or the solve's, if larger) in a QP of its own:
        any eps > 0 gives a descent step wherever one exists, and a large one keeps the QP
        well conditioned even at the largest penalty weights (at Q = 1e9 and eps = 1e-8
        proxsuite stops at its iteration limit with a meaningless step).
        """
        if current.lin is None:
            current = self.obj.linearize(current.p, current.cvals)
        if self._check_qp is None:
            gn = self.settings.gauss_newton
            self._check_qp = GaussNewtonQP(
                self.problem.num_variables, self.problem.n, replace(gn, eps=max(gn.eps, 1e-3))
            )
        S = current.lin.final_state_jacobian()
        lower, upper = self._step_box(current.p)
        d = self._check_qp.step(S, current.residual, self.weights, self.N, lower, upper,
                                scale=max(1.0, abs(current.J)), rows=self._rows(current))
        if not self._check_qp.solved:
            return np.inf  # nothing certified: do not call it an optimum
        gain = self._check_qp.predicted_decrease(S, current.residual, self.weights, self.N, d)
        if current.violation > 0:
            # the step also removes the linearised violation: the merit falls by that too
            rows = self._rows(current)
            left = np.square(np.maximum(current.clin.g + current.clin.G @ d, 0.0)).sum() if rows else 0.0
            gain += self.obj.rho * (current.violation - left)
        return gain

    # ------------------------------------------------------------------ one stage
    def _stage(self, current: Evaluation, stage: int, start_with_cg: bool) -> tuple[Evaluation, bool]:
        """Run the switching rule at fixed weights. Returns (iterate, terminated)."""
        sw = self.settings.switching
        rule = SwitchingRule(self.settings.method, sw.n_cg, sw.tol, start_with_cg)
        d_old = None
        prev_mode = None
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
                ls, d = self._gn_iteration(current)
            new = ls.point
            step = float(np.linalg.norm(new.p - current.p))
            current = new
            self.current = current  # what an interrupt returns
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
            )
            self.history.append(rec)
            log.debug("%s", rec)
            if self.settings.callback is not None:
                self.settings.callback(rec)
        return current, True

    # ------------------------------------------------------------------ the solve
    def run(self, U0: np.ndarray, dt0: float) -> Solution:
        self.t_start = time.perf_counter()
        self.guess = {"controls": U0.tolist(), "dt": float(dt0)}
        p0 = clip(self.obj.pack(U0, dt0), self.obj.lower, self.obj.upper)
        current = self.obj.evaluate(p0)
        self.current = current
        status, message = Status.MAX_ITERATIONS, "iteration limit reached"
        pen = self.settings.penalty
        stage = 0
        try:
            while True:
                start_cg = stage == 0 or self.settings.restart_with_cg
                current, terminated = self._stage(current, stage, start_cg)
                self.current = current
                dt = current.p[-1]
                at_dt_max = dt >= self.problem.dt_bounds[1] * (1 - 1e-9)
                if not terminated:
                    status = Status.MAX_ITERATIONS
                    message = f"iteration limit ({self.settings.max_iterations}) reached"
                    r = np.abs(current.residual)
                    if at_dt_max and np.any(r > self.tol):
                        status = Status.UNREACHABLE
                        message += (f" with dt at its upper bound and the goal not reached "
                                    f"(residual {r.max():.3g}): it is likely out of reach "
                                    f"within N * dt_max = {self.N * dt:.4g} s"
                                    + self._binding_limits())
                    break
                # the re-simulated final state decides; the fixed-step one can only differ
                # from it by the integration error
                err = self._final_state_error(current)
                r_ref = np.abs(err.residual_resimulated)
                if np.all(r_ref <= self.tol):
                    status, message = self._optimality(current)
                    if status is Status.CONVERGED and self.cs:
                        decision = self._limits_decision(current)
                        if decision == "tightened":
                            current = self.obj.evaluate(current.p)
                            self.current = current
                            stage += 1
                            continue
                        if decision is not None:
                            status, message = Status.STALLED, decision
                    break
                r = np.abs(current.residual)
                gap = np.abs(err.residual - err.residual_resimulated)
                if (np.all(r <= self.tol) and np.any(gap > 0.5 * self.tol)
                        and self.refinements < self.max_refinements):
                    # The fixed-step map itself is off by a share of the tolerance
                    # (fast friction transients of large amplitude): no weight can fix
                    # that. Halve the substep and carry on from here.
                    current = self._refine_integrator(current)
                    self.current = current
                    stage += 1
                    continue
                r = np.maximum(r, r_ref)
                if self.weights.max() >= pen.q_max:
                    status, message = self._optimality(current)
                    # with dt at its upper bound and the goal missed, a QP that could not
                    # be certified (degenerate: a speed limit held at every substep) does
                    # not make the verdict less clear
                    unknown = at_dt_max and not np.isfinite(self._last_gain)
                    if status is Status.STALLED and not unknown:
                        break
                    if at_dt_max:
                        status = Status.UNREACHABLE
                        message = (f"goal not reached within N * dt_max = {self.N * dt:.4g} s: "
                                   f"residual {r.max():.3g} with dt at its upper bound"
                                   + self._binding_limits())
                    else:
                        status = Status.STALLED
                        message = (f"final-state residual {r.max():.3g} above tolerance at the "
                                   f"largest penalty weight {pen.q_max:g}")
                    break
                growth = np.clip(r / (pen.target * self.tol), pen.growth_min, pen.growth_max)
                growth[r <= pen.target * self.tol] = 1.0
                self.weights = np.minimum(self.weights * growth, pen.q_max)
                self.obj.weights = self.weights
                self.obj.rho = float(self.weights.max())
                # J changed with Q: re-evaluate the iterate at the new weights
                current = Evaluation(current.p, self.obj.value_of(dt, current.residual, current.violation),
                                     current.residual, violation=current.violation,
                                     cvals=current.cvals)
                self.current = current
                stage += 1
        except KeyboardInterrupt:
            # the last accepted iterate: every accepted step lowered J at the weights then
            # in force, so it is the best point of the current stage
            current = self.current
            status, message = Status.INTERRUPTED, "interrupted by the user; best iterate so far"
        return self._solution(current, status, message)

    def _limits_decision(self, current: Evaluation) -> str | None:
        """The DOP853 check of the path constraints at a converged iterate.

        None: within every limit. ``"tightened"``: a row overshoots between the samples
        and its margin was raised (solve on). Otherwise the message of a failed check.
        """
        t, X = self._dense_states(current)
        chk = self.cs.check(t, X)
        if chk["ok"]:
            return None
        sampled = self.cs.raw_values(current.cvals.X_sub).max(axis=0) if current.cvals is not None \
            else np.full(self.cs.rows, -np.inf)
        i = int(np.argmax(chk["excess"] / self.cs.tolerance))
        where = f"{self.cs.labels[i]} exceeded by {chk['worst'][i]:.3g} at t = {chk['time'][i]:.4f} s"
        if self.tightenings < self.max_tightenings and self.cs.tighten(chk["worst"], sampled):
            self.tightenings += 1
            log.info("limit violated between samples (%s): margin raised", where)
            return "tightened"
        return (f"the re-simulated motion leaves a limit: {where} (after "
                f"{self.tightenings} tightenings)")

    def _binding_limits(self) -> str:
        """', held by ...': the path-constraint rows with the largest multipliers in the
        last Gauss-Newton QP (what keeps the goal out of reach), or ''."""
        lam = self.qp.last_multipliers
        rows = getattr(self, "_qp_rows", np.zeros(0, int))
        if not (self.cs and lam.size and rows.size == lam.size and lam.max() > 0):
            return ""
        per_row: dict[int, float] = {}
        for r, l in zip(rows, lam):
            per_row[int(r)] = per_row.get(int(r), 0.0) + float(l)
        top = sorted(per_row.items(), key=lambda kv: -kv[1])[:2]
        names = " and ".join(self.cs.labels[r] for r, _ in top)
        return f"; binding: {names}"

    def _dense_states(self, current: Evaluation):
        if self._dense is None or not np.array_equal(self._dense[0], current.p):
            self._final_state_error(current)
        return self._dense[1], self._dense[2]

    def _optimality(self, current: Evaluation) -> tuple[Status, str]:
        """CONVERGED if no Gauss-Newton step still predicts a real decrease, else STALLED."""
        gain = self._gauss_newton_gain(current)
        self._last_gain = gain
        if not np.isfinite(gain):
            return Status.STALLED, (
                f"the {self.settings.method} rule stopped on small steps, but optimality "
                "could not be checked (the Gauss-Newton QP did not converge)"
            )
        if gain > self.settings.switching.stationarity_tol * max(1.0, abs(current.J)):
            return Status.STALLED, (
                f"the {self.settings.method} rule stopped on small steps, but a Gauss-Newton "
                f"step still predicts J lower by {gain:.3g}: not an optimum"
            )
        return Status.CONVERGED, "switching rule terminated; final state within tolerance"

    def _refine_integrator(self, current: Evaluation) -> Evaluation:
        """Continue on the same problem with half the RK4 substep."""
        integ = self.problem.integrator
        finer = replace(
            integ,
            step_rate=integ.step_rate / 2,
            max_substep=integ.max_substep / 2,
            substeps_fixed=None if integ.substeps_fixed is None else 2 * integ.substeps_fixed,
        )
        self.problem = self.problem.replace(integrator=finer)
        old = self.obj
        self.obj = Objective(self.problem, self.weights, self.settings.jacobians,
                             constraints=self.cs, rho=old.rho)
        self.obj.rollouts, self.obj.linearizations = old.rollouts, old.linearizations
        self.refinements += 1
        self._checked = None
        log.info("integration error above tolerance: RK4 substep halved (%d)", self.refinements)
        return self.obj.evaluate(current.p)

    def _final_state_error(self, current: Evaluation) -> FinalStateError:
        if self._checked is not None and np.array_equal(self._checked[0], current.p):
            return self._checked[1]
        U, dt = self.obj.unpack(current.p)
        # with path constraints the same DOP853 run samples the motion for their check
        dense = DENSE_POINTS if self.cs else 0
        X_ref, t_d, X_d = self.problem.resimulate(U, dt, dense_points=dense, rtol=1e-10, atol=1e-12)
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

    def _solution(self, current: Evaluation, status: Status, message: str) -> Solution:
        U, dt = self.obj.unpack(current.p)
        # the plain rollout, so that sol.states is exactly what problem.rollout gives
        states = self.problem.rollout(U, dt)
        err = self._final_state_error(current)
        if status is Status.CONVERGED and not (
            np.all(np.abs(err.residual_resimulated) <= self.tol)
        ):  # pragma: no cover - guarded in run(); kept as the last line of defence
            status, message = Status.STALLED, "re-simulated final state above tolerance"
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
