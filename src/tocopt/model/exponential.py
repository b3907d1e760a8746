"""Exponential RK4 (Krogstad's ETD-RK4) on a robot's viscous friction, and its exact derivatives.

The viscous term of a robot's dynamics, ``-M(q)^{-1} K v``, is linear in v and stiff on
light distal links (the MK2 wrist decays at about 714/s): classical RK4 has to resolve it
with its substeps. This scheme splits the right-hand side as

    f(x, u) = L x + N(x, u),   L = [[0, I], [0, -M(q_ref)^{-1} K]],

with the linear part ``L`` (the kinematics ``q' = v`` and the friction operator frozen at
one reference configuration ``q_ref`` for the whole problem) integrated exactly through
the matrix functions ``phi_j(h L)`` (``phi_0 = exp``, ``phi_{j+1}(z) = (phi_j(z) - 1/j!)
/ z``). One substep of width h (Krogstad 2005; fourth order):

    y_2 = e^{hL/2} x + h/2 phi_1(hL/2) N_1
    y_3 = e^{hL/2} x + h/2 phi_1(hL/2) N_1 + h phi_2(hL/2) (N_2 - N_1)
    y_4 = e^{hL} x + h phi_1(hL) N_1 + 2 h phi_2(hL) (N_3 - N_1)
    x+  = e^{hL} x + h [(phi_1 - 3 phi_2 + 4 phi_3) N_1
                        + 2 (phi_2 - 2 phi_3) (N_2 + N_3) + (4 phi_3 - phi_2) N_4]

with ``N_i = N(y_i, u)``, ``y_1 = x``. The map is exact for a linear system with constant
forcing (a rotor with friction under a constant torque), so the friction transient after
each control switch costs no accuracy wherever ``M(q)^{-1} K`` stays near its value at
``q_ref``; what is left for the substeps is the slow dynamics and the change of
``M(q)^{-1} K`` along the motion.

Because ``L`` depends on nothing the solver varies, every coefficient is a function of
the interval width alone, and the interval Jacobians ``A_k, B_k, c_k`` are the exact
derivatives of this map (chain rule through every stage, with ``d phi_j(c h L) / d dt =
(phi_{j-1} - j phi_j) / dt``). One substep is the interval map of width ``dt / S`` with
one substep, as for RK4, so path constraints sampled at the substeps work unchanged.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from tocopt.model.dynamics import Dynamics, RobotDynamics
from tocopt.model.integration import chain_substeps

__all__ = [
    "friction_operator",
    "phi_functions",
    "etd_coefficients",
    "stage_maps",
    "residual_rate",
    "ExponentialRobotDynamics",
    "etd_rollout",
    "etd_linearize",
]


def friction_operator(robot, q_ref: np.ndarray) -> np.ndarray:
    """The frozen linear part ``L = [[0, I], [0, -M(q_ref)^{-1} K]]`` (n, n) of the
    dynamics of the state ``[q, v]`` [1/s]. ``q_ref`` (m,) [rad]."""
    m = robot.nq
    Minv = np.linalg.inv(robot.mass_matrix(q_ref))
    L = np.zeros((2 * m, 2 * m))
    L[:m, m:] = np.eye(m)
    L[m:, m:] = -Minv * np.asarray(robot.friction, dtype=float)[None, :]
    return L


def residual_rate(robot, configurations: np.ndarray, q_ref: np.ndarray) -> float:
    """Largest ``|eig((M(q)^{-1} - M(q_ref)^{-1}) K)|`` over the configurations (k, m) [1/s].

    The part of the friction that the frozen operator leaves to the explicit stages: what
    the substep has to resolve of the stiffness once ``L`` is integrated exactly.
    """
    K = np.asarray(robot.friction, dtype=float)
    ref = np.linalg.inv(robot.mass_matrix(q_ref)) * K[None, :]
    rate = 0.0
    for q in np.atleast_2d(configurations):
        diff = np.linalg.inv(robot.mass_matrix(q)) * K[None, :] - ref
        rate = max(rate, float(np.abs(np.linalg.eigvals(diff)).max(initial=0.0)))
    return rate


def phi_functions(A: np.ndarray) -> list[np.ndarray]:
    """``[phi_0(A), phi_1(A), phi_2(A), phi_3(A)]`` of a square matrix A (n, n).

    From one matrix exponential of the block matrix ``[[A, I, 0, 0], [0, 0, I, 0],
    [0, 0, 0, I], [0, 0, 0, 0]]``, whose first block row is these four (Saad 1992): no
    cancellation at small ``A``, as the recursion ``(phi_j - 1/j!) / z`` would have.
    """
    n = A.shape[0]
    Z = np.zeros((4 * n, 4 * n))
    Z[:n, :n] = A
    for j in range(3):
        Z[j * n : (j + 1) * n, (j + 1) * n : (j + 2) * n] = np.eye(n)
    F = expm(Z)
    return [F[:n, j * n : (j + 1) * n].copy() for j in range(4)]


def etd_coefficients(L: np.ndarray, dt: float, S: int) -> tuple[list, list]:
    """The stage coefficients of one substep and their derivatives along dt.

    Returns ``(C, dC)``: ``C[i]`` (n, (i + 1) n) for i = 0 .. 3 maps the substep's rows
    ``[x, N_1, .., N_{i+1}]`` to the input of stage i + 2 (``y_2, y_3, y_4``) and, for
    i = 3, to ``x+``; ``dC[i]`` is ``d C[i] / d dt`` at the substep width ``h = dt / S``.
    """
    n = L.shape[0]
    w = 1.0 / S
    h = dt * w
    phi, dphi = {}, {}
    for c in (0.5, 1.0):
        p = phi_functions(c * h * L)
        phi[c] = p
        # d/d dt phi_j(c w dt L) = c w L phi_j'(A) = (phi_{j-1}(A) - j phi_j(A)) / dt
        dphi[c] = [c * w * (L @ p[0])] + [(p[j - 1] - j * p[j]) / dt for j in range(1, 4)]

    def term(parts):
        """sum of scale * h^power * phi_j(c h L) over (scale, power, c, j), and d/d dt."""
        value = np.zeros((n, n))
        deriv = np.zeros((n, n))
        for scale, power, c, j in parts:
            if power == 0:
                value += scale * phi[c][j]
                deriv += scale * dphi[c][j]
            else:
                value += scale * h * phi[c][j]
                deriv += scale * (w * phi[c][j] + h * dphi[c][j])
        return value, deriv

    # the formulas of the module docstring, block by block of [x, N_1, ..]: each block a
    # list of (scale, power of h, c, j) terms
    zero = []
    rows = [
        [[(1, 0, 0.5, 0)], [(0.5, 1, 0.5, 1)]],
        [[(1, 0, 0.5, 0)], [(0.5, 1, 0.5, 1), (-1, 1, 0.5, 2)], [(1, 1, 0.5, 2)]],
        [[(1, 0, 1.0, 0)], [(1, 1, 1.0, 1), (-2, 1, 1.0, 2)], zero, [(2, 1, 1.0, 2)]],
        [[(1, 0, 1.0, 0)], [(1, 1, 1.0, 1), (-3, 1, 1.0, 2), (4, 1, 1.0, 3)],
         [(2, 1, 1.0, 2), (-4, 1, 1.0, 3)], [(2, 1, 1.0, 2), (-4, 1, 1.0, 3)],
         [(-1, 1, 1.0, 2), (4, 1, 1.0, 3)]],
    ]
    C, dC = [], []
    for row in rows:
        pairs = [term(parts) for parts in row]
        C.append(np.concatenate([p[0] for p in pairs], axis=1))
        dC.append(np.concatenate([p[1] for p in pairs], axis=1))
    return C, dC


def stage_maps(L: np.ndarray, K: np.ndarray, C: list, dC: list):
    """The substep as linear maps of its row ``r = [u, x, a_1, a_2, a_3, a_4]`` (7m,).

    With ``N_j = f(y_j) - L y_j = [0; a_j - L_v v_j]`` (``a_j`` the acceleration at stage
    j, ``L_v`` the velocity block of L) every stage input is linear in the row, so
    stage i's ABA input is ``[tau_i; q_i; v_i] = Z[i] r[: (i + 3) m]`` (3m,), with
    ``tau_i = u - K v_i``, and the substep's result is ``x+ = X r`` (n,).

    Returns ``(Z, dZ, X, dX)``, ``dZ`` and ``dX`` their derivatives along dt; ``C`` and
    ``dC`` as :func:`etd_coefficients` returns them, ``K`` (m,) the viscous friction.
    """
    n = L.shape[0]
    m = n // 2
    width = 7 * m
    Lv = L[m:, m:]
    Y1 = np.zeros((n, width))
    Y1[:, m : 3 * m] = np.eye(n)

    def n_map(Y, dY, j):
        """N_j and d N_j / d dt as maps of the row, from y_j's (Y, dY)."""
        Nm = np.zeros((n, width))
        Nm[m:, (j + 2) * m : (j + 3) * m] = np.eye(m)
        Nm[m:] -= Lv @ Y[m:]
        dN = np.zeros((n, width))
        dN[m:] -= Lv @ dY[m:]
        return Nm, dN

    Ys, dYs, Ns, dNs = [Y1], [np.zeros((n, width))], [], []
    for i in range(4):
        Nm, dN = n_map(Ys[i], dYs[i], i + 1)
        Ns.append(Nm)
        dNs.append(dN)
        # the next stage's input (i < 3) or x+ (i = 3) from the coefficient row C[i]
        blocks = [Y1] + Ns
        dblocks = [dYs[0]] + dNs
        Y = sum(C[i][:, j * n : (j + 1) * n] @ blocks[j] for j in range(i + 2))
        dY = sum(dC[i][:, j * n : (j + 1) * n] @ blocks[j] + C[i][:, j * n : (j + 1) * n] @ dblocks[j]
                 for j in range(i + 2))
        Ys.append(Y)
        dYs.append(dY)
    Z, dZ = [], []
    for i in range(4):
        cols = (i + 3) * m
        Zi = np.zeros((3 * m, width))
        dZi = np.zeros((3 * m, width))
        Zi[:m, :m] = np.eye(m)
        Zi[:m] -= K[:, None] * Ys[i][m:]
        dZi[:m] -= K[:, None] * dYs[i][m:]
        Zi[m:] = Ys[i]
        dZi[m:] = dYs[i]
        # stage i reads only u, x and the accelerations before it
        Z.append(np.ascontiguousarray(Zi[:, :cols]))
        dZ.append(np.ascontiguousarray(dZi[:, :cols]))
    return Z, dZ, Ys[4], dYs[4]


