"""The zero-order-hold interval map, its exact derivatives, and adaptive re-simulation.

Each control interval of width ``dt`` holds the control constant and is integrated with
classical RK4 over a fixed sequence of substeps ``h_j = w_j dt`` (``sum w_j = 1``). The
discrete map ``x_{k+1} = F(x_k, u_k, dt)`` is then a smooth function, and its Jacobians

    A_k = dF/dx (n, n),   B_k = dF/du (n, m),   c_k = dF/d dt (n,)

are the exact derivatives of the map that the solver evaluates (chain rule through every
RK4 stage), not of the continuous ODE. Time scaling makes ``dt`` an ordinary parameter:
on ``s in [0, 1]``, ``dx/ds = dt f(x, u)``.

The number of substeps follows the robot: the light distal links of an arm with viscous
friction have time constants ``I / K`` of a millisecond or so, and fixed-step RK4 has to
resolve them (see :class:`Integrator`). :func:`resimulate` integrates the same
piecewise-constant controls with scipy's adaptive DOP853 at tight tolerances, so that the
integration error of any result can be measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from tocopt.errors import InputError

if TYPE_CHECKING:  # the dynamics call these kernels; they only read its attributes
    from tocopt.model.dynamics import Dynamics, RobotDynamics

__all__ = [
    "Integrator",
    "rollout",
    "substep_rollout",
    "linearize",
    "rk4_rollout",
    "rk4_linearize",
    "robot_rollout",
    "robot_linearize",
    "final_state_jacobian",
    "relinearized_final_state_jacobian",
    "costate_gradient",
    "perturbation_linearize",
    "robot_stage_chain",
    "chain_substeps",
    "resimulate",
    "MAX_SUBSTEPS",
    "HARD_MAX_SUBSTEPS",
    "SCHEMES",
]

MAX_SUBSTEPS = 10_000
"""RK4 substeps per interval that a problem's stiffness may require at ``dt_max`` with
the default step rate (``dt_max * lambda / 0.5``, lambda the fastest friction rate
``max eig M(q)^-1 K``). The MK2 needs 358, a UR3 with K = 0.5 N m s/rad 317; above the cap
a rollout costs minutes: the problem is refused, naming the stiff joint."""

HARD_MAX_SUBSTEPS = 8 * MAX_SUBSTEPS
"""Substeps per interval that any integrator setting may give at ``dt_max``: the cap with
room for the solver's three halvings of the substep."""


SCHEMES = ("rk4", "etdrk4")
"""The integration schemes of :class:`Integrator`."""


