"""The fixed-step RK4 zero-order-hold map (``rollout``) and its substep choice.

References used
---------------
- scipy's adaptive DOP853 (``resimulate``, rtol 1e-11) for the MK2 with bang-bang
  torques at dt = 0.023 s: the default :class:`Integrator` must be within 1e-5; DOP853's
  own accuracy is checked by tightening its tolerances.
- The order of RK4: on a non-stiff random chain (no friction) the error against DOP853
  must fall by 2^4 each time ``substeps_fixed`` doubles.
- A closed-form solution: one vertical joint (gravity exerts no torque about it) under
  piecewise-constant torque, ``I a = u - K v``: exponential approach to ``u / K`` with
  friction, a parabola without (which RK4 integrates exactly).
- The stiffness that sets the substep: the largest generalised eigenvalue of (K, M(q))
  from ``scipy.linalg.eigh``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

import tocopt
from tocopt.model.dynamics import RobotDynamics
from tocopt.model.integration import Integrator, resimulate, rollout

MK2_Q0 = np.zeros(5)
MK2_QF = np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])


def bang_bang(robot, N, seed):
    """Random bang-bang torques: every joint at one of its bounds on every interval."""
    rng = np.random.default_rng(seed)
    upper = rng.random((N, robot.nq)) < 0.5
    return np.where(upper, robot.torque_upper, robot.torque_lower)


def test_mk2_default_integrator_matches_dop853(mk2):
    problem = tocopt.TimeOptimalProblem(mk2, MK2_Q0, MK2_QF, N=20)
    dt = 0.023
    for seed in (0, 1):
        U = bang_bang(mk2, 20, seed)
        X_rk4 = problem.rollout(U, dt)
        X_ref, _, _ = problem.resimulate(U, dt)
        # DOP853 is the reference: tightening it moves x_N by far less than the bound.
        X_tighter, _, _ = problem.resimulate(U, dt, rtol=1e-13, atol=1e-14)
        assert np.abs(X_tighter[-1] - X_ref[-1]).max() < 1e-8
        assert np.abs(X_rk4[-1] - X_ref[-1]).max() < 1e-5
        # every boundary, not only the last one
        assert np.abs(X_rk4 - X_ref).max() < 1e-5
        np.testing.assert_array_equal(problem.final_state(U, dt), X_rk4[-1])


def test_rk4_error_falls_as_h_to_the_fourth(random_chain_urdf):
    # Without friction the chain is not stiff, so the asymptotic regime starts at a few
    # substeps and the error ratio per halving of h is 2^4.
    robot = tocopt.Robot.from_urdf(random_chain_urdf(4, seed=1, damping=0.0))
    rng = np.random.default_rng(0)
    U = rng.uniform(-5, 5, (6, 4))
    dt = 0.02
    dyn = RobotDynamics(robot)
    x0 = np.zeros(8)
    X_ref, _, _ = resimulate(dyn, x0, U, dt, rtol=1e-13, atol=1e-14)
    errors = []
    for substeps in (2, 4, 8, 16):
        problem = tocopt.TimeOptimalProblem(
            robot, np.zeros(4), np.full(4, 0.5), N=6,
            integrator=Integrator(substeps_fixed=substeps),
        )
        assert problem.substeps(dt) == substeps
        errors.append(np.abs(problem.final_state(U, dt) - X_ref[-1]).max())
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.8) and np.all(orders < 4.2), orders
    assert errors[-1] > 1e-9  # still well above DOP853's own error


ONE_JOINT = """<?xml version="1.0"?>
<robot name="one_joint">
  <link name="base"/>
  <joint name="spin" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="2" lower="-100" upper="100" velocity="100"/>
    <dynamics damping="{damping}" friction="0"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="{cx} 0 0" rpy="0 0 0"/>
      <mass value="{mass}"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/>
    </inertial>
  </link>
