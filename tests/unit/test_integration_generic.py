"""The generic ODE path of the interval maps (``Dynamics.rollout`` / ``linearize``, i.e.
``integration.rk4_rollout`` / ``rk4_linearize`` and ``_chain_stages``).

References used
---------------
- Central differences of the generic path's own final-state map and interval maps.
- The robot fast path (``RobotDynamics``' kernels on Pinocchio): the MK2's dynamics
  wrapped as a plain :class:`tocopt.ODESystem` must give the same states and Jacobians
  (the same RK4 arithmetic, summed in another order).
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.model import integration
from tocopt.model.dynamics import Dynamics, RobotDynamics
from tocopt.model.integration import Integrator

SUBSTEPS = 12
H_U, H_DT, H_X = 1e-4, 1e-7, 1e-6


@pytest.fixture(scope="module")
def pair(mk2):
    """(robot problem, the same problem on the MK2's dynamics as a generic ODESystem,
    controls, dt)."""
    fixed = Integrator(substeps_fixed=SUBSTEPS)
    q0, qf = np.zeros(5), np.radians([90, -90, 90, 0, 0])
    robot_problem = tocopt.TimeOptimalProblem(mk2, q0, qf, N=4, integrator=fixed)
    dyn = RobotDynamics(mk2)  # its own Pinocchio Data, used only through the callables

    def f(x, u):
        return dyn.f(x, u)

    def jacobian(x, u):
        fx, fu = dyn.jacobian_buffers(1)
        dyn.derivatives(x, u, fx[0], fu[0])
        return fx[0], fu[0]

    system = tocopt.ODESystem(f, jacobian, 10, 5, mk2.torque_lower, mk2.torque_upper, name="mk2-ode")
    ode_problem = tocopt.TimeOptimalProblem.from_states(
        system, robot_problem.x0, robot_problem.xf, N=4, integrator=fixed)
    rng = np.random.default_rng(3)
    U = rng.uniform(-0.8, 0.8, (4, 5)) * mk2.torque_upper
    return robot_problem, ode_problem, U, 0.03


def test_the_ode_problem_takes_the_generic_path(pair):
    robot_problem, ode_problem, _, _ = pair
    assert type(ode_problem.workspace().dynamics).rollout is Dynamics.rollout
    assert type(ode_problem.workspace().dynamics).linearize is Dynamics.linearize
    assert type(robot_problem.workspace().dynamics).linearize is not Dynamics.linearize


def test_generic_path_matches_the_robot_fast_path(pair):
    robot_problem, ode_problem, U, dt = pair
    X_fast = robot_problem.rollout(U, dt)
    X_gen = ode_problem.rollout(U, dt)
    np.testing.assert_allclose(X_gen, X_fast, rtol=1e-12, atol=1e-12)
    fast, gen = robot_problem.linearize(U, dt), ode_problem.linearize(U, dt)
    np.testing.assert_allclose(gen.X, fast.X, rtol=1e-12, atol=1e-12)
    for name in ("A", "B", "c"):
        a, b = getattr(gen, name), getattr(fast, name)
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max(), err_msg=name)


def test_generic_final_state_jacobian_matches_central_differences(pair):
    _, problem, U, dt = pair
    _, S = problem.final_state_jacobian(U, dt)
    N, m = U.shape
    cols = []
    for k in range(N):
        for j in range(m):
            Up, Um = U.copy(), U.copy()
            Up[k, j] += H_U
            Um[k, j] -= H_U
            cols.append((problem.final_state(Up, dt) - problem.final_state(Um, dt)) / (2 * H_U))
    cols.append((problem.final_state(U, dt + H_DT) - problem.final_state(U, dt - H_DT)) / (2 * H_DT))
    ref = np.array(cols).T
    err = np.abs(S - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert err.max() < 1e-6


def test_generic_interval_jacobians_match_central_differences(pair):
    _, problem, U, dt = pair
    lin = problem.linearize(U, dt)
    dyn = problem.workspace().dynamics
    n, m = problem.n, problem.m

    def step(x, u, tau):
        return integration.rk4_rollout(dyn, x, u[None, :], tau, SUBSTEPS)[1]

    for k in range(problem.N):
        x, u = lin.X[k], U[k]
        A = np.column_stack([(step(x + e, u, dt) - step(x - e, u, dt)) / (2 * H_X)
                             for e in H_X * np.eye(n)])
        B = np.column_stack([(step(x, u + e, dt) - step(x, u - e, dt)) / (2 * H_U)
                             for e in H_U * np.eye(m)])
        c = (step(x, u, dt + H_DT) - step(x, u, dt - H_DT)) / (2 * H_DT)
        np.testing.assert_allclose(lin.A[k], A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(lin.B[k], B, rtol=1e-6, atol=1e-6 * np.abs(B).max())
        np.testing.assert_allclose(lin.c[k], c, rtol=1e-6, atol=1e-6 * np.abs(c).max())


def test_a_dynamics_kernel_override_is_what_integration_calls(pair):
    robot_problem, _, U, dt = pair
    calls = []

    class Counting(RobotDynamics):
        def rollout(self, x0, U, dt, S):
            calls.append(S)
            return super().rollout(x0, U, dt, S)

    dyn = Counting(robot_problem.robot)
    X = integration.rollout(dyn, np.array(robot_problem.x0), U, dt, SUBSTEPS)
    assert calls == [SUBSTEPS]
    np.testing.assert_array_equal(X, robot_problem.rollout(U, dt))