@dataclass(frozen=True)
class Integrator:
    """How each control interval is integrated: RK4 over ``substeps(dt)`` substeps.

    Parameters
    ----------
    step_rate : float
        Largest ``h * lambda`` allowed, ``lambda`` being the fastest decay rate of the
        system [1/s] (for a robot the largest eigenvalue of ``M(q)^{-1} K``). RK4 is
        stable for ``h lambda < 2.78``; 0.5 keeps the error of the fast friction transient
        after each control switch at about 1e-7 of its size (measured on the MK2 against
        DOP853: 7e-7 rad/s final-state error at dt = 0.023 s; ``tests/unit/test_integration.py``).
        The solver halves it when its DOP853 check finds the gap above tolerance.
    max_substep : float
        Upper bound on the substep [s] regardless of stiffness, for the slow dynamics
        (2 ms: the UR5 move of the README ends 6e-7 from its DOP853 re-simulation, against
        1e-5 with 4 ms).
    min_substeps : int
        At least this many substeps per interval.
    substeps_fixed : int or None
        If set, exactly this many substeps per interval, whatever dt (overrides the rest).
    scheme : {'rk4', 'etdrk4'}
        ``'rk4'``: classical RK4, whose substep resolves the fastest friction rate.
        ``'etdrk4'`` (robots only): exponential RK4 with the friction operator
        ``-M(q_ref)^{-1} K`` frozen at the midpoint of the start and goal configurations
        and integrated exactly (:mod:`tocopt.model.exponential`); ``lambda`` is then the
        rate of what the frozen operator leaves out, ``(M(q)^{-1} - M(q_ref)^{-1}) K``.
    """

    step_rate: float = 0.5
    max_substep: float = 0.002
    min_substeps: int = 2
    substeps_fixed: int | None = None
    scheme: str = "rk4"

    def __post_init__(self) -> None:
        # checked here so that a result file's settings are refused before any work
        # (substeps_fixed 0 divided by zero; 1e9 or max_substep 1e-300 never finished)
        for name in ("step_rate", "max_substep"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise InputError(f"Integrator.{name} must be a number, got {value!r}")
            if not (math.isfinite(value) and value > 0):
                raise InputError(f"Integrator.{name} must be a finite number > 0, got {value!r}")
        for name in ("min_substeps", "substeps_fixed"):
            value = getattr(self, name)
            if value is None and name == "substeps_fixed":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise InputError(f"Integrator.{name} must be a whole number of substeps, got {value!r}")
            if not 1 <= value <= HARD_MAX_SUBSTEPS:
                raise InputError(
                    f"Integrator.{name} must be between 1 and {HARD_MAX_SUBSTEPS} substeps per "
                    f"interval, got {value!r}"
                )

        if self.scheme not in SCHEMES:
            raise InputError(f"Integrator.scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")

    def halved(self) -> "Integrator":
        """This integrator with half the substep: the refinement a solve makes when its
        DOP853 check finds the fixed-step final state off by more than the tolerance."""
        return replace(self, step_rate=self.step_rate / 2, max_substep=self.max_substep / 2,
                       substeps_fixed=(None if self.substeps_fixed is None
                                       else 2 * self.substeps_fixed))

    def substep_bound(self, stiffness: float) -> float:
        """The longest substep [s] for a system of the given stiffness [1/s]."""
        h = self.max_substep
        if stiffness > 0:
            h = min(h, self.step_rate / stiffness)
        return h

    def substeps(self, dt: float, stiffness: float) -> int:
        """Substeps per interval of width ``dt`` [s]."""
        if self.substeps_fixed is not None:
            return int(self.substeps_fixed)
        return max(self.min_substeps, int(math.ceil(dt / self.substep_bound(stiffness) - 1e-9)))


# --------------------------------------------------------------------------- rollout
def rollout(dyn: Dynamics, x0: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
    """Integrate piecewise-constant controls with fixed-step RK4: ``dyn.rollout``, which
    is :func:`rk4_rollout` or the dynamics' own faster kernel of the same arithmetic.

    Parameters
    ----------
    dyn : Dynamics
    x0 : ndarray, shape (n,)
    U : ndarray, shape (N, m)
        Control held on each interval.
    dt : float
        Interval width [s].
    S : int
        RK4 substeps per interval.

    Returns
    -------
    ndarray, shape (N + 1, n)
        States at the interval boundaries ``t_k = k dt``.
    """
    return dyn.rollout(x0, U, dt, S)


def substep_rollout(dyn: Dynamics, x0: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
    """The state after every RK4 substep of :func:`rollout`, shape (N S + 1, n) (row
    ``k S`` is knot k, so ``[::S]`` is the rollout): ``dyn.substep_rollout``, a rollout
    of ``N S`` intervals of width ``dt / S`` with one substep each, or the robot kernel
    recording every substep (the same numbers)."""
    return dyn.substep_rollout(x0, U, dt, S)


def rk4_rollout(dyn: Dynamics, x0: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
    """:func:`rollout` for any :class:`Dynamics`, through ``dyn.f``."""
    N = U.shape[0]
    X = np.empty((N + 1, x0.shape[0]))
    X[0] = x0
    x = np.array(x0, dtype=float)
    h = dt / S
    h2, h6 = 0.5 * h, h / 6.0
    f = dyn.f
    for k in range(N):
        u = U[k]
        for _ in range(S):
            k1 = f(x, u)
            k2 = f(x + h2 * k1, u)
            k3 = f(x + h2 * k2, u)
            k4 = f(x + h * k3, u)
            x = x + h6 * (k1 + 2.0 * (k2 + k3) + k4)
        X[k + 1] = x
    return X


def linearize(
    dyn: Dynamics, x0: np.ndarray, U: np.ndarray, dt: float, S: int, keep: dict | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Roll out and differentiate the interval maps exactly: ``dyn.linearize``, which is
    :func:`rk4_linearize` or the dynamics' own faster kernel of the same arithmetic.

    The forward pass evaluates ``f`` and its Jacobians at every RK4 stage; the chain rule
    through the stages is then applied to all substeps at once (batched matrix products),
    and the substep Jacobians are chained within each interval.

    Parameters
    ----------
    As in :func:`rollout`, and
    keep : dict, optional
        For a robot, filled with ``"X_sub"`` (N S + 1, n), the state after every RK4
        substep, and ``"G"`` (N S, n + m + 1, n + m + 1), each substep's Jacobian of
        ``(x, u, dt) -> (x+, u, dt)`` (dt the interval width): what path constraints
        sampled at the substeps need (:mod:`tocopt.problem.constraints`), at no extra cost
        (:func:`robot_linearize`; other dynamics ignore it).

    Returns
    -------
    X : ndarray, shape (N + 1, n)
        States at the interval boundaries.
    A : ndarray, shape (N, n, n)
        ``dx_{k+1} / dx_k``.
    B : ndarray, shape (N, n, m)
        ``dx_{k+1} / du_k``.
    c : ndarray, shape (N,, n)
        ``dx_{k+1} / d dt``.
    """
    return dyn.linearize(x0, U, dt, S, keep)


def rk4_linearize(
    dyn: Dynamics, x0: np.ndarray, U: np.ndarray, dt: float, S: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`linearize` for any :class:`Dynamics`, through ``dyn.derivatives``."""
    N, m = U.shape
    n = x0.shape[0]
    T = N * S
    h = dt / S
    h2, h6 = 0.5 * h, h / 6.0
    fx, fu = dyn.jacobian_buffers(4 * T)
    fx = fx.reshape(T, 4, n, n)
    fu = fu.reshape(T, 4, n, m)
    ks = np.empty((T, 4, n))
    X = np.empty((N + 1, n))
    X[0] = x0
    x = np.array(x0, dtype=float)
    d = dyn.derivatives
    t = 0
    for k in range(N):
        u = U[k]
        for _ in range(S):
            Ft, Gt, kt = fx[t], fu[t], ks[t]
            kt[0] = d(x, u, Ft[0], Gt[0])
            kt[1] = d(x + h2 * kt[0], u, Ft[1], Gt[1])
            kt[2] = d(x + h2 * kt[1], u, Ft[2], Gt[2])
            kt[3] = d(x + h * kt[2], u, Ft[3], Gt[3])
            x = x + h6 * (kt[0] + 2.0 * (kt[1] + kt[2]) + kt[3])
            X[k + 1] = x
            t += 1
    A, B, c = _chain_stages(fx, fu, ks, N, S, dt)
    return X, A, B, c


def robot_rollout(dyn: RobotDynamics, x0, U, dt, S, every_substep: bool = False,
                  apart: bool = False):
    """:func:`rollout` for a robot, on q and v separately.

    The same RK4 arithmetic as the generic loop (x = [q, v], f = [v, a]); splitting the
    state saves the per-call numpy overhead that dominates at this size (ABA itself takes
    about 2 us for a 5-joint arm). Every array the loop touches is allocated and bound to
    a name beforehand, and the elementwise operations write into them: the same
    operations in the same order as ``x + c * k`` and ``u - K * v``, so the same numbers,
    without a new array and a slice object per operation. Stage i's row of ``Y`` is
    ``[q_i, v_i, a_i]``, so that its input ``x_i = [q_i, v_i]`` and its derivative
    ``k_i = [v_i, a_i]`` are both contiguous views of it (no copy of ``v_i``).

    ``every_substep``: return the state after every substep instead, shape (N S + 1, n)
    (row ``k S`` is knot k): what path constraints sampled at the substeps need
    (:meth:`tocopt.problem.constraints.ConstraintSet.evaluate`), the same numbers as a rollout of
    ``N S`` intervals of width ``dt / S`` with one substep each.

    ``apart``: ``x0`` is each interval's own start, shape (N, n), and row ``k + 1`` of the
    result is the end of interval k from ``x0[k]`` (multiple shooting's flows, the same
    numbers as N one-interval rollouts, in one call); not with ``every_substep``.
    """
    model, data, K, m = dyn.model, dyn.data, dyn.K, dyn.m
    aba = pin.aba
    if apart and every_substep:
        raise ValueError("robot_rollout: apart and every_substep together")
    starts = np.asarray(x0, dtype=float)
    x0 = starts[0] if apart else starts
    mul, add, sub = np.multiply, np.add, np.subtract
    N = U.shape[0]
    n = 2 * m
    X = np.empty((N * S + 1 if every_substep else N + 1, n))
    X[0] = x0
    h = dt / S
    h2, h6 = 0.5 * h, h / 6.0
    rk4 = np.array([h6, 2.0 * h6, 2.0 * h6, h6])
    Y = np.empty((4, 3 * m))
    x = Y[0, :n]  # the substep's state, x_0
    x[:] = x0
    (x1, x2, x3) = Y[1:, :n]
    (k0, k1, k2, k3) = Y[:, m:]
    (q0, q1, q2, q3) = Y[:, :m]
    (v0, v1, v2, v3) = Y[:, m:n]
    (a0, a1, a2, a3) = Y[:, n:]
    k_all = Y[:, m:]
    # the four k_i as one contiguous (4, n) operand of the final combination: the same
    # product as on a stacked array of them
    kt = np.empty((4, n))
    tau = np.empty(m)
    tmp = np.empty(m)
    step = np.empty(n)
    t = 0
    for k in range(N):
        u = U[k]
        if apart:
            x[:] = starts[k]
        for _ in range(S):
            # written out: a loop over the four stages would spend its time unpacking
            # tuples of views
            mul(K, v0, tmp)
            sub(u, tmp, tau)
            a0[...] = aba(model, data, q0, v0, tau)
            mul(h2, k0, step)
            add(x, step, x1)
            mul(K, v1, tmp)
            sub(u, tmp, tau)
            a1[...] = aba(model, data, q1, v1, tau)
            mul(h2, k1, step)
            add(x, step, x2)
            mul(K, v2, tmp)
            sub(u, tmp, tau)
            a2[...] = aba(model, data, q2, v2, tau)
            mul(h, k2, step)
            add(x, step, x3)
            mul(K, v3, tmp)
            sub(u, tmp, tau)
            a3[...] = aba(model, data, q3, v3, tau)
            kt[...] = k_all
            add(x, rk4 @ kt, x)
            if every_substep:
                t += 1
                X[t] = x
        if not every_substep:
            X[k + 1] = x
    return X


def robot_linearize(dyn: RobotDynamics, x0, U, dt, S, keep=None, apart: bool = False):
    """:func:`linearize` for a robot.

    The forward pass calls ``pin.computeABADerivatives(q_i, v_i, tau_i = u - K v_i)`` at
    every RK4 stage ``i`` of every substep ``t`` and keeps its outputs raw:
    ``D[i, t] = [Minv, ddq_dq, ddq_dv]`` (m, 3m), the derivatives of ``a`` with respect to
    ``(tau, q, v)``, and ``W[i, t] = [tau_i, q_i, v_i, a_i]`` (4m,). The friction
    (``d tau / dv = -K``) and the chain rule through the stages are then applied to all
    substeps of a block at once (:func:`robot_stage_chain`). A block is about
    ``_STAGE_BLOCK`` substeps (whole intervals), so that ``D``, ``W`` and the chain's
    working arrays are reused while in the L2 cache.

    The loop is written for its Python overhead, which costs as much as the ABA
    derivatives themselves at this size (3.3 us a call for a 5-joint arm; each numpy
    call 0.1-0.5 us, times 2640 stages for the MK2 at N = 20): every array it touches is
    bound to a name beforehand, so that it does no indexing and allocates nothing, and a
    stage is one matrix-vector product for its input, the call, and four plain copies of
    Pinocchio's results (which alias ``data`` and are overwritten by the next call).

    ``apart``: ``x0`` is each interval's own start, shape (N, n); row ``k + 1`` of X is
    the end of interval k from ``x0[k]``, and A, B, c are that interval's Jacobians there
    (multiple shooting's linearisation, the same numbers as N one-interval calls, in one
    call); not with ``keep``.
    """
    if apart and keep is not None:
        raise ValueError("robot_linearize: apart and keep together")
    starts = np.asarray(x0, dtype=float)
    x0 = starts[0] if apart else starts
    model, data, K, m = dyn.model, dyn.data, dyn.K, dyn.m
    deriv = pin.computeABADerivatives
    N = U.shape[0]
    n = 2 * m
    T = N * S
    h = dt / S
    h2, h6 = 0.5 * h, h / 6.0
    rk4 = np.array([h6, 2.0 * h6, 2.0 * h6, h6])
    per_block = max(1, min(N, _STAGE_BLOCK // S))  # intervals per block
    W = np.empty((4, per_block * S, 4 * m))
    D = np.empty((4, per_block * S, m, 3 * m))
    nz = n + m + 1
    G = np.empty((T, nz, nz))
    chain = robot_stage_chain(K, S, dt, per_block * S)
    X = np.empty((N + 1, n))
    X[0] = x0
    # One substep, copied into W[:, t] and D[:, t] with one call each. Stage i's row of Y
    # is [tau_i, q_i, v_i, a_i], so that k_i = [v_i, a_i] = Y[i, 2m:] and the substep's
    # state x = [q_0, v_0] are contiguous.
    Y = np.empty((4, 4 * m))
    M = np.empty((4, m, 3 * m))
    x = Y[0, m : 3 * m]
    x[:] = x0
    k_all = Y[:, 2 * m :]
    X_sub = None
    if keep is not None:
        X_sub = np.empty((T + 1, n))
        X_sub[0] = x0
        keep["X_sub"] = X_sub
        keep["G"] = G
    ddq, ddq_dq, ddq_dv, Minv = _aba_derivative_views(data)
    tmp = np.empty(m)
    mul, sub, add, dot = np.multiply, np.subtract, np.add, np.dot
    # per stage: the arguments q_i, v_i, tau_i, and where a_i, Minv, ddq_dq, ddq_dv go
    (
        (q0, v0, tau0, a0, mi0, dq0, dv0),
        (q1, v1, tau1, a1, mi1, dq1, dv1),
        (q2, v2, tau2, a2, mi2, dq2, dv2),
        (q3, v3, tau3, a3, mi3, dq3, dv3),
    ) = [
        (Y[i, m : 2 * m], Y[i, 2 * m : 3 * m], Y[i, :m],
         Y[i, 3 * m :], M[i, :, :m], M[i, :, m : 2 * m], M[i, :, 2 * m :])
        for i in range(4)
    ]
    # Stages 1-3: [tau_i, q_i, v_i] = [tau_0, q_0, v_0] + c_i [-K a_{i-1}, v_{i-1}, a_{i-1}]
    # is linear in the substep's rows so far, Y[:i] (flattened): z_i = E_i rows_i, one
    # product per stage instead of four ufuncs (x + c k, its slices, u - K v), each a
    # call's overhead. Same arithmetic for q_i and v_i; tau_i = tau_0 - c_i K a_{i-1}
    # rounds differently from u - K v_i, by an ulp.
    products = []
    for i, c in ((1, h2), (2, h2), (3, h)):
        E = np.zeros((3 * m, 4 * m * i))
        E[:, : 3 * m] = np.eye(3 * m)
        prev = 4 * m * (i - 1)
        E[:m, prev + 3 * m : prev + 4 * m] += -c * np.diag(K)
        E[m:, prev + 2 * m : prev + 4 * m] += c * np.eye(n)
        products.append((E, Y.reshape(-1)[: 4 * m * i], Y[i, : 3 * m]))
    (E1, rows1, z1), (E2, rows2, z2), (E3, rows3, z3) = products
    # The four stages are written out: a loop over them would spend its time unpacking
    # tuples of views.
    for k0 in range(0, N, per_block):
        k1 = min(k0 + per_block, N)
        t = 0  # substep within the block
        for k in range(k0, k1):
            u = U[k]
            if apart:
                x[:] = starts[k]
            for _ in range(S):
                mul(K, v0, tmp)
                sub(u, tmp, tau0)
                deriv(model, data, q0, v0, tau0)
                a0[...] = ddq
                mi0[...] = Minv
                dq0[...] = ddq_dq
                dv0[...] = ddq_dv
                dot(E1, rows1, z1)
                deriv(model, data, q1, v1, tau1)
                a1[...] = ddq
                mi1[...] = Minv
                dq1[...] = ddq_dq
                dv1[...] = ddq_dv
                dot(E2, rows2, z2)
                deriv(model, data, q2, v2, tau2)
                a2[...] = ddq
                mi2[...] = Minv
                dq2[...] = ddq_dq
                dv2[...] = ddq_dv
                dot(E3, rows3, z3)
                deriv(model, data, q3, v3, tau3)
                a3[...] = ddq
                mi3[...] = Minv
                dq3[...] = ddq_dq
                dv3[...] = ddq_dv
                W[:, t] = Y
                D[:, t] = M
                add(x, dot(rk4, k_all), x)
                t += 1
            X[k + 1] = x
        if X_sub is not None:
            # the state after substep j is the one substep j + 1 started from, in W: one
            # block copy instead of an indexed store per substep
            X_sub[k0 * S + 1 : k0 * S + t] = W[0, 1:t, m : 3 * m]
            X_sub[k0 * S + t] = x
        chain(D[:, :t], W[:, :t, 2 * m :], G[k0 * S : k1 * S])
    A, B, c = chain_substeps(G.reshape(N, S, nz, nz), n)
    return X, A, B, c


def _aba_derivative_views(data):
    """``data.ddq, data.ddq_dq, data.ddq_dv, data.Minv`` as arrays that alias ``data``.

    Pinocchio's bindings return views of the Data members, which
    ``computeABADerivatives`` overwrites in place: bound once, they show every call's
    results without a new array object per access (0.2 us each).
    """
    views = (data.ddq, data.ddq_dq, data.ddq_dv, data.Minv)
    again = (data.ddq, data.ddq_dq, data.ddq_dv, data.Minv)
    if not all(np.shares_memory(a, b) for a, b in zip(views, again)):  # pragma: no cover
        raise RuntimeError("pinocchio.Data members are not returned as views")
    return views


# Substeps per block of robot_linearize: the working arrays of its forward pass and of
# the stage chain (1.5 MB for the MK2) stay in the L2 cache and are reused from block to
# block, instead of 7 MB of fresh memory per call for all substeps at once (N = 20),
# with its first-touch page faults; a few intervals' worth was the fastest block size
# on the MK2, and the UR5 and the Panda hardly depend on it.
_STAGE_BLOCK = 150


def robot_stage_chain(K, S, dt, b):
    """The exact RK4 substep Jacobians of a robot from Pinocchio's raw ABA derivatives.

    Returns ``chain(D, ks, G)`` for blocks of up to ``b`` substeps, its working arrays
    allocated once:

    D : ndarray, shape (4, nb, m, 3m)
        Per stage and substep ``[Minv, ddq_dq, ddq_dv]``: ``d a / d(tau, q, v)``.
    ks : ndarray, shape (4, nb, n)
        Stage derivatives ``[v_i, a_i]``.
    G : ndarray, shape (nb, nz, nz), written
        ``d x+ / d z`` of each substep in rows ``:n`` and ``[0, I]`` below (the map
        ``z -> (x+, u, dt)``, so that substeps chain by plain products); ``z = (q, v, u,
        dt)``, ``nz = n + m + 1``.

    ``K`` (m,) is the viscous friction, ``tau = u - K v``; ``S`` the substeps per interval
    of width ``dt``. The same recursion as :func:`_chain_stages`, written on the
    derivatives of ABA's inputs: with ``dz_i = [dtau_i; dq_i; dv_i]`` of stage i (3m, nz),
        ``[dq_i; dv_i] = [I, 0, 0] + a_i h dk_{i-1} + a_i w k_{i-1} e_dt``,
        ``dtau_i = [0, 0, I, 0] - K dv_i``,  ``dk_i = [dv_i; D_i dz_i]``,
    one product per stage and no assembly of ``[[0, I], [da/dq, da/dv - Minv K]]``.
    The working arrays are row-major, ``Z[row, t, column]``, so that the elementwise
    operations on blocks of rows run over contiguous memory (the products take the
    transposed views as they are).
    """
    m = K.shape[0]
    n = 2 * m
    nz = n + m + 1
    w = 1.0 / S
    h = dt * w
    u_cols = slice(n, n + m)
    dz0 = np.zeros((3 * m, nz))  # stage 0, the same for all substeps
    dz0[:m, u_cols] = np.eye(m)
    dz0[:m, m:n] = -np.diag(K)
    dz0[m:, :n] = np.eye(n)
    dv0 = np.eye(m, nz, m)[:, None, :]
    # stage i in rows [dtau_i; dq_i; dv_i; da_i]; dk_i = [dv_i; da_i] = Z[2m:]
    Z1, Z2 = np.empty((4 * m, b, nz)), np.empty((4 * m, b, nz))
    acc_buffer = np.empty((n, b, nz))  # dk_0 + 2 dk_1 + 2 dk_2 + dk_3
    pair = np.empty((n, b, nz))
    # -K for the rows of dtau, in full: a broadcast operand would cut numpy's inner loop
    # to the 16 columns
    minus_K = np.broadcast_to(-K[:, None, None], (m, b, nz)).copy()

    def stage(D, k_prev, a, dk_prev, Z):
        """dk_i, a view of Z (4m, nb, nz), from dk_{i-1} (n, nb, nz); D = D_i."""
        Zt = Z.transpose(1, 0, 2)  # (nb, 4m, nz)
        y = Z[m : 3 * m]  # [dq_i; dv_i]
        np.multiply(dk_prev, a * h, out=y)
        diag = _diagonal(Zt[:, m : 3 * m, :n])
        np.add(diag, 1.0, out=diag)
        y_dt = Zt[:, m : 3 * m, -1]
        y_dt += (a * w) * k_prev
        np.multiply(Z[2 * m : 3 * m], minus_K[:, : Z.shape[1]], out=Z[:m])  # dtau_i
        diag = _diagonal(Zt[:, :m, u_cols])
        np.add(diag, 1.0, out=diag)
        np.matmul(D, Zt[:, : 3 * m], out=Zt[:, 3 * m :])  # da_i
        return Z[2 * m :]

    def chain(D, ks, G):
        nb = D.shape[1]
        acc = acc_buffer[:, :nb]
        acc[:m] = dv0  # dk_0 = [dv_0; da_0]
        np.matmul(D[0], dz0, out=acc[m:].transpose(1, 0, 2))
        dk1 = stage(D[1], ks[0], 0.5, acc, Z1[:, :nb])
        dk2 = stage(D[2], ks[1], 0.5, dk1, Z2[:, :nb])
        both = pair[:, :nb]
        np.add(dk1, dk2, out=both)
        acc += both
        acc += both
        acc += stage(D[3], ks[2], 1.0, dk2, Z1[:, :nb])  # overwrites dk1
        G[:, n:] = np.eye(m + 1, nz, n)
        np.multiply(acc.transpose(1, 0, 2), h / 6.0, out=G[:, :n])
        diag = _diagonal(G[:, :n, :n])
        np.add(diag, 1.0, out=diag)
        G[:, :n, -1] += (w / 6.0) * (ks[0] + 2.0 * (ks[1] + ks[2]) + ks[3])

    return chain


def _diagonal(a):
    """A writeable view of the diagonals of a stack of square matrices, shape a.shape[:-1]."""
    return np.einsum("...ii->...i", a)


def _chain_stages(fx, fu, ks, N, S, dt):
    """Exact RK4 substep Jacobians for all substeps at once, chained per interval.

    With z = (x, u, dt) the inputs of one substep (n + m + 1 columns) and w = 1/S:
        dk1 = [Fx1, Fu1, 0]
        dy_i = [I, 0, 0] + a_i h dk_{i-1} + a_i w k_{i-1} e_dt   (a = 1/2, 1/2, 1)
        dk_i = Fx_i dy_i + [0, Fu_i, 0]
        dx+ = [I, 0, 0] + h/6 (dk1 + 2 dk2 + 2 dk3 + dk4) + w/6 (k1 + 2k2 + 2k3 + k4) e_dt
    Shapes: fx (T, 4, n, n), fu (T, 4, n, m), ks (T, 4, n), T = N S.
    """
    T, _, n, m = fu.shape
    w = 1.0 / S
    h = dt * w
    nz = n + m + 1
    eye_aug = np.zeros((n, nz))
    eye_aug[:, :n] = np.eye(n)

    dk = np.zeros((T, n, nz))
    dk[:, :, :n] = fx[:, 0]
    dk[:, :, n : n + m] = fu[:, 0]
    acc = dk.copy()  # h-weighted sum of dk_i
    for i, (a, weight) in enumerate(((0.5, 2.0), (0.5, 2.0), (1.0, 1.0)), start=1):
        dy = a * h * dk
        dy += eye_aug
        dy[:, :, -1] += a * w * ks[:, i - 1]
        dk = np.matmul(fx[:, i], dy)
        dk[:, :, n : n + m] += fu[:, i]
        acc += weight * dk
    G = np.empty((T, nz, nz))
    G[:, n:] = np.eye(m + 1, nz, n)
    np.multiply(acc, h / 6.0, out=G[:, :n])
    G[:, :n] += eye_aug
    G[:, :n, -1] += (w / 6.0) * (ks[:, 0] + 2.0 * (ks[:, 1] + ks[:, 2]) + ks[:, 3])
    return chain_substeps(G.reshape(N, S, nz, nz), n)


def chain_substeps(G, n):
    """Chain the substep Jacobians within each interval, all intervals at once.

    ``G`` (N, S, nz, nz) holds each substep's map ``z -> (x+, u, dt)`` with the rows of
    ``u`` and ``dt`` ``[0, I]``, so that the interval's Jacobian is the plain product
    ``G_{S-1} ... G_0``: one batched product per substep, cheaper than a product and a
    separate sum of the u and dt columns.
    Returns A (N, n, n), B (N, n, m), c (N, n).
    """
    P = G[:, 0]
    for j in range(1, G.shape[1]):
        P = np.matmul(G[:, j], P)
    return P[:, :n, :n].copy(), P[:, :n, n:-1].copy(), P[:, :n, -1].copy()


def final_state_jacobian(A: np.ndarray, B: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The linearised final-state map ``S = dx_N / dp``, p = [u_0 .. u_{N-1}, dt].

    ``S_{u_k} = A_{N-1} ... A_{k+1} B_k`` and ``S_dt = sum_k A_{N-1} ... A_{k+1} c_k``,
    accumulated backward. Shapes: A (N, n, n), B (N, n, m), c (N, n) -> S (n, N m + 1).
    """
    N, n, m = B.shape
    S = np.empty((n, N * m + 1))
    phi = np.eye(n)
    s_dt = np.zeros(n)
    for k in range(N - 1, -1, -1):
        S[:, k * m : (k + 1) * m] = phi @ B[k]
        s_dt += phi @ c[k]
        phi = phi @ A[k]
    S[:, -1] = s_dt
    return S


def relinearized_final_state_jacobian(dyn: Dynamics, base, U_base: np.ndarray, dt_base: float,
                                      U: np.ndarray, dt: float, S: int) -> np.ndarray:
    """S = dx_N / dp at (U, dt), reusing the linearisation ``base`` at (U_base, dt_base).

    ``base``: an object with ``X`` (N + 1, n), ``A``, ``B``, ``c`` (as
    :func:`linearize` returns them) at the same substep count S. The intervals before the
    first one whose control differs from U_base are those of ``base`` (they see the same
    state and inputs), so only the later ones are linearised again, from ``base.X[k]``;
    a different dt changes every interval. One forward difference of S along u_k thus
    costs (N - k) / N of a linearisation. Shapes as in :func:`final_state_jacobian`.
    """
    U = np.asarray(U, dtype=float)
    rows = np.flatnonzero(np.any(U != U_base, axis=1))
    if dt == dt_base and rows.size == 0:
        return final_state_jacobian(base.A, base.B, base.c)
    k = int(rows[0]) if dt == dt_base else 0
    _, A, B, c = linearize(dyn, np.asarray(base.X[k]), U[k:], dt, S)
    if k:
        A = np.concatenate((base.A[:k], A))
        B = np.concatenate((base.B[:k], B))
        c = np.concatenate((base.c[:k], c))
    return final_state_jacobian(A, B, c)


def costate_gradient(
    A: np.ndarray, B: np.ndarray, c: np.ndarray, lam_N: np.ndarray
) -> tuple[np.ndarray, float]:
    """Bryson's costate recursion for ``d phi(x_N) / dp`` given ``lam_N = d phi / d x_N``.

    ``lam_k = A_k^T lam_{k+1}``, ``d/du_k = B_k^T lam_{k+1}``,
    ``d/d dt = sum_k c_k^T lam_{k+1}``. Returns (grad_u (N, m), grad_dt).
    """
    N, n, m = B.shape
    gu = np.empty((N, m))
    gdt = 0.0
    lam = np.array(lam_N, dtype=float)
    for k in range(N - 1, -1, -1):
        gu[k] = B[k].T @ lam
        gdt += float(c[k] @ lam)
        lam = A[k].T @ lam
    return gu, gdt


def perturbation_linearize(
    dyn: Dynamics,
    x0: np.ndarray,
    U: np.ndarray,
    dt: float,
    S: int,
    scheme: str = "forward",
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The paper's linearisation: perturb each interval map's inputs numerically.

    Each interval is re-integrated with its start state, control and dt perturbed one at
    a time (forward differences: n + m + 1 extra interval integrations; central: twice
    that). Same returns as :func:`linearize`.
    """
    N, m = U.shape
    n = x0.shape[0]
    X = rollout(dyn, x0, U, dt, S)
    A = np.empty((N, n, n))
    B = np.empty((N, n, m))
    c = np.empty((N, n))
    central = scheme == "central"
    root = np.cbrt(np.finfo(float).eps) if central else np.sqrt(np.finfo(float).eps)

    def step(x, u, tau):
        return rollout(dyn, x, u[None, :], tau, S)[1]

    for k in range(N):
        xk, uk = X[k], U[k]
        base = X[k + 1]
        z = np.concatenate((xk, uk, [dt]))
        cols = np.empty((n, n + m + 1))
        for j in range(n + m + 1):
            e = root * max(1.0, abs(z[j]))
            zp = z.copy()
            zp[j] += e
            fp = step(zp[:n], zp[n : n + m], zp[-1])
            if central:
                zm = z.copy()
                zm[j] -= e
                fm = step(zm[:n], zm[n : n + m], zm[-1])
                cols[:, j] = (fp - fm) / (2 * e)
            else:
                cols[:, j] = (fp - base) / e
        A[k], B[k], c[k] = cols[:, :n], cols[:, n : n + m], cols[:, -1]
    return X, A, B, c


def resimulate(
    dyn: Dynamics,
    x0: np.ndarray,
    U: np.ndarray,
    dt: float,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    dense_points: int = 0,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Integrate piecewise-constant controls with scipy's adaptive DOP853.

    The reference for the integration error of the fixed-step map: each interval is a
    separate initial-value problem, so the control discontinuities fall on interval
    boundaries and the adaptive step never straddles one.

    Parameters
    ----------
    dyn : Dynamics
    x0 : ndarray, shape (n,)
    U : ndarray, shape (N, m)
    dt : float
        Interval width [s].
    rtol, atol : float
        DOP853 tolerances.
    dense_points : int
        If > 0, also return states sampled at that many points per interval.

    Returns
    -------
    X : ndarray, shape (N + 1, n)
        States at the interval boundaries.
    t_dense, X_dense : ndarray or None
        Fine samples (shape (N * dense_points + 1,) and (N * dense_points + 1, n)).
    """
    N = U.shape[0]
    n = x0.shape[0]
    X = np.empty((N + 1, n))
    X[0] = x0
    ts, xs = [np.array([0.0])], [np.array(x0, dtype=float)[None, :]]
    for k in range(N):
        u = np.array(U[k], dtype=float)
        t0 = k * dt
        teval = None
        if dense_points > 0:
            teval = t0 + dt * np.arange(1, dense_points + 1) / dense_points
            teval[-1] = t0 + dt
        sol = solve_ivp(
            lambda _t, x: dyn.f(x, u),
            (t0, t0 + dt),
            X[k],
            method="DOP853",
            rtol=rtol,
            atol=atol,
            t_eval=teval,
        )
        if not sol.success:  # pragma: no cover - DOP853 on a smooth ODE
            raise RuntimeError(f"DOP853 failed on interval {k}: {sol.message}")
        X[k + 1] = sol.y[:, -1]
        if dense_points > 0:
            ts.append(sol.t)
            xs.append(sol.y.T)
    if dense_points > 0:
        return X, np.concatenate(ts), np.concatenate(xs)
    return X, None, None
