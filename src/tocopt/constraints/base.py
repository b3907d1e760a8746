"""The constraint concept: path constraints ``g(x(t)) <= 0`` on the motion.

Each kind (one module per kind, as in TOPP-RA) is a :class:`PathConstraint`: a few rows
``g(x)`` of a state and their state Jacobian ``dg/dx``. It knows nothing of the control
grid. :class:`ConstraintSet` samples every kind along the motion and chains ``dg/dx``
with the state sensitivities ``dx/dp`` at the samples, so that the Gauss-Newton QP gets
linear inequalities ``G dp <= h`` and the line search a violation measure; the solver
loop sees only the set, never a kind (a clearance kind plugs in the same way).

Samples. The fixed-step map integrates each interval with ``S`` RK4 substeps; the states
at every substep are evaluated (one substep rollout, the cost of a rollout). For each
interval and each row the sample where that row's ``g`` is largest (a substep or the
interval's end knot) is the row's sample there, so a speed that peaks between two knots
is held at its peak, not only at the knots. Only rows whose value is within ``near`` of
the limit enter the QP (a working set); the others cannot become active within one
trust-region step (and if they do, the line search's violation measure sees them and
the next linearisation takes them in). Between substeps the continuous motion can still
overshoot by ``|g''| h^2 / 8``; the solver checks the DOP853 re-simulation at 20 points
per interval and, where it finds a violation, tightens that row by a margin
(:meth:`ConstraintSet.tighten`) and continues.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..integration import linearize as _linearize
from ..integration import rollout as _rollout

__all__ = ["PathConstraint", "ConstraintSet", "ConstraintLinearization", "ConstraintValues"]


class PathConstraint:
    """One kind of path constraint: ``rows`` functions ``g_i(x) <= 0`` of the state.

    Subclasses set the attributes and implement :meth:`values` and :meth:`state_jacobian`.

    Attributes
    ----------
    name : str
        The kind, e.g. ``"joint range"``.
    rows : int
        Number of rows.
    labels : list of str, length rows
        What each row means, for messages ("joint 'elbow' upper range").
    joints : ndarray of int, shape (rows,)
        The joint each row belongs to (-1 if none).
    tolerance : ndarray, shape (rows,)
        Largest ``g`` accepted in the DOP853 check, in the row's units.
    near : ndarray, shape (rows,)
        Rows with ``g > -near`` enter the QP's working set.
    """

    name: str = "constraint"
    rows: int = 0
    labels: list
    joints: np.ndarray
    tolerance: np.ndarray
    near: np.ndarray

    def values(self, X: np.ndarray) -> np.ndarray:
        """g at states X (k, n): shape (k, rows), in the row's units."""
        raise NotImplementedError

    def state_jacobian(self, X: np.ndarray) -> np.ndarray:
        """dg/dx at states X (k, n): shape (k, rows, n)."""
        raise NotImplementedError

    def describe(self) -> dict:
        return {"kind": self.name, "rows": list(self.labels)}


@dataclass
class ConstraintValues:
    """g over a motion's substeps.

    Attributes
    ----------
    X_sub : ndarray, shape (N S + 1, n)
        States at every RK4 substep (``X_sub[k S]`` is knot k).
    values : ndarray, shape (N S + 1, rows)
        g + margin at each of them.
    sample : ndarray of int, shape (N, rows)
        Per interval and row, the substep index where g is largest (in ``1 + k S ..
        (k + 1) S``).
    worst : ndarray, shape (N, rows)
        g + margin there.
    violation : float
        Sum of ``max(0, worst)``: the line search's violation measure.
    """

    X_sub: np.ndarray
    S: int
    values: np.ndarray
    sample: np.ndarray
    worst: np.ndarray
    violation: float


@dataclass
class ConstraintLinearization:
    """The working set at one point: ``g + G dp <= 0`` to first order.

    Attributes
    ----------
    G : ndarray, shape (k, N m + 1)
        dg/dp of the working-set rows.
    g : ndarray, shape (k,)
        Their values (with margin).
    rows : ndarray of int, shape (k,)
        Which row of the set each one is.
    samples : ndarray of int, shape (k,)
        Substep index of each.
    violated_gradient : ndarray, shape (N m + 1,)
        ``sum of dg/dp`` over the violated samples (the gradient of the violation).
    """

    G: np.ndarray
    g: np.ndarray
    rows: np.ndarray
    samples: np.ndarray
    violated_gradient: np.ndarray


