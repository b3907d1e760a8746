"""The penalised objective of the discrete problem and its gradient.

    J(p) = N dt + (x_N - x_f)^T Q (x_N - x_f),    p = [u_0, ..., u_{N-1}, dt]

The gradient comes from Bryson's costate recursion through the exact interval Jacobians:
``lambda_N = 2 Q r``, ``dJ/du_k = B_k^T lambda_{k+1}``, ``dJ/d dt = N + sum_k c_k^T lambda_{k+1}``.

With path constraints (:class:`tocopt.problem.constraints.ConstraintSet`) the value the line
searches compare is the merit ``J + rho V(p)``, ``V`` the summed squared violation of the
sampled constraints (zero wherever they hold, so J itself on feasible points) and
``rho`` the largest terminal weight: a limit is priced like the goal. This is how CG
steps respect the limits (their direction is the merit's gradient and their line search
the merit's). Gauss-Newton steps hold the linearised limits as hard rows of the QP; the
quadratic price only judges their nonlinear remainder, which vanishes as the steps
shrink. (An exact L1 price above the QP's multipliers cut the UR5's Gauss-Newton steps
to alpha ~ 0.05 for 150 iterations: at Q = 1e4 the multipliers are ~1e4, and any
nonlinear overshoot of a limit was priced like that.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from tocopt.model.integration import costate_gradient
from tocopt.problem.time_optimal import Linearization, TimeOptimalProblem


@dataclass
class Evaluation:
    """J and what it was computed from at one point p."""

    p: np.ndarray
    J: float
    residual: np.ndarray  # x_N - x_f, shape (n,)
    lin: Linearization | None = None
    gradient: np.ndarray | None = None  # shape (N m + 1,)
    violation: float = 0.0  # V(p): summed path-constraint violation (see module doc)
    cvals: Any = None  # ConstraintValues at p, if the problem has path constraints
    clin: Any = None  # ConstraintLinearization at p (with lin)


class Objective:
    """J(p) for one problem and one set of penalty weights, counting the work done.

    Parameters
    ----------
    problem : TimeOptimalProblem
    weights : ndarray, shape (n,)
        Diagonal of Q.
    jacobians : str or None
        Linearisation method; default the problem's.
    constraints : ConstraintSet, optional
        Path constraints; their violation enters the value with price ``rho``.
    rho : float
        Price of the squared violation (like a terminal weight: J per rad^2, or per
        squared share of a speed limit).
    """

    def __init__(self, problem: TimeOptimalProblem, weights: np.ndarray, jacobians: str | None = None,
                 constraints=None, rho: float = 10.0):
        self.constraints = constraints if constraints else None
        self.rho = float(rho)
        self.problem = problem
        self.weights = np.array(weights, dtype=float)
        self.jacobians = jacobians or problem.jacobians
        self.N, self.m = problem.N, problem.m
        self.xf = np.array(problem.xf)
        self.rollouts = 0
        self.linearizations = 0
        lo = np.concatenate((np.tile(problem.u_lower, self.N), [problem.dt_bounds[0]]))
        hi = np.concatenate((np.tile(problem.u_upper, self.N), [problem.dt_bounds[1]]))
        self.lower, self.upper = lo, hi

    def for_problem(self, problem: TimeOptimalProblem) -> "Objective":
        """The same objective (weights, Jacobian method, work counters) on another
        problem with the same variables, e.g. one with a finer integrator."""
        other = Objective(problem, self.weights, self.jacobians, self.constraints, self.rho)
        other.rollouts, other.linearizations = self.rollouts, self.linearizations
        return other

    def reweight(self, weights: np.ndarray, current: Evaluation) -> Evaluation:
        """Put new weights in force; returns ``current`` valued at them (J changes with Q,
        the residual does not)."""
        self.weights = weights
        # the violation is priced like the goal (see the module docstring)
        self.rho = float(np.max(weights))
        dt = float(current.p[-1])
        # the gradient depends on Q; the iteration that follows linearises afresh
        return replace(current, J=self.value_of(dt, current.residual, current.violation),
                       lin=None, gradient=None)

    def unpack(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(controls (N, m), dt) from p (N m + 1,)."""
        return p[:-1].reshape(self.N, self.m), float(p[-1])

    def pack(self, controls: np.ndarray, dt: float) -> np.ndarray:
        return np.concatenate((np.ravel(controls), [dt]))

    def value_of(self, dt: float, residual: np.ndarray, violation: float = 0.0) -> float:
        return float(self.N * dt + residual @ (self.weights * residual) + self.rho * violation)

    def evaluate(self, p: np.ndarray) -> Evaluation:
        """J at p by one rollout (at substep resolution when there are path constraints:
        the same arithmetic, see :meth:`ConstraintSet.evaluate`)."""
        U, dt = self.unpack(p)
        self.rollouts += 1
        if self.constraints is None:
            xN = self.problem.rollout(U, dt)[-1]
            r = xN - self.xf
            return Evaluation(p, self.value_of(dt, r), r)
        cv = self.constraints.evaluate(self.problem, U, dt)
        r = cv.X_sub[-1] - self.xf
        return Evaluation(p, self.value_of(dt, r, cv.violation), r, violation=cv.violation,
                          cvals=cv)

    def linearize(self, p: np.ndarray, cvals=None) -> Evaluation:
        """J, the interval Jacobians and the gradient dJ/dp at p (with the path
        constraints' working set and the gradient of their violation, if any).

        ``cvals``: the constraint values that :meth:`evaluate` found at this same p
        (saves the substep rollout)."""
        U, dt = self.unpack(p)
        self.linearizations += 1
        keep = {} if self.constraints is not None else None
        lin = self.problem.linearize(U, dt, self.jacobians, keep=keep)
        r = lin.final_state - self.xf
        gu, gdt = costate_gradient(lin.A, lin.B, lin.c, 2.0 * self.weights * r)
        grad = np.concatenate((gu.ravel(), [gdt + self.N]))
        if self.constraints is None:
            return Evaluation(p, self.value_of(dt, r), r, lin, grad)
        if "X_sub" in keep:  # the linearisation's own substeps (analytic Jacobians)
            cv = self.constraints.values_of(keep["X_sub"], self.problem.substeps(dt), self.N)
        elif cvals is not None:
            cv = cvals
        else:
            cv = self.constraints.evaluate(self.problem, U, dt)
        clin = self.constraints.linearize(self.problem, U, dt, cv, keep.get("G"))
        grad = grad + self.rho * clin.violated_gradient
        return Evaluation(p, self.value_of(dt, r, cv.violation), r, lin, grad,
                          violation=cv.violation, cvals=cv, clin=clin)
