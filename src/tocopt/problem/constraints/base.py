"""The constraint concept: path constraints ``g(x(t)) <= 0`` on the motion.

Each kind (one module per kind, as in TOPP-RA) is a :class:`PathConstraint`: a few rows
``g(x)`` of a state and their state Jacobian ``dg/dx``. It knows nothing of the control
grid. :class:`ConstraintSet` samples every kind along the motion and chains ``dg/dx``
with the state sensitivities ``dx/dp`` at the samples, so that the Gauss-Newton QP gets
linear inequalities ``G dp <= h`` and the line search a violation measure; the solver
loop sees only the set, never a kind (a clearance kind plugs in the same way).

Samples. The fixed-step map integrates each interval with ``S`` RK4 substeps; the states
at every substep are evaluated (one substep rollout, the cost of a rollout). For each
interval, a row within ``near`` of its limit enters the QP (a working set) at the substep
where it peaks, the substeps either side and the interval's two knots, and at every
substep where it is within ``tight`` of it (by default: where it is violated), so a speed that
peaks between two knots, or cruises at its limit, is held there, not only at the knots
(holding only one sample per interval let the neighbouring substeps rise above the limit
after each step: the UR5's Gauss-Newton steps were then cut to alpha ~ 0.01; holding every
substep within ``near`` gave 700 rows and 0.3 s per QP). Rows farther away cannot become active within one
trust-region step (and if they do, the line search's violation measure sees them and
the next linearisation takes them in). Between substeps the continuous motion can still
overshoot by ``|g''| h^2 / 8``; the solver checks the DOP853 re-simulation at 20 points
per interval and, where it finds a violation, tightens that row by a margin
(:meth:`ConstraintSet.tighten`) and continues.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from scipy.sparse import csr_matrix

from tocopt.model.integration import linearize as _linearize
from tocopt.model.integration import substep_rollout as _substep_rollout

__all__ = ["PathConstraint", "ConstraintSet", "ConstraintLinearization", "ConstraintValues"]


class PathConstraint(ABC):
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
        A row whose peak over an interval is above ``-near`` enters the QP's working set
        at that peak.
    tight : ndarray, shape (rows,)
        ... and at every substep where it is above ``-tight``.
    """

    name: str = "constraint"
    rows: int = 0
    labels: list
    joints: np.ndarray
    tolerance: np.ndarray
    near: np.ndarray
    tight: np.ndarray

    @abstractmethod
    def values(self, X: np.ndarray) -> np.ndarray:
        """g at states X (k, n): shape (k, rows), in the row's units."""

    @abstractmethod
    def state_jacobian(self, X: np.ndarray) -> np.ndarray:
        """dg/dx at states X (k, n): shape (k, rows, n)."""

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
        Sum of ``max(0, g)^2`` over every substep and row: the line search's violation
        measure.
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
        ``sum of 2 g dg/dp`` over the violated samples (the gradient of the violation).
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
        self.tight = np.concatenate([k.tight for k in self.kinds]) if self.kinds else np.zeros(0)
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

        The substep rollout (:func:`tocopt.model.integration.substep_rollout`) is the same RK4
        arithmetic as :meth:`TimeOptimalProblem.rollout`, recording every substep, so
        ``X_sub[::S]`` is its result.
        """
        S = problem.substeps(dt)
        X_sub = _substep_rollout(problem.workspace().dynamics, np.array(problem.x0), U, dt, S)
        return self.values_of(X_sub, S, U.shape[0])

    def values_of(self, X_sub: np.ndarray, S: int, N: int) -> ConstraintValues:
        """:meth:`evaluate` on substep states already computed, X_sub (N S + 1, n)."""
        vals = self.raw_values(X_sub) + self.margin
        # per interval k the substeps 1 + kS .. (k+1)S (knot 0 is the given start)
        blocks = vals[1:].reshape(N, S, self.rows)
        j = np.argmax(blocks, axis=1)  # (N, rows)
        sample = 1 + np.arange(N)[:, None] * S + j
        worst = blocks[np.arange(N)[:, None], j, np.arange(self.rows)]
        # the worst values cover every substep: nowhere above zero, the sum of squares is
        # exactly 0.0 (the case of a solve whose limits do not bind), not worth a pass
        # over all of them on every evaluation
        if worst.max(initial=-np.inf) <= 0.0:
            violation = 0.0
        else:
            violation = float(np.square(np.maximum(vals[1:], 0.0)).sum())
        return ConstraintValues(X_sub, S, vals, sample, worst, violation)

    # ------------------------------------------------------------------ Jacobians
    def linearize(self, problem, U: np.ndarray, dt: float, cv: ConstraintValues,
                  G_sub=None, all_rows: bool = False) -> ConstraintLinearization:
        """dg/dp of the working set: each interval's peak of every row within ``near`` of
        its limit, and every substep within ``tight`` of it.

        The substep sensitivities ``dx_t/dp`` come from the exact Jacobians of every RK4
        substep (one linearisation of the substep map: the RK4 stages of the problem's
        own linearisation) chained forward, ``P_{t+1} = A_t P_t + B_t E_k + c_t e_dt``,
        up to the last sample needed.

        Parameters
        ----------
        problem : TimeOptimalProblem
        U : ndarray, shape (N, m); dt : float
        cv : ConstraintValues
            From :meth:`evaluate` at the same point.
        G_sub : ndarray, shape (N S, n + m + 1, n + m + 1), optional
            The substep Jacobians that :func:`tocopt.model.integration.linearize` keeps (its
            ``keep["G"]``); computed here if not given.
        all_rows : bool
            Every (substep, row), not only those within ``near`` (for tests).
        """
        N, m = U.shape
        S = cv.S
        nv = N * m + 1
        vals = cv.values[1:]  # substeps 1 .. N S (state 0 is the given start)
        if not all_rows and self._none_near(cv):
            # an empty working set (limits far away, as on the MK2 paper case): nothing
            # to chain; the same empty result as the masks below would give
            empty = np.zeros(0, dtype=np.intp)
            return ConstraintLinearization(np.zeros((0, nv)), np.zeros(0), empty, empty + 1,
                                           np.zeros(nv))
        if all_rows:
            mask = np.ones_like(vals, dtype=bool)
        else:
            # every substep within `tight` of a limit, and each interval's peak within
            # `near` (a row approaching its limit is held where it peaks)
            mask = vals > -self.tight[None, :]
            peak = cv.worst > -self.near[None, :]
            kk, rr = np.nonzero(peak)
            t = cv.sample[kk, rr] - 1
            mask[t, rr] = True
            # and the substeps either side of the peak (where it moves to after a step)
            # and the interval's two knots: a row's extremes over an interval are at its
            # ends or where it is stationary, so that a row flat at its limit (a speed
            # cruising on it) cannot be tilted past it at the ends
            mask[np.maximum(t - 1, 0), rr] = True
            mask[np.minimum(t + 1, vals.shape[0] - 1), rr] = True
            mask[(kk + 1) * cv.S - 1, rr] = True
            start = kk * cv.S - 1
            mask[start[start >= 0], rr[start >= 0]] = True
        ts, rows = np.nonzero(mask)
        ts = ts + 1
        if ts.size == 0:
            return ConstraintLinearization(np.zeros((0, nv)), np.zeros(0), rows, ts,
                                           np.zeros(nv))
        G, _ = self.sample_jacobians(problem, U, dt, S, ts, rows, cv.X_sub, G_sub)
        g = vals[ts - 1, rows]
        violated = g > 0
        vg = 2.0 * g[violated] @ G[violated] if violated.any() else np.zeros(nv)
        return ConstraintLinearization(G, g, rows, ts, vg)

    def sample_jacobians(self, problem, U: np.ndarray, dt: float, S: int, samples: np.ndarray,
                         rows: np.ndarray, X_sub: np.ndarray | None = None, G_sub=None,
                         final: bool = False, reuse: dict | None = None):
        """dg/dp of the given (substep, row) samples, and with ``final`` dx_N/dp too.

        The substep sensitivities ``dx_t/dp`` are the exact Jacobians of every RK4 substep
        chained forward, ``P_{t+1} = A_t P_t + B_t E_k + c_t e_dt`` (``c_t`` per unit of
        dt), up to the last sample (with ``final``: to the end, where ``P`` is dx_N/dp).
        The substep count S is given, not taken from dt, so that the Newton step's
        differences (:mod:`tocopt.solver.steps.newton`) compare the same map.

        Parameters
        ----------
        problem : TimeOptimalProblem
        U : ndarray, shape (N, m); dt : float; S : int
        samples, rows : ndarray of int, shape (k,)
            Substep index (1 .. N S) and row of each sample.
        X_sub : ndarray, shape (N S + 1, n), optional
            The substep states at (U, dt, S); otherwise those of the substep
            linearisation (or of a substep rollout, with ``G_sub``).
        G_sub : ndarray, shape (N S, n + m + 1, n + m + 1), optional
            The substep Jacobians that :func:`tocopt.model.integration.linearize` keeps.
        reuse : dict, optional
            For differences around one point (the Newton step's), with ``final`` and
            neither X_sub nor G_sub: an empty dict is filled with this call's substep
            Jacobians, states and sensitivities; a filled one lets a call whose controls
            differ from that point's from interval k on (same dt and S, same samples)
            take the first k S substeps from it, linearising and chaining only the rest.

        Returns
        -------
        G : ndarray, shape (k, N m + 1)
        P : ndarray, shape (n, N m + 1) or None
            dx_N/dp with ``final``.
        """
        N, m = U.shape
        nv = N * m + 1
        samples = np.asarray(samples, dtype=np.intp)
        tmax = N * S if final else int(samples.max(initial=0))
        n = problem.n
        if tmax == 0:
            return np.zeros((samples.size, nv)), None
        use = reuse if (reuse is not None and final and X_sub is None and G_sub is None) else None
        k0 = 0  # the intervals before k0 are the reused point's
        if use and use["S"] == S and use["dt"] == dt and np.array_equal(use["samples"], samples):
            changed = np.flatnonzero(np.any(U != use["U"], axis=1))
            k0 = N if changed.size == 0 else int(changed[0])
        t0 = k0 * S  # the substeps taken from the reused point
        if G_sub is not None:
            A, B, c = G_sub[:, :n, :n], G_sub[:, :n, n:n + m], G_sub[:, :n, -1]
        else:
            kmax = (tmax - 1) // S + 1  # intervals touched
            dyn = problem.workspace().dynamics
            if k0:
                A, B, c, X_lin = use["A"][:t0], use["B"][:t0], use["c"][:t0], use["X"][:t0 + 1]
            if k0 < kmax:
                # one substep per interval of width dt / S: its states are the substep states
                x_start = use["X"][t0] if k0 else np.array(problem.x0)
                X2, A2, B2, c2 = _linearize(dyn, x_start, np.repeat(U[k0:kmax], S, axis=0),
                                            dt / S, 1)
                c2 = c2 / S  # d/dh with h = dt / S  ->  d/d dt
                if k0:
                    A, B, c = (np.concatenate((A, A2)), np.concatenate((B, B2)),
                               np.concatenate((c, c2)))
                    X_lin = np.concatenate((X_lin, X2[1:]))
                else:
                    A, B, c, X_lin = A2, B2, c2, X2
            if X_sub is None:
                X_sub = X_lin
        if X_sub is None:
            X_sub = _substep_rollout(problem.workspace().dynamics, np.array(problem.x0), U, dt, S)
        # The sensitivities are chained with dt as their first column: dx_t/dp vanishes
        # on the controls of the intervals after t's, so each substep multiplies only the
        # leading 1 + (k + 1) m columns (the zeros beyond stay zero). Each needed substep's
        # sensitivity goes into one array, slot by slot in time order.
        times = np.unique(samples)
        slot = np.full(tmax + 1, -1, dtype=np.intp)
        slot[times] = np.arange(times.size)
        sens = np.empty((times.size, n, nv))
        if k0:
            done = int(np.searchsorted(times, t0, side="right"))
            sens[:done] = use["sens"][:done]
        P = use["P"][k0].copy() if k0 else np.zeros((n, nv))
        P_bounds = None
        if use is not None and not use:
            P_bounds = np.empty((N + 1, n, nv))
        for t in range(t0, tmax):
            k = t // S
            if P_bounds is not None and t % S == 0:
                P_bounds[k] = P
            w = 1 + (k + 1) * m
            P[:, :w] = A[t] @ P[:, :w]
            P[:, 1 + k * m:w] += B[t]
            P[:, 0] += c[t]
            if slot[t + 1] >= 0:
                sens[slot[t + 1]] = P
        if P_bounds is not None:
            P_bounds[N] = P
            use.update(U=np.array(U, copy=True), dt=dt, S=S, samples=samples.copy(), A=A, B=B,
                       c=c, X=X_sub, P=P_bounds, sens=sens)
        back = np.r_[1:nv, 0]  # the columns back in the order (controls, dt)
        G = np.empty((samples.size, nv))
        if samples.size:
            Jx = self.state_jacobian(X_sub[samples])  # (k, rows_all, n)
            J = Jx[np.arange(samples.size), rows]  # (k, n)
            # row i is J_i @ sens[slot of its substep]: one sparse-times-dense product
            # over all rows instead of a Python loop (680 rows on the Panda move)
            cols = slot[samples][:, None] * n + np.arange(n)
            Jsp = csr_matrix((J.ravel(), cols.ravel(), np.arange(0, J.size + 1, n)),
                             shape=(samples.size, times.size * n))
            G = (Jsp @ sens.reshape(times.size * n, nv))[:, back]
        P = P[:, back]
        return G, (P if final else None)

    def _none_near(self, cv: ConstraintValues) -> bool:
        """Whether no row is within ``near`` of its limit at an interval's peak nor within
        ``tight`` at any substep: the working set of :meth:`linearize` is then empty.

        Decided on the per-interval peaks ``cv.worst`` alone (they are the maxima over
        every substep), a few comparisons instead of the masks over all substeps.
        """
        if cv.worst.size == 0:
            return True
        return bool(np.all(cv.worst <= -self.near[None, :])
                    and np.all(cv.worst <= -self.tight[None, :]))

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