class ExponentialRobotDynamics(RobotDynamics):
    """A robot's dynamics integrated with exponential RK4 on its frozen friction operator.

    ``f``, ``derivatives`` and the DOP853 re-simulation are those of
    :class:`~tocopt.model.dynamics.RobotDynamics`; :meth:`rollout`, :meth:`substep_rollout`
    and :meth:`linearize` use :func:`etd_rollout` and :func:`etd_linearize`.

    Parameters
    ----------
    robot : tocopt.Robot
    q_ref : array_like, shape (m,)
        Where the friction operator is frozen [rad] (a problem takes the midpoint of its
        start and goal).
    """

    def __init__(self, robot, q_ref) -> None:
        super().__init__(robot)
        self.q_ref = np.array(q_ref, dtype=float)
        self.L = friction_operator(robot, self.q_ref)
        self._coefficients: dict = {}

    def coefficients(self, dt: float, S: int):
        """:func:`stage_maps` at (dt, S), cached: a solve meets few distinct dt at a time
        (the line search's trials), and each costs two matrix exponentials."""
        key = (float(dt), int(S))
        hit = self._coefficients.get(key)
        if hit is None:
            if len(self._coefficients) > 64:
                self._coefficients.clear()
            hit = self._coefficients[key] = stage_maps(self.L, self.K, *etd_coefficients(self.L, dt, S))
        return hit

    def rollout(self, x0, U, dt, S):
        return etd_rollout(self, x0, U, dt, S)

    def substep_rollout(self, x0, U, dt, S):
        return etd_rollout(self, x0, U, dt, S, every_substep=True)

    def linearize(self, x0, U, dt, S, keep=None):
        return etd_linearize(self, x0, U, dt, S, keep)

    # interval by interval, through this integrator's own rollout and linearize (not the
    # RK4 kernels RobotDynamics restarts at each node)
    rollout_apart = Dynamics.rollout_apart
    linearize_apart = Dynamics.linearize_apart