class ConstraintSet:
    """All path constraints of one solve, with their margins.

    Parameters
    ----------
    kinds : sequence of PathConstraint
    """

    def __init__(self, kinds) -> None:
        self.kinds = tuple(kinds)
        self.rows = int(sum(k.rows for k in self.kinds))
        self.labels = [lab for k in self.kinds for lab in k.labels]
        self.joints = np.concatenate([k.joints for k in self.kinds]) if self.kinds else np.zeros(0, int)
        self.tolerance = np.concatenate([k.tolerance for k in self.kinds]) if self.kinds else np.zeros(0)
        self.near = np.concatenate([k.near for k in self.kinds]) if self.kinds else np.zeros(0)
        #: per row: how far inside its limit the QP holds the samples (see tighten)
        self.margin = np.zeros(self.rows)

    def __bool__(self) -> bool:
        return self.rows > 0

    # ------------------------------------------------------------------ values
    def raw_values(self, X: np.ndarray) -> np.ndarray:
        """g of every row at states X (k, n), without margin: shape (k, rows)."""
        return np.concatenate([k.values(X) for k in self.kinds], axis=1)

    def state_jacobian(self, X: np.ndarray) -> np.ndarray:
        """dg/dx of every row at X (k, n): shape (k, rows, n)."""
        return np.concatenate([k.state_jacobian(X) for k in self.kinds], axis=1)

    def evaluate(self, problem, U: np.ndarray, dt: float) -> ConstraintValues:
        """Roll out at substep resolution and evaluate every row at every substep.

        The substep rollout repeats each control S times over intervals of dt / S: the
        same RK4 arithmetic as :meth:`TimeOptimalProblem.rollout`, so ``X_sub[::S]`` is
        its result.
        """
        S = problem.substeps(dt)
        N = U.shape[0]
        X_sub = _rollout(problem.workspace().dynamics, np.array(problem.x0),
                         np.repeat(U, S, axis=0), dt / S, 1)
        vals = self.raw_values(X_sub) + self.margin
        # per interval k the substeps 1 + kS .. (k+1)S (knot 0 is the given start)
        blocks = vals[1:].reshape(N, S, self.rows)
        j = np.argmax(blocks, axis=1)  # (N, rows)
        sample = 1 + np.arange(N)[:, None] * S + j
        worst = np.take_along_axis(blocks, j[:, None, :], axis=1)[:, 0, :]
        violation = float(np.maximum(worst, 0.0).sum())
        return ConstraintValues(X_sub, S, vals, sample, worst, violation)

    # ------------------------------------------------------------------ Jacobians
    def linearize(self, problem, U: np.ndarray, dt: float, cv: ConstraintValues,
                  lin, all_rows: bool = False) -> ConstraintLinearization:
        """dg/dp of the working-set rows at their samples.

        Parameters
        ----------
        problem : TimeOptimalProblem
        U : ndarray, shape (N, m); dt : float
        cv : ConstraintValues
            From :meth:`evaluate` at the same point.
        lin : Linearization
            Interval Jacobians A_k, B_k, c_k at the same point.
        all_rows : bool
            Every (interval, row) sample, not only those within ``near`` (for tests).
        """
        N, m = U.shape
        S = cv.S
        nv = N * m + 1
        if all_rows:
            mask = np.ones_like(cv.worst, dtype=bool)
        else:
            mask = cv.worst > -self.near[None, :]
        ks, rows = np.nonzero(mask)
        samples = cv.sample[ks, rows]
        if ks.size == 0:
            return ConstraintLinearization(np.zeros((0, nv)), np.zeros(0), rows, samples,
                                           np.zeros(nv))
        # state sensitivities at the knots, P_k = dx_k/dp, forward: P_{k+1} = A_k P_k + ...
        kmax = int(ks.max()) + 1
        n = lin.A.shape[1]
        P = np.zeros((kmax + 1, n, nv))
        for k in range(kmax):
            P[k + 1] = lin.A[k] @ P[k]
            P[k + 1, :, k * m:(k + 1) * m] += lin.B[k]
            P[k + 1, :, -1] += lin.c[k]
        dyn = problem.workspace().dynamics
        X = cv.X_sub[::S]
        sens: dict[int, np.ndarray] = {}
        for t in np.unique(samples):
            k, j = divmod(int(t) - 1, S)
            j += 1  # substeps into interval k: 1..S
            if j == S:
                sens[int(t)] = P[k + 1]
                continue
            # the state j substeps into interval k, as a map of (x_k, u_k, dt)
            _, A1, B1, c1 = _linearize(dyn, X[k], U[k][None, :], dt * j / S, j)
            Pt = A1[0] @ P[k]
            Pt[:, k * m:(k + 1) * m] += B1[0]
            Pt[:, -1] += (j / S) * c1[0]
            sens[int(t)] = Pt
        Jx = self.state_jacobian(cv.X_sub[samples])  # (k, rows_all, n)
        G = np.empty((ks.size, nv))
        for i, (t, r) in enumerate(zip(samples, rows)):
            G[i] = Jx[i, r] @ sens[int(t)]
        g = cv.worst[ks, rows]
        violated = g > 0
        vg = G[violated].sum(axis=0) if violated.any() else np.zeros(nv)
        return ConstraintLinearization(G, g, rows, samples, vg)

    # ------------------------------------------------------------------ checks
    def check(self, t_dense: np.ndarray, X_dense: np.ndarray) -> dict:
        """Worst raw g of every row over a dense (re-simulated) motion.

        Returns ``{"worst": (rows,), "time": (rows,), "ok": bool, "excess": (rows,)}``
        where excess is ``max(0, worst - tolerance)``.
        """
        vals = self.raw_values(X_dense)
        idx = np.argmax(vals, axis=0)
        worst = vals[idx, np.arange(self.rows)]
        excess = np.maximum(worst - self.tolerance, 0.0)
        return {"worst": worst, "time": t_dense[idx], "ok": bool(np.all(excess <= 0)),
                "excess": excess}

    def tighten(self, worst_dense: np.ndarray, worst_sampled: np.ndarray) -> bool:
        """Hold the rows that the dense check found violated further inside.

        ``worst_dense`` is the DOP853 maximum of each row, ``worst_sampled`` the maximum
        over the substep samples (both without margin). The margin grows by the gap
        between them plus half the row's tolerance. Returns whether any margin changed.
        """
        bad = worst_dense > self.tolerance
        if not bad.any():
            return False
        gap = np.maximum(worst_dense - np.minimum(worst_sampled, 0.0), 0.0)
        self.margin[bad] += gap[bad] + 0.5 * self.tolerance[bad]
        return True
