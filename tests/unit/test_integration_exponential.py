"""Exponential RK4 on the frozen friction operator (``Integrator(scheme='etdrk4')``).

References used
---------------
- A closed form: one vertical joint (gravity exerts no torque about it) with viscous
  friction under constant torque, ``v(t) = tau/K + (v0 - tau/K) e^{-K t / I}``. Its mass
  matrix is constant, so the frozen operator is the exact one and the scheme integrates
  it to rounding, however stiff; scipy's DOP853 at tight tolerances agrees.
- The order: the same joint mounted horizontally (a pendulum with stiff friction):
  the error against DOP853 falls by about 2^4 per halving of the substep.
- Central differences of the map itself for A_k, B_k, c_k.
- The substep rule: the largest ``|eig((M(q)^-1 - M(q_ref)^-1) K)|`` over the start-goal
  line from ``numpy.linalg.eigvals``, and DOP853 re-simulations at the substeps it gives.
- ``phi_j`` of a diagonal matrix: the scalar closed forms.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tocopt
from tocopt.model.chain_urdf import chain_urdf
from tocopt.model.exponential import ExponentialRobotDynamics, phi_functions
from tocopt.model.integration import Integrator, resimulate

MK2_Q0 = np.zeros(5)
MK2_QF = np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])

ROTOR = """<?xml version="1.0"?>
<robot name="rotor">
  <link name="base"/>
  <joint name="spin" type="revolute">
    <parent link="base"/>
    <child link="arm"/>
    <origin xyz="0 0 0.1" rpy="{rpy}"/>
    <axis xyz="0 0 1"/>
    <limit effort="2" lower="-100" upper="100" velocity="1000"/>
    <dynamics damping="{damping}" friction="0"/>
  </joint>
  <link name="arm">
    <inertial>
      <origin xyz="0.05 0 0" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
  </link>