def _forward(dyn: ExponentialRobotDynamics, x0, U, dt, S, record, derivatives: bool):
    """The substeps of every interval: states, and with ``record`` their rows and
    Pinocchio's raw derivatives.

    Returns ``(X_sub (N S + 1, n), R (N S, 7m) or None, D (N S, 4, m, 3m) or None)``:
    ``R[t] = [u, x, a_1, .., a_4]`` of substep t (:func:`stage_maps`) and
    ``D[t, i] = [Minv, ddq_dq, ddq_dv]``, the derivatives of stage i's acceleration with
    respect to ``(tau, q, v)``.

    Written for its Python overhead (a numpy call costs a tenth of an ABA call at this
    size): every array the loop touches is bound to a name beforehand and written in
    place, and a stage is one matrix-vector product for its input, the Pinocchio call and
    plain copies of its results (which alias ``data`` and are overwritten by the next
    call).
    """
    model, data, m = dyn.model, dyn.data, dyn.m
    n = 2 * m
    N = U.shape[0]
    T = N * S
    Z, _, Xmap, _ = dyn.coefficients(dt, S)
    X_sub = np.empty((T + 1, n))
    X_sub[0] = x0
    R = np.empty((T, 7 * m)) if record else None
    D = np.empty((T, 4, m, 3 * m)) if record else None
    r = np.empty(7 * m)
    r[m : 3 * m] = x0
    u_row, x = r[:m], r[m : 3 * m]
    Y = np.empty((4, 3 * m))  # stage i's ABA input [tau_i, q_i, v_i]
    M = np.empty((4, m, 3 * m))
    step = np.empty(n)
    dot = np.dot
    # per stage: its map and row prefix, its input, where a_i, Minv, ddq_dq, ddq_dv go
    stages = [(Z[i], r[: (i + 3) * m], Y[i], Y[i, m : 2 * m], Y[i, 2 * m :], Y[i, :m],
               r[(i + 3) * m : (i + 4) * m], M[i, :, :m], M[i, :, m : 2 * m], M[i, :, 2 * m :])
              for i in range(4)]
    if derivatives:
        deriv = pin.computeABADerivatives
        # Pinocchio returns views of the Data members that every call overwrites
        ddq, ddq_dq, ddq_dv, Minv = data.ddq, data.ddq_dq, data.ddq_dv, data.Minv
        record_m = record
    else:
        aba = pin.aba
        record_m = False
    t = 0
    for k in range(N):
        u_row[...] = U[k]
        for _ in range(S):
            for Zi, head, y, q, v, tau, a, mi, dq, dv in stages:
                dot(Zi, head, y)
                if derivatives:
                    deriv(model, data, q, v, tau)
                    a[...] = ddq
                    if record_m:
                        mi[...] = Minv
                        dq[...] = ddq_dq
                        dv[...] = ddq_dv
                else:
                    a[...] = aba(model, data, q, v, tau)
            if record:
                R[t] = r
                D[t] = M
            dot(Xmap, r, step)
            x[...] = step
            t += 1
            X_sub[t] = step
    return X_sub, R, D


