"""Continuous-time dynamics ``x' = f(x, u)`` and their Jacobians.

For a robot, ``x = [q, v]`` (n = 2 m) and

    f(x, u) = [v, ABA(q, v, u - K v)],

Pinocchio's articulated-body algorithm with the viscous friction torque ``-K v`` added to
the input torque (Pinocchio's ABA itself ignores ``model.damping``). The Jacobians come
from Pinocchio's analytic ABA derivatives:

    df/dx = [[0, I], [da/dq, da/dv - M^{-1} K]],   df/du = [[0], [M^{-1}]].

Any other ODE with bounded controls can be solved by tocopt through :class:`ODEDynamics`.
An evaluator holds scratch memory (Pinocchio ``Data``): give each thread its own.

Every evaluator also integrates and differentiates the zero-order-hold interval maps
(:meth:`Dynamics.rollout`, :meth:`Dynamics.linearize`): by default with the generic RK4
kernels of :mod:`tocopt.model.integration`, which call :meth:`~Dynamics.f` and
:meth:`~Dynamics.derivatives`; :class:`RobotDynamics` overrides them with kernels of the
same arithmetic that work on Pinocchio directly.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Callable

import numpy as np
import pinocchio as pin

from tocopt.model import integration

__all__ = ["Dynamics", "RobotDynamics", "ODEDynamics", "inverse_dynamics_acceleration"]


class Dynamics(ABC):
    """Interface of an evaluator of ``x' = f(x, u)``.

    Attributes
    ----------
    nx : int
        State dimension n.
    nu : int
        Control dimension m.
    """

    nx: int
    nu: int

    @abstractmethod
    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The state derivative, shape (n,)."""

    def jacobian_buffers(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Preallocated Jacobian arrays of shapes (count, n, n) and (count, n, m).

        Entries that never change (the ``[0, I]`` rows of a mechanical system) are filled
        here once, so :meth:`derivatives` writes only what varies.
        """
        return np.zeros((count, self.nx, self.nx)), np.zeros((count, self.nx, self.nu))

    @abstractmethod
    def derivatives(
        self, x: np.ndarray, u: np.ndarray, fx: np.ndarray, fu: np.ndarray
    ) -> np.ndarray:
        """Write df/dx into ``fx`` (n, n) and df/du into ``fu`` (n, m); return f, (n,)."""

    def stiffness(self, states: np.ndarray) -> float:
        """An estimate of the fastest decay rate [1/s] around the given states (k, n)."""
        return 0.0

    def rollout(self, x0: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
        """States at the interval boundaries, shape (N + 1, n), by RK4 with S substeps per
        interval (see :func:`tocopt.model.integration.rollout`)."""
        return integration.rk4_rollout(self, x0, U, dt, S)

    def substep_rollout(self, x0: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
        """The state after every RK4 substep, shape (N S + 1, n) (row ``k S`` is knot k):
        the rollout of ``N S`` intervals of width ``dt / S``, each control repeated S
        times, one substep each (the same arithmetic as :meth:`rollout`)."""
        return self.rollout(x0, np.repeat(U, S, axis=0), dt / S, 1)

    def linearize(self, x0: np.ndarray, U: np.ndarray, dt: float, S: int, keep: dict | None = None):
        """(X (N + 1, n), A (N, n, n), B (N, n, m), c (N, n)): the rollout and the exact
        interval Jacobians (see :func:`tocopt.model.integration.linearize`). ``keep`` (the
        substep states and Jacobians) is filled by robot dynamics only."""
        return integration.rk4_linearize(self, x0, U, dt, S)

    def rollout_apart(self, X: np.ndarray, U: np.ndarray, dt: float, S: int) -> np.ndarray:
        """The end of every interval from its own start (multiple shooting's flows): row k
        is interval k integrated from ``X[k]`` under ``U[k]``, shape (N, n); X (N, n)."""
        return np.array([self.rollout(X[k], U[k : k + 1], dt, S)[-1] for k in range(X.shape[0])])

    def linearize_apart(self, X: np.ndarray, U: np.ndarray, dt: float, S: int):
        """(ends (N, n), A (N, n, n), B (N, n, m), c (N, n)): :meth:`rollout_apart` and
        each interval's exact Jacobians at its own start ``X[k]``."""
        N, n = X.shape
        ends, A = np.empty((N, n)), np.empty((N, n, n))
        B, c = np.empty((N, n, U.shape[1])), np.empty((N, n))
        for k in range(N):
            Xk, Ak, Bk, ck = self.linearize(X[k], U[k : k + 1], dt, S)
            ends[k], A[k], B[k], c[k] = Xk[-1], Ak[0], Bk[0], ck[0]
        return ends, A, B, c


class RobotDynamics(Dynamics):
    """Forward dynamics of a :class:`tocopt.Robot` with viscous friction.

    Parameters
    ----------
    robot : tocopt.Robot
    """

    def __init__(self, robot) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()
        self.m = robot.nq
        self.nx = 2 * self.m
        self.nu = self.m
        self.K = np.array(robot.friction, dtype=float)
        self._out = np.empty(self.nx)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Joint acceleration ``ABA(q, v, u - K v)``, shape (m,) [rad/s^2]."""
        return pin.aba(self.model, self.data, q, v, u - self.K * v)

    def f(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        m = self.m
        v = x[m:]
        out = np.empty(self.nx)
        out[:m] = v
        out[m:] = pin.aba(self.model, self.data, x[:m], v, u - self.K * v)
        return out

    def jacobian_buffers(self, count: int) -> tuple[np.ndarray, np.ndarray]:
        m = self.m
        fx = np.zeros((count, self.nx, self.nx))
        fx[:, :m, m:] = np.eye(m)
        return fx, np.zeros((count, self.nx, self.nu))

    def derivatives(self, x, u, fx, fu):
        m = self.m
        v = x[m:]
        dq, dv, minv = pin.computeABADerivatives(
            self.model, self.data, x[:m], v, u - self.K * v
        )
        # The returned arrays alias self.data and are overwritten by the next call: the
        # assignments below copy them.
        fx[m:, :m] = dq
        fx[m:, m:] = dv - minv * self.K  # d/dv of ABA(q, v, u - K v): Minv @ diag(K)
        fu[m:] = minv
        out = np.empty(self.nx)
        out[:m] = v
        out[m:] = self.data.ddq
        return out

    def stiffness(self, states: np.ndarray) -> float:
        return self.robot.fastest_rate(np.atleast_2d(states)[:, : self.m])

    # q and v apart, on Pinocchio directly: the per-call numpy overhead of the generic
    # kernels costs as much as ABA itself at this size
    def rollout(self, x0, U, dt, S):
        return integration.robot_rollout(self, x0, U, dt, S)

    def substep_rollout(self, x0, U, dt, S):
        return integration.robot_rollout(self, x0, U, dt, S, every_substep=True)

    def linearize(self, x0, U, dt, S, keep=None):
        return integration.robot_linearize(self, x0, U, dt, S, keep)

    def rollout_apart(self, X, U, dt, S):
        # one call of the robot kernel, restarted at each node
        return integration.robot_rollout(self, X, U, dt, S, apart=True)[1:]

    def linearize_apart(self, X, U, dt, S):
        ends, A, B, c = integration.robot_linearize(self, X, U, dt, S, apart=True)
        return ends[1:], A, B, c


class ODEDynamics(Dynamics):
    """Any ODE ``x' = f(x, u)`` given as Python callables.

    Parameters
    ----------
    f : callable (x (n,), u (m,)) -> (n,)
        The right-hand side.
    jacobian : callable (x, u) -> (fx (n, n), fu (n, m))
        Its Jacobians.
    nx, nu : int
        State and control dimensions.
    stiffness : float
        Fastest decay rate of the linearised system [1/s] (0 if none): the integrator
        chooses its substep from it.
    """

    def __init__(
        self,
        f: Callable[[np.ndarray, np.ndarray], np.ndarray],
        jacobian: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
        nx: int,
        nu: int,
        stiffness: float = 0.0,
    ) -> None:
        self._f = f
        self._jac = jacobian
        self.nx = int(nx)
        self.nu = int(nu)
        self._stiffness = float(stiffness)

    def f(self, x, u):
        return np.asarray(self._f(x, u), dtype=float)

    def derivatives(self, x, u, fx, fu):
        jx, ju = self._jac(x, u)
        fx[...] = jx
        fu[...] = ju
        return self.f(x, u)

    def stiffness(self, states):
        return self._stiffness


def inverse_dynamics_acceleration(robot, q, v, u) -> np.ndarray:
    """``M(q)^{-1} (u - K v - C(q, v) v - g(q))`` from CRBA and the nonlinear effects.

    An independent route to the acceleration, used to check :class:`RobotDynamics`.
    Shapes (m,) in, (m,) out [rad/s^2].
    """
    model = robot.model
    data = model.createData()
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.nonLinearEffects(model, data, q, v)
    return np.linalg.solve(M, u - robot.friction * v - h)
