"""The penalised objective of the discrete problem and its gradient.

    J(p) = N dt + (x_N - x_f)^T Q (x_N - x_f),    p = [u_0, ..., u_{N-1}, dt]

The gradient comes from Bryson's costate recursion through the exact interval Jacobians:
``lambda_N = 2 Q r``, ``dJ/du_k = B_k^T lambda_{k+1}``, ``dJ/d dt = N + sum_k c_k^T lambda_{k+1}``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..integration import costate_gradient
from ..problem import Linearization, TimeOptimalProblem


@dataclass
class Evaluation:
    """J and what it was computed from at one point p."""

    p: np.ndarray
    J: float
    residual: np.ndarray  # x_N - x_f, shape (n,)
    lin: Linearization | None = None
    gradient: np.ndarray | None = None  # shape (N m + 1,)


class Objective:
    """J(p) for one problem and one set of penalty weights, counting the work done.

    Parameters
    ----------
    problem : TimeOptimalProblem
    weights : ndarray, shape (n,)
        Diagonal of Q.
    jacobians : str or None
        Linearisation method; default the problem's.
    """

    def __init__(self, problem: TimeOptimalProblem, weights: np.ndarray, jacobians: str | None = None):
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
        other = Objective(problem, self.weights, self.jacobians)
        other.rollouts, other.linearizations = self.rollouts, self.linearizations
        return other

    def reweight(self, weights: np.ndarray, current: Evaluation) -> Evaluation:
        """Put new weights in force; returns ``current`` valued at them (J changes with Q,
        the residual does not)."""
        self.weights = weights
        dt = float(current.p[-1])
        # the gradient depends on Q; the iteration that follows linearises afresh
        return replace(current, J=self.value_of(dt, current.residual), lin=None, gradient=None)

    def unpack(self, p: np.ndarray) -> tuple[np.ndarray, float]:
        """(controls (N, m), dt) from p (N m + 1,)."""
        return p[:-1].reshape(self.N, self.m), float(p[-1])

    def pack(self, controls: np.ndarray, dt: float) -> np.ndarray:
        return np.concatenate((np.ravel(controls), [dt]))

    def value_of(self, dt: float, residual: np.ndarray) -> float:
        return float(self.N * dt + residual @ (self.weights * residual))

    def evaluate(self, p: np.ndarray) -> Evaluation:
        """J at p by one rollout."""
        U, dt = self.unpack(p)
        self.rollouts += 1
        xN = self.problem.rollout(U, dt)[-1]
        r = xN - self.xf
        return Evaluation(p, self.value_of(dt, r), r)

    def linearize(self, p: np.ndarray) -> Evaluation:
        """J, the interval Jacobians and the gradient dJ/dp at p."""
        U, dt = self.unpack(p)
        self.linearizations += 1
        lin = self.problem.linearize(U, dt, self.jacobians)
        r = lin.final_state - self.xf
        gu, gdt = costate_gradient(lin.A, lin.B, lin.c, 2.0 * self.weights * r)
        grad = np.concatenate((gu.ravel(), [gdt + self.N]))
        return Evaluation(p, self.value_of(dt, r), r, lin, grad)