</robot>
"""
ROTOR_INERTIA = 0.0005 + 0.4 * 0.05**2  # about the joint axis (parallel-axis theorem)


def rotor(tmp_path, damping, horizontal=False):
    path = tmp_path / f"rotor_{damping}_{horizontal}.urdf"
    # horizontal: the axis turned to lie flat, so that gravity swings the arm
    path.write_text(ROTOR.format(damping=damping, rpy="1.5707963267948966 0 0" if horizontal else "0 0 0"))
    return tocopt.Robot.from_urdf(path)


def etd_problem(robot, q0, qf, N, **integrator):
    return tocopt.TimeOptimalProblem(robot, q0, qf, N=N,
                                     integrator=Integrator(scheme="etdrk4", **integrator))


def test_phi_functions_of_a_diagonal_matrix():
    z = np.array([-30.0, -1.0, -1e-6, 0.0, 0.5])
    phi = phi_functions(np.diag(z))
    e = np.exp(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        closed = [e, (e - 1) / z, (e - 1 - z) / z**2, (e - 1 - z - z**2 / 2) / z**3]
    small = np.abs(z) < 1e-3  # the closed forms cancel there: the series' first terms
    series = [1 + z, 1 + z / 2, 0.5 + z / 6, 1 / 6 + z / 24]
    for j in range(4):
        expected = np.where(small, series[j], closed[j])
        np.testing.assert_allclose(np.diag(phi[j]), expected, rtol=1e-9, atol=0)
        assert np.abs(phi[j] - np.diag(np.diag(phi[j]))).max() == 0.0


@pytest.mark.parametrize("substeps", [1, 2, 5])
def test_stiff_rotor_under_constant_torque_is_exact(tmp_path, substeps):
    damping = 2.0  # K / I = 444 /s: RK4 would need h < 6 ms to stay stable, 1 ms to be accurate
    robot = rotor(tmp_path, damping)
    np.testing.assert_allclose(robot.mass_matrix([0.3]), [[ROTOR_INERTIA]], rtol=1e-12)
    rate = damping / ROTOR_INERTIA
    rng = np.random.default_rng(2)
    N, dt = 8, 0.02
    U = rng.uniform(-2, 2, (N, 1))
    problem = etd_problem(robot, [0.2], [1.0], N, substeps_fixed=substeps)
    problem_rk4 = tocopt.TimeOptimalProblem(robot, [0.2], [1.0], N=N,
                                            integrator=Integrator(substeps_fixed=substeps))
    X = problem.rollout(U, dt)
    X_ref, _, _ = problem.resimulate(U, dt, rtol=1e-13, atol=1e-14)
    q, v = 0.2, 0.0
    for k in range(N):
        tau = U[k, 0]
        v_inf = tau / damping
        decay = np.exp(-rate * dt)
        q, v = q + v_inf * dt + (v - v_inf) * (1 - decay) / rate, v_inf + (v - v_inf) * decay
        np.testing.assert_allclose(X[k + 1], [q, v], rtol=0, atol=1e-12)
        np.testing.assert_allclose(X_ref[k + 1], [q, v], rtol=0, atol=1e-10)
    # RK4 at the same substeps is far off (unstable at one substep: h K / I = 8.9)
    assert np.abs(problem_rk4.rollout(U, dt) - X).max() > 1e-4


def test_error_falls_as_h_to_the_fourth_on_a_stiff_pendulum(tmp_path):
    robot = rotor(tmp_path, damping=1.0, horizontal=True)  # K / I = 667 /s
    dyn = ExponentialRobotDynamics(robot, [0.0])
    rng = np.random.default_rng(3)
    U = rng.uniform(-1, 1, (4, 1))
    dt, x0 = 0.05, np.array([0.3, 0.0])
    assert robot.gravity_torque([0.3])[0] != 0  # gravity acts: the scheme is not exact
    X_ref, _, _ = resimulate(dyn, x0, U, dt, rtol=1e-13, atol=1e-15)
    # DOP853 is the reference: tighter still, one problem per interval by hand
    x = x0
    for u in U:
        x = solve_ivp(lambda _t, y: dyn.f(y, u), (0, dt), x, method="DOP853",
                      rtol=3e-14, atol=1e-16).y[:, -1]
    np.testing.assert_allclose(x, X_ref[-1], rtol=0, atol=5e-14)
    # h K / I from 2.1 down: RK4 itself is unstable above 2.8
    errors = [np.abs(dyn.rollout(x0, U, dt, S)[-1] - X_ref[-1]).max() for S in (16, 32, 64)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.7) and np.all(orders < 4.3), (errors, orders)
    assert errors[-1] > 10 * np.abs(x - X_ref[-1]).max()


def central_interval_jacobians(dyn, x, u, dt, S, eps=1e-6):
    """A, B, c of one interval map by central differences of its rollout."""
    def F(xi, ui, ti):
        return dyn.rollout(xi, ui[None, :], ti, S)[1]
    n, m = x.size, u.size
    A = np.stack([(F(x + eps * e, u, dt) - F(x - eps * e, u, dt)) / (2 * eps) for e in np.eye(n)], 1)
    B = np.stack([(F(x, u + eps * e, dt) - F(x, u - eps * e, dt)) / (2 * eps) for e in np.eye(m)], 1)
    c = (F(x, u, dt + eps) - F(x, u, dt - eps)) / (2 * eps)
    return A, B, c


def test_interval_jacobians_match_central_differences(mk2):
    problem = etd_problem(mk2, MK2_Q0, MK2_QF, 3)
    dyn = problem.workspace().dynamics
    assert isinstance(dyn, ExponentialRobotDynamics)
    rng = np.random.default_rng(4)
    U = rng.uniform(-0.8, 0.8, (3, 5)) * mk2.torque_upper
    x0 = np.concatenate((rng.uniform(-1, 1, 5), rng.uniform(-2, 2, 5)))
    dt, S = 0.021, 7
    keep = {}
    X, A, B, c = dyn.linearize(x0, U, dt, S, keep)
    np.testing.assert_allclose(X, dyn.rollout(x0, U, dt, S), rtol=0, atol=1e-12)
    np.testing.assert_allclose(keep["X_sub"], dyn.substep_rollout(x0, U, dt, S), rtol=0, atol=1e-12)
    for k in range(3):
        Ad, Bd, cd = central_interval_jacobians(dyn, X[k], U[k], dt, S)
        for got, ref in ((A[k], Ad), (B[k], Bd), (c[k], cd)):
            assert np.abs(got - ref).max() <= 1e-7 * np.abs(ref).max()
    # the kept substep Jacobians are those of one substep, an interval of dt / S
    t = 2 * S + 3
    G = keep["G"][t]
    Ad, Bd, cd = central_interval_jacobians(dyn, keep["X_sub"][t], U[2], dt / S, 1)
    assert np.abs(G[:10, :10] - Ad).max() <= 1e-7 * np.abs(Ad).max()
    assert np.abs(G[:10, 10:15] - Bd).max() <= 1e-7 * np.abs(Bd).max()
    assert np.abs(G[:10, -1] * S - cd).max() <= 1e-7 * np.abs(cd).max()


def residual_rate_by_eigvals(robot, q0, qf):
    K = np.diag(robot.friction)
    q_ref = 0.5 * (np.asarray(q0) + np.asarray(qf))
    ref = np.linalg.solve(robot.mass_matrix(q_ref), K)
    return max(np.abs(np.linalg.eigvals(np.linalg.solve(robot.mass_matrix(q), K) - ref)).max()
               for q in np.linspace(q0, qf, 5))


def bang_bang(robot, N, seed):
    rng = np.random.default_rng(seed)
    return np.where(rng.random((N, robot.nq)) < 0.5, robot.torque_upper, robot.torque_lower)


def check_substep_rule(robot, q0, qf, dt, N=10):
    """The rule's stiffness, its substeps, and the error at them against DOP853; returns
    (substeps of RK4, substeps of the exponential scheme, its error)."""
    problem = etd_problem(robot, q0, qf, N)
    expected = residual_rate_by_eigvals(robot, q0, qf)
    assert problem.integration_stiffness == pytest.approx(expected, rel=1e-8, abs=1e-9)
    integ = problem.integrator
    S = problem.substeps(dt)
    h = dt / S
    assert h * expected <= integ.step_rate * (1 + 1e-9) and h <= integ.max_substep * (1 + 1e-9)
    assert S == max(2, int(np.ceil(dt / min(integ.max_substep, integ.step_rate / expected
                                          if expected > 0 else np.inf) - 1e-9)))
    U = bang_bang(robot, N, seed=1) * 0.7
    X = problem.rollout(U, dt)
    X_ref, _, _ = problem.resimulate(U, dt)
    rk4 = tocopt.TimeOptimalProblem(robot, q0, qf, N=N)
    return rk4.substeps(dt), S, np.abs(X - X_ref).max()


def test_substep_rule_mk2(mk2):
    S_rk4, S, error = check_substep_rule(mk2, MK2_Q0, MK2_QF, 0.023)
    # the wrist's 714/s is left to the operator: the 2 ms bound sets the substeps
    assert (S_rk4, S) == (33, 12)
    assert error < 3e-5  # RK4 at 12 substeps: 7.6e-5 on the default answer


def test_substep_rule_ur5(ur5):
    q0 = np.zeros(6)
    qf = np.array([1.0, -0.8, 0.9, 0.3, -0.5, 0.7])
    S_rk4, S, error = check_substep_rule(ur5, q0, qf, 0.03)
    # no friction: nothing is stiff and both schemes take the 2 ms bound's substeps;
    # the exponential one then integrates q' = v exactly and the rest as accurately
    assert ur5.friction.max() == 0 and S == S_rk4 == 15
    rk4 = tocopt.TimeOptimalProblem(ur5, q0, qf, N=10)
    U = bang_bang(ur5, 10, seed=1) * 0.7
    error_rk4 = np.abs(rk4.rollout(U, 0.03) - rk4.resimulate(U, 0.03)[0]).max()
    assert error < 1.5 * error_rk4


def test_substep_rule_stiff_friction_chain(tmp_path):
    links = [
        dict(axis=(0, 0, 1), direction=(1, 0, 0), length=0.3, box=(0.3, 0.05, 0.05), mass=2.0, damping=0.5),
        dict(axis=(0, 1, 0), direction=(1, 0, 0), length=0.25, box=(0.25, 0.04, 0.04), mass=1.0, damping=0.3),
        dict(axis=(1, 0, 0), direction=(1, 0, 0), length=0.05, box=(0.05, 0.02, 0.02), mass=0.05, damping=0.05),
    ]
    links = [{k: np.array(v, dtype=float) if isinstance(v, tuple) else v for k, v in link.items()}
             for link in links]
    path = tmp_path / "stiff_chain.urdf"
    path.write_text(chain_urdf(links, [20.0, 10.0, 1.0]))
    robot = tocopt.Robot.from_urdf(path)
    q0, qf = np.zeros(3), np.array([0.8, -0.6, 1.0])
    S_rk4, S, error = check_substep_rule(robot, q0, qf, 0.03)
    assert S_rk4 > 5 * S  # the distal link's rate is what RK4 resolves, not this scheme
    # M(q)^-1 K changes along this motion (the distal row's coupling from 40 to 22 and
    # 0 to -105 /s): the frozen operator leaves an error that the substeps still have to
    # bring down, at the scheme's order, while RK4 at these substeps is unstable
    U = bang_bang(robot, 10, seed=1) * 0.7
    errors = []
    for substeps in (S, 2 * S, 4 * S):
        p = etd_problem(robot, q0, qf, 10, substeps_fixed=substeps)
        errors.append(np.abs(p.rollout(U, 0.03) - p.resimulate(U, 0.03)[0]).max())
    assert errors[0] == pytest.approx(error, rel=1e-12)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.5), (errors, orders)
    rk4 = tocopt.TimeOptimalProblem(robot, q0, qf, N=10, integrator=Integrator(substeps_fixed=S))
    with np.errstate(all="ignore"):
        X_rk4 = rk4.rollout(U, 0.03)
    assert not np.all(np.abs(X_rk4 - rk4.resimulate(U, 0.03)[0]) < 1.0)


@pytest.mark.parametrize("scheme", ["RK4", "etd", "", None, 4])
def test_unknown_scheme_is_refused(scheme):
    with pytest.raises(tocopt.InputError, match="Integrator.scheme must be one of rk4, etdrk4"):
        Integrator(scheme=scheme)


def test_exponential_scheme_needs_a_robot():
    system = tocopt.ODESystem(lambda x, u: np.array([x[1], u[0]]),
                              lambda x, u: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
                              state_dim=2, control_dim=1, control_lower=[-1.0], control_upper=[1.0])
    with pytest.raises(tocopt.InputError, match="needs a tocopt.Robot"):
        tocopt.TimeOptimalProblem.from_states(system, [0.0, 0.0], [1.0, 0.0], 10, (0.01, 0.1),
                                              integrator=Integrator(scheme="etdrk4"))


def test_mk2_solve_with_the_exponential_scheme_round_trips(mk2, tmp_path):
    """A whole solve: its answer checked against DOP853 independently of the solver's own
    check, the same t_f as the RK4 default's recorded optimum to 1e-6, and the result
    file read back with the scheme (its rollout reproduces the recorded states)."""
    problem = etd_problem(mk2, MK2_Q0, MK2_QF, 20)
    solution = tocopt.solve(problem)
    assert solution.status.value == "converged"
    assert problem.substeps(solution.dt) == 12
    assert solution.t_final == pytest.approx(0.457455761, rel=1e-6)
    X_ref, _, _ = problem.resimulate(solution.controls, solution.dt)
    assert np.abs(X_ref[-1] - np.array(problem.xf)).max() < 2e-5
    assert np.abs(problem.rollout(solution.controls, solution.dt)[-1] - X_ref[-1]).max() < 2e-5
    loaded = tocopt.load(solution.save(tmp_path / "etd.json"))
    assert loaded.problem.integrator.scheme == "etdrk4"
    assert np.array_equal(loaded.controls, solution.controls) and loaded.dt == solution.dt


def test_kernel_is_the_scheme_written_from_its_formulas(mk2):
    """The kernel's substep against Krogstad's formulas evaluated directly (dyn.f and the
    phi functions of scipy's expm, one matrix product at a time)."""
    from scipy.linalg import expm

    q_ref = 0.5 * (MK2_Q0 + MK2_QF)
    dyn = ExponentialRobotDynamics(mk2, q_ref)
    m, n = 5, 10
    L = np.zeros((n, n))
    L[:m, m:] = np.eye(m)
    L[m:, m:] = -np.linalg.solve(mk2.mass_matrix(q_ref), np.diag(mk2.friction))
    rng = np.random.default_rng(6)
    x = np.concatenate((rng.uniform(-1, 1, m), rng.uniform(-3, 3, m)))
    U = rng.uniform(-0.8, 0.8, (2, m)) * mk2.torque_upper
    dt, S = 0.02, 3
    h = dt / S

    # phi_j(A) as the top-right block of expm([[A, I, ..], [0, 0, I, ..], ..]) of size
    # (j + 1) n, one exponential per j (phi_functions takes them from one of size 4n)
    def phi_chain(A):
        out = [expm(A)]
        for j in range(1, 4):
            Z = np.zeros(((j + 1) * n, (j + 1) * n))
            Z[:n, :n] = A
            for i in range(j):
                Z[i * n:(i + 1) * n, (i + 1) * n:(i + 2) * n] = np.eye(n)
            out.append(expm(Z)[:n, j * n:])
        return out

    E, p1, p2, p3 = phi_chain(h * L)
    Eh, q1, q2, _ = phi_chain(0.5 * h * L)
    X = [x]
    for u in U:
        for _ in range(S):
            g = lambda y: dyn.f(y, u) - L @ y  # noqa: E731
            N1 = g(x)
            y2 = Eh @ x + 0.5 * h * q1 @ N1
            N2 = g(y2)
            y3 = Eh @ x + 0.5 * h * q1 @ N1 + h * q2 @ (N2 - N1)
            N3 = g(y3)
            y4 = E @ x + h * p1 @ N1 + 2 * h * p2 @ (N3 - N1)
            N4 = g(y4)
            x = E @ x + h * ((p1 - 3 * p2 + 4 * p3) @ N1 + 2 * (p2 - 2 * p3) @ (N2 + N3)
                             + (4 * p3 - p2) @ N4)
            X.append(x)
    np.testing.assert_allclose(dyn.substep_rollout(X[0], U, dt, S), np.array(X),
                               rtol=0, atol=1e-12)