</robot>
"""


def analytic_one_joint(q, v, u, K, inertia, t):
    """State after time t of I a = u - K v from (q, v) at constant u."""
    if K == 0:
        a = u / inertia
        return q + v * t + 0.5 * a * t * t, v + a * t
    rate = K / inertia
    v_inf = u / K
    decay = np.exp(-rate * t)
    v_t = v_inf + (v - v_inf) * decay
    q_t = q + v_inf * t + (v - v_inf) * (1 - decay) / rate
    return q_t, v_t


@pytest.mark.parametrize(
    "damping, substeps, tol",
    [
        (0.0, None, 1e-12),  # RK4 integrates the parabola exactly
        (0.5, None, 1e-6),  # default substeps: h * K / I ~ 0.09, RK4 error ~ 3e-7
        (0.5, 64, 1e-9),  # 8 times finer: the error falls by about 8^4
    ],
)
def test_single_joint_constant_torque_closed_form(tmp_path, damping, substeps, tol):
    mass, cx, izz = 0.8, 0.15, 0.004
    path = tmp_path / "one_joint.urdf"
    path.write_text(ONE_JOINT.format(damping=damping, cx=cx, mass=mass, izz=izz))
    robot = tocopt.Robot.from_urdf(path)
    inertia = izz + mass * cx * cx  # parallel-axis theorem about the vertical joint axis
    np.testing.assert_allclose(robot.mass_matrix([0.3]), [[inertia]], rtol=1e-12)
    rng = np.random.default_rng(5)
    N, dt = 12, 0.03
    U = rng.uniform(-2, 2, (N, 1))
    problem = tocopt.TimeOptimalProblem(
        robot, [0.2], [1.0], N=N, v0=[0.7], integrator=Integrator(substeps_fixed=substeps)
    )
    X = problem.rollout(U, dt)
    q, v = 0.2, 0.7
    for k in range(N):
        q, v = analytic_one_joint(q, v, U[k, 0], damping, inertia, dt)
        np.testing.assert_allclose(X[k + 1], [q, v], rtol=tol, atol=tol)
    # the module-level function is the same map
    X_direct = rollout(RobotDynamics(robot), np.array([0.2, 0.7]), U, dt, problem.substeps(dt))
    np.testing.assert_allclose(X_direct, X, rtol=0, atol=1e-15)


def test_stiffness_is_fastest_friction_rate(mk2):
    # problem.stiffness = max over the start-goal line of the largest eigenvalue of
    # M(q)^{-1} K, i.e. of the generalised problem K w = lambda M w.
    problem = tocopt.TimeOptimalProblem(mk2, MK2_Q0, MK2_QF, N=20)
    expected = max(
        scipy.linalg.eigh(np.diag(mk2.friction), mk2.mass_matrix(q), eigvals_only=True).max()
        for q in np.linspace(MK2_Q0, MK2_QF, 5)
    )
    assert problem.stiffness == pytest.approx(expected, rel=1e-10)
    # the default substep keeps h * lambda <= step_rate (0.5) and h <= max_substep
    integ = problem.integrator
    for dt in (0.005, 0.023, 0.15):
        h = dt / problem.substeps(dt)
        assert h * expected <= integ.step_rate * (1 + 1e-9)
        assert h <= integ.max_substep * (1 + 1e-9)


def test_relinearized_final_state_jacobian_is_the_whole_linearisation(mk2):
    """S at a point that differs from a linearised one in u_k only (or in dt), from the
    intervals k .. N-1 relinearised, equals S from the whole horizon linearised again."""
    from tocopt.model.integration import (final_state_jacobian, linearize,
                                    relinearized_final_state_jacobian)
    from tocopt.problem.time_optimal import Linearization

    problem = tocopt.TimeOptimalProblem(mk2, MK2_Q0, MK2_QF, N=8)
    dyn = problem.workspace().dynamics
    x0 = np.array(problem.x0)
    U = bang_bang(mk2, 8, seed=3) * 0.6
    dt, S = 0.03, 12
    X, A, B, c = linearize(dyn, x0, U, dt, S)
    base = Linearization(X, A, B, c)
    for k, dt_q in ((0, dt), (3, dt), (7, dt), (5, dt * (1 + 1e-6))):
        Uq = U.copy()
        Uq[k, 1] += 1e-3
        full = final_state_jacobian(*linearize(dyn, x0, Uq, dt_q, S)[1:])
        fast = relinearized_final_state_jacobian(dyn, base, U, dt, Uq, dt_q, S)
        assert np.max(np.abs(fast - full)) <= 1e-12 * np.max(np.abs(full))
    same = relinearized_final_state_jacobian(dyn, base, U, dt, U.copy(), dt, S)
    assert np.array_equal(same, final_state_jacobian(A, B, c))


@pytest.mark.parametrize("scheme", ["rk4", "etdrk4"])
def test_flows_apart_are_the_one_interval_flows(mk2, scheme):
    """Multiple shooting's flows in one call (``rollout_apart``, ``linearize_apart``: the
    robot kernel restarted at each node) against one ``rollout`` / ``linearize`` call per
    interval from its node, the way they were computed before; the exponential scheme
    keeps its own integrator interval by interval."""
    problem = tocopt.TimeOptimalProblem(mk2, MK2_Q0, MK2_QF, N=6,
                                        integrator=Integrator(scheme=scheme))
    dyn = problem.workspace().dynamics
    rng = np.random.default_rng(11)
    X = np.concatenate((rng.uniform(-1, 1, (6, 5)), rng.uniform(-3, 3, (6, 5))), axis=1)
    U = bang_bang(mk2, 6, seed=4) * 0.7
    dt, S = 0.03, 7
    ends = dyn.rollout_apart(X, U, dt, S)
    lin = dyn.linearize_apart(X, U, dt, S)
    for k in range(6):
        one = dyn.rollout(X[k], U[k : k + 1], dt, S)[-1]
        Xk, Ak, Bk, ck = dyn.linearize(X[k], U[k : k + 1], dt, S)
        np.testing.assert_allclose(ends[k], one, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(lin[0][k], Xk[-1], rtol=1e-14, atol=1e-14)
        for got, want in zip(lin[1:], (Ak[0], Bk[0], ck[0])):
            np.testing.assert_allclose(got[k], want, rtol=1e-13, atol=1e-13 * np.abs(want).max())
    # the restarts are real: a chained rollout from X[0] differs after the first interval
    assert np.abs(ends[1] - dyn.rollout(X[0], U[:2], dt, S)[2]).max() > 1e-3
