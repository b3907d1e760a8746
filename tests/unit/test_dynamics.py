"""``tocopt.model.dynamics.RobotDynamics``: the right-hand side ``f(x, u)`` and its Jacobians.

References used
---------------
- ``f`` (ABA with ``tau = u - K v``) against ``M(q)^{-1}(u - K v - C(q, v) v - g(q))``
  from CRBA and the nonlinear effects (``inverse_dynamics_acceleration``), a different
  algorithm, on the MK2, the UR5, the Panda and a random chain.
- The same acceleration against a mass matrix assembled column by column from RNEA
  (``rnea(q, 0, e_j) - g``), independent of both ABA and CRBA.
- Friction sign: the power balance ``dE/dt = v^T (u - K v)`` of the total energy
  ``E = T(q, v) + V(q)`` (Pinocchio's kinetic and potential energies), with ``dE/dt``
  taken by central differences along ``f``; and ``-v^T K v <= 0``.
- ``derivatives(x, u, fx, fu)`` against central differences of ``f``; and the arrays it
  fills must not alias Pinocchio's ``Data`` (a later call must not change them).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from tocopt.model.dynamics import RobotDynamics, inverse_dynamics_acceleration

ROBOTS = ["mk2", "ur5", "panda", "random_chain"]


@pytest.fixture(params=ROBOTS)
def robot(request):
    return request.getfixturevalue(request.param)


def random_states(robot, rng, count):
    """Random (q, v, u) within the joint ranges and torque bounds."""
    m = robot.nq
    lo = np.maximum(robot.position_lower, -np.pi)
    hi = np.minimum(robot.position_upper, np.pi)
    for _ in range(count):
        q = rng.uniform(lo, hi)
        v = rng.uniform(-3, 3, m)
        u = rng.uniform(robot.torque_lower, robot.torque_upper)
        yield q, v, u


def test_friction_parameters_loaded(mk2, ur5, panda, random_chain):
    # The URDFs' damping tags: MK2 0.5, random chain 0.2; the Panda URDF of
    # example-robot-data carries its own damping, the UR5 none.
    np.testing.assert_array_equal(mk2.friction, np.full(5, 0.5))
    np.testing.assert_array_equal(random_chain.friction, np.full(4, 0.2))
    np.testing.assert_array_equal(ur5.friction, np.zeros(6))
    np.testing.assert_array_equal(panda.friction, panda.model.damping)
    assert panda.nq == 7 and "panda_finger_joint1" not in panda.joint_names


def test_f_matches_crba_route(robot):
    dyn = RobotDynamics(robot)
    rng = np.random.default_rng(10)
    m = robot.nq
    for q, v, u in random_states(robot, rng, 15):
        f = dyn.f(np.concatenate((q, v)), u)
        np.testing.assert_array_equal(f[:m], v)
        ref = inverse_dynamics_acceleration(robot, q, v, u)
        np.testing.assert_allclose(f[m:], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_f_matches_rnea_mass_matrix(robot):
    # M(q) column j = rnea(q, 0, e_j) - g(q); C(q, v) v + g(q) = rnea(q, v, 0).
    model = robot.model
    data = model.createData()
    dyn = RobotDynamics(robot)
    rng = np.random.default_rng(11)
    m = robot.nq
    for q, v, u in random_states(robot, rng, 5):
        zero = np.zeros(m)
        g = pin.rnea(model, data, q, zero, zero).copy()
        M = np.column_stack([pin.rnea(model, data, q, zero, e) - g for e in np.eye(m)])
        h = pin.rnea(model, data, q, v, zero).copy()
        ref = np.linalg.solve(M, u - robot.friction * v - h)
        a = dyn.f(np.concatenate((q, v)), u)[m:]
        np.testing.assert_allclose(a, ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())
        np.testing.assert_allclose(dyn.acceleration(q, v, u), a, rtol=1e-12, atol=1e-12)


def total_energy(model, data, q, v):
    return pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(
        model, data, q
    )


def test_power_balance_and_friction_dissipates(robot):
    # d(T + V)/dt = v^T (u - K v) holds only if friction enters as -K v (opposing
    # motion); with the garbled sign of the paper it would be v^T (u + K v).
    model = robot.model
    data = model.createData()
    dyn = RobotDynamics(robot)
    rng = np.random.default_rng(12)
    m = robot.nq
    K = np.asarray(robot.friction)
    eps = 1e-6
    for q, v, u in random_states(robot, rng, 10):
        x = np.concatenate((q, v))
        xdot = dyn.f(x, u)
        xp, xm = x + eps * xdot, x - eps * xdot
        dE = (total_energy(model, data, xp[:m], xp[m:]) - total_energy(model, data, xm[:m], xm[m:])) / (2 * eps)
        expected = v @ u - v @ (K * v)
        scale = np.abs(v) @ np.abs(u) + v @ (K * v) + 1.0
        assert dE == pytest.approx(expected, abs=1e-6 * scale)
        assert -v @ (K * v) <= 0.0


def test_zero_torque_energy_decreases_with_friction(random_chain):
    # No input, gravity included in E: the energy can only fall, at the rate v^T K v.
    model = random_chain.model
    data = model.createData()
    dyn = RobotDynamics(random_chain)
    m = random_chain.nq
    rng = np.random.default_rng(13)
    x = np.concatenate((rng.uniform(-1, 1, m), rng.uniform(-3, 3, m)))
    u = np.zeros(m)
    h = 1e-3
    energies = []
    for _ in range(200):  # RK4 with a step far below the friction time constant
        energies.append(total_energy(model, data, x[:m], x[m:]))
        k1 = dyn.f(x, u)
        k2 = dyn.f(x + h / 2 * k1, u)
        k3 = dyn.f(x + h / 2 * k2, u)
        k4 = dyn.f(x + h * k3, u)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.all(np.diff(energies) < 0)


def central_jacobians(dyn, x, u, eps=1e-6):
    n, m = x.size, u.size
    fx = np.empty((n, n))
    fu = np.empty((n, m))
    for j in range(n):
        e = np.zeros(n)
        e[j] = eps
        fx[:, j] = (dyn.f(x + e, u) - dyn.f(x - e, u)) / (2 * eps)
    for j in range(m):
        e = np.zeros(m)
        e[j] = eps
        fu[:, j] = (dyn.f(x, u + e) - dyn.f(x, u - e)) / (2 * eps)
    return fx, fu


def test_derivatives_match_central_differences(robot):
    dyn = RobotDynamics(robot)
    rng = np.random.default_rng(14)
    for q, v, u in random_states(robot, rng, 4):
        x = np.concatenate((q, v))
        fx_buf, fu_buf = dyn.jacobian_buffers(1)
        f = dyn.derivatives(x, u, fx_buf[0], fu_buf[0])
        np.testing.assert_allclose(f, dyn.f(x, u), rtol=1e-12, atol=1e-12)
        fx_ref, fu_ref = central_jacobians(dyn, x, u)
        np.testing.assert_allclose(fx_buf[0], fx_ref, rtol=1e-5, atol=1e-6 * np.abs(fx_ref).max())
        np.testing.assert_allclose(fu_buf[0], fu_ref, rtol=1e-5, atol=1e-6 * np.abs(fu_ref).max())


def test_derivatives_do_not_alias_pinocchio_data(mk2):
    # computeABADerivatives returns views into Data; the Jacobians kept from one state
    # must survive the evaluation at the next.
    dyn = RobotDynamics(mk2)
    rng = np.random.default_rng(15)
    (q1, v1, u1), (q2, v2, u2) = random_states(mk2, rng, 2)
    x1, x2 = np.concatenate((q1, v1)), np.concatenate((q2, v2))
    fx, fu = dyn.jacobian_buffers(2)
    dyn.derivatives(x1, u1, fx[0], fu[0])
    kept = fx[0].copy(), fu[0].copy()
    dyn.derivatives(x2, u2, fx[1], fu[1])
    dyn.f(x2, u2)
    np.testing.assert_array_equal(fx[0], kept[0])
    np.testing.assert_array_equal(fu[0], kept[1])
    assert np.abs(fx[0] - fx[1]).max() > 1e-3  # different states, different Jacobians


@pytest.mark.parametrize("n_joints, seed", [(2, 1), (3, 2), (5, 3), (6, 4)])
def test_random_chains_of_several_sizes(random_chain_urdf, n_joints, seed):
    # Random axes, turned joint origins and turned principal axes of inertia: f against
    # the CRBA route and its Jacobians against central differences.
    from tocopt import Robot

    robot = Robot.from_urdf(random_chain_urdf(n_joints, seed, damping=0.3))
    dyn = RobotDynamics(robot)
    rng = np.random.default_rng(seed)
    m = robot.nq
    for q, v, u in random_states(robot, rng, 3):
        x = np.concatenate((q, v))
        ref = inverse_dynamics_acceleration(robot, q, v, u)
        np.testing.assert_allclose(dyn.f(x, u)[m:], ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
        fx, fu = dyn.jacobian_buffers(1)
        dyn.derivatives(x, u, fx[0], fu[0])
        fx_ref, fu_ref = central_jacobians(dyn, x, u)
        np.testing.assert_allclose(fx[0], fx_ref, rtol=1e-5, atol=1e-6 * np.abs(fx_ref).max())
        np.testing.assert_allclose(fu[0], fu_ref, rtol=1e-5, atol=1e-6 * np.abs(fu_ref).max())