def etd_rollout(dyn: ExponentialRobotDynamics, x0, U, dt, S, every_substep: bool = False):
    """States at the interval boundaries (N + 1, n) by exponential RK4 with S substeps per
    interval; with ``every_substep`` the state after every substep (N S + 1, n), row
    ``k S`` being knot k. Shapes and units as in :func:`tocopt.model.integration.rollout`.

    The same arithmetic as :func:`etd_linearize`'s forward pass (Pinocchio's derivatives
    there, its ABA here: the same accelerations to rounding).
    """
    X_sub, _, _ = _forward(dyn, np.asarray(x0, dtype=float), U, dt, S, False, False)
    return X_sub if every_substep else X_sub[::S].copy()


def etd_linearize(dyn: ExponentialRobotDynamics, x0, U, dt, S, keep: dict | None = None):
    """Roll out and differentiate the exponential RK4 interval maps exactly.

    Returns ``(X (N + 1, n), A (N, n, n), B (N, n, m), c (N, n))`` as
    :func:`tocopt.model.integration.linearize`, and fills ``keep`` alike (``"X_sub"``,
    ``"G"``). The chain rule through the stages runs on all substeps at once, on the
    substep's row ``r = [u, x, a_1, .., a_4]`` (:func:`stage_maps`): with ``z = (x, u,
    dt)`` (nz = n + m + 1 columns),

        d[tau_i; q_i; v_i] = Z_i dr + (dZ_i r) e_dt,   da_i = D_i d[tau_i; q_i; v_i],
        dx+ = X dr + (dX r) e_dt,

    ``D_i = [Minv, ddq_dq, ddq_dv]`` of stage i, one batched product per stage.
    """
    x0 = np.asarray(x0, dtype=float)
    m = dyn.m
    n = 2 * m
    N = U.shape[0]
    T = N * S
    nz = n + m + 1
    Z, dZ, Xmap, dXmap = dyn.coefficients(dt, S)
    X_sub, R, D = _forward(dyn, x0, U, dt, S, True, True)
    dR = np.zeros((T, 7 * m, nz))
    dR[:, :m, n : n + m] = np.eye(m)  # du / du
    dR[:, m : 3 * m, :n] = np.eye(n)  # dx / dx
    dy = np.empty((T, 3 * m, nz))
    for i in range(4):
        cols = (i + 3) * m
        np.matmul(Z[i], dR[:, :cols], out=dy)
        dy[:, :, -1] += R[:, :cols] @ dZ[i].T
        np.matmul(D[:, i], dy, out=dR[:, cols : cols + m])
    G = np.empty((T, nz, nz))
    G[:, n:] = np.eye(m + 1, nz, n)
    np.matmul(Xmap, dR, out=G[:, :n])
    G[:, :n, -1] += R @ dXmap.T
    if keep is not None:
        keep["X_sub"] = X_sub
        keep["G"] = G
    A, B, c = chain_substeps(G.reshape(N, S, nz, nz), n)
    return X_sub[::S].copy(), A, B, c
