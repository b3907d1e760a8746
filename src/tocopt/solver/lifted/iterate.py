"""The lifted iterate: controls, interval width and node states, with the interval
flows evaluated from the nodes.

Interval k maps its node state ``x_k`` with the control ``u_k`` over ``dt`` to
``F(x_k, u_k, dt)`` by the problem's own fixed-step integrator (the same substeps as a
rollout), so that nodes equal to a rollout's states give that rollout's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LiftedIterate", "evaluate", "linearize", "rollout_nodes", "path_violation"]


@dataclass(frozen=True)
class LiftedIterate:
    """One point of the lifted problem and its interval flows.

    Attributes
    ----------
    U : ndarray, shape (N, m)
        Controls [N m].
    dt : float
        Interval width [s].
    X : ndarray, shape (N, n)
        Node states; row 0 is the fixed start x_0, rows 1 .. N-1 the iterated nodes
        (positions [rad], velocities [rad/s] for a robot).
    ends : ndarray, shape (N, n)
        ``F(X[k], U[k], dt)``, the state at the end of each interval.
    xf : ndarray, shape (n,)
        The goal.
    A, B, c : ndarray or None
        Jacobians of each interval's flow at its node: (N, n, n), (N, n, m), (N, n);
        None for an iterate evaluated without them.
    path : float
        ``sum max(g, 0)`` of the path constraints' rows at the nodes 1 .. N-1 (0 without
        them, :func:`path_violation`).
    """

    U: np.ndarray
    dt: float
    X: np.ndarray
    ends: np.ndarray
    xf: np.ndarray
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    c: np.ndarray | None = None
    path: float = 0.0

    @property
    def defects(self) -> np.ndarray:
        """``F(x_k, u_k, dt) - x_{k+1}`` for k = 0 .. N-2, shape (N - 1, n)."""
        return self.ends[:-1] - self.X[1:]

    @property
    def residual(self) -> np.ndarray:
        """``F(x_{N-1}, u_{N-1}, dt) - x_f``, shape (n,)."""
        return self.ends[-1] - self.xf

    @property
    def violation(self) -> float:
        """``|defects|_1 + |residual|_1`` plus the path rows' excess at the nodes: what
        the merit prices."""
        return float(np.abs(self.defects).sum() + np.abs(self.residual).sum()) + self.path

    @property
    def infeasibility(self) -> float:
        """The largest defect or goal residual, max-norm."""
        return float(max(np.abs(self.defects).max(initial=0.0), np.abs(self.residual).max()))


def _interval_count(problem, dt: float) -> int:
    return problem.substeps(dt)


def evaluate(problem, U: np.ndarray, dt: float, X: np.ndarray) -> LiftedIterate:
    """The flows of every interval from its node (N one-interval integrations: the cost
    of one rollout), without Jacobians."""
    dyn = problem.workspace().dynamics
    ends = dyn.rollout_apart(X, U, dt, _interval_count(problem, dt))
    return LiftedIterate(U, float(dt), X, ends, np.array(problem.xf, dtype=float))


def linearize(problem, U: np.ndarray, dt, X: np.ndarray, substeps: int | None = None) -> LiftedIterate:
    """The flows of every interval from its node and their exact Jacobians
    (the problem's integrator, analytic for a robot). ``dt``: a float, or one width per
    interval (N,) (intervals perturbed apart, for difference Hessians; the iterate then
    records the first); ``substeps``: the RK4 substeps per interval (default the
    problem's at dt)."""
    dyn = problem.workspace().dynamics
    dts = np.broadcast_to(np.asarray(dt, dtype=float), (X.shape[0],))
    S = _interval_count(problem, float(dts[0])) if substeps is None else substeps
    if np.all(dts == dts[0]):
        ends, A, B, c = dyn.linearize_apart(X, U, float(dts[0]), S)
    else:
        N, n = X.shape
        ends, A = np.empty_like(X), np.empty((N, n, n))
        B, c = np.empty((N, n, U.shape[1])), np.empty((N, n))
        for k in range(N):
            ends[k], A[k], B[k], c[k] = (
                a[0] for a in dyn.linearize_apart(X[k : k + 1], U[k : k + 1], float(dts[k]), S))
    return LiftedIterate(U, float(dts[0]), X, ends, np.array(problem.xf, dtype=float), A, B, c)


def rollout_nodes(problem, U: np.ndarray, dt: float) -> np.ndarray:
    """Nodes on the rollout of (U, dt): rows 0 .. N-1 of ``problem.rollout``, shape (N, n),
    so that every defect is zero and the lifted iterate is the single-shooting one."""
    return np.array(problem.rollout(U, dt)[:-1])


def path_violation(cs, X: np.ndarray) -> float:
    """``sum max(g, 0)`` of the rows of the constraint set ``cs`` (with its margins) at the
    nodes X[1:] (the start is given); 0 for an empty set."""
    if not cs:
        return 0.0
    return float(np.maximum(cs.raw_values(X[1:]) + cs.margin, 0.0).sum())
