"""Exact Jacobians of the discrete final-state map ``x_N(u_0 .. u_{N-1}, dt)``.

References used
---------------
- Central differences of ``problem.final_state`` (the map itself, one column of
  ``S = dx_N/dp`` per perturbed decision variable) on the MK2, the UR5 and a random
  chain. The perturbation of ``dt`` is kept small enough that the RK4 substep count is
  the same at ``dt - h``, ``dt`` and ``dt + h`` (otherwise the map jumps).
- Each interval's ``A_k, B_k, c_k`` against central differences of the single-interval
  map ``rollout(x_k, u_k, dt)``; ``S`` against its products assembled forward in numpy.
- The costate gradient of ``J = N dt + |x_N - x_f|_Q^2`` against ``2 S^T Q r`` (+ N on
  the dt entry) and against central differences of ``J``.
- The paper's perturbation Jacobians (forward and central) against the analytic ones;
  ``method=`` on the call and ``jacobians=`` on the problem must both select them.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.model.integration import costate_gradient, rollout

H_U = 1e-4  # [N m]: central-difference truncation ~1e-9 relative, round-off ~1e-11
H_DT = 1e-7  # [s]: far from any change of the substep count near the dt used below


def make_case(name, request):
    """(problem, controls, dt) for one robot: N small, feasible, moderate motion."""
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng({"mk2": 0, "ur5": 1, "random_chain": 2}[name])
    if name == "mk2":
        q0, qf, N, frac = np.zeros(5), np.deg2rad([90, -90, 90, 0, 0]), 5, 1.0
    elif name == "ur5":
        # a realistic pose (elbow up) and a fifth of the torque range: joints stay in range
        q0 = np.array([0.0, -np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0])
        qf = np.array([1.0, -1.2, 1.2, 0.5, 0.5, 0.5])
        N, frac = 5, 0.2
    else:
        q0, qf, N, frac = np.zeros(robot.nq), np.full(robot.nq, 0.5), 6, 0.5
    problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=N)
    U = rng.uniform(-frac, frac, (N, robot.nq)) * robot.torque_upper
    dt = 0.023
    return problem, U, dt


@pytest.fixture(params=["mk2", "ur5", "random_chain"])
def case(request):
    return make_case(request.param, request)


def central_difference_S(problem, U, dt):
    N, m = U.shape
    cols = []
    for k in range(N):
        for j in range(m):
            Up, Um = U.copy(), U.copy()
            Up[k, j] += H_U
            Um[k, j] -= H_U
            cols.append((problem.final_state(Up, dt) - problem.final_state(Um, dt)) / (2 * H_U))
    cols.append(
        (problem.final_state(U, dt + H_DT) - problem.final_state(U, dt - H_DT)) / (2 * H_DT)
    )
    return np.array(cols).T


def column_relative_error(S, ref):
    """Largest error of each column relative to that column's largest entry."""
    return (np.abs(S - ref).max(axis=0) / np.abs(ref).max(axis=0)).max()


def test_S_matches_central_differences(case):
    problem, U, dt = case
    assert problem.substeps(dt - H_DT) == problem.substeps(dt) == problem.substeps(dt + H_DT)
    xN, S = problem.final_state_jacobian(U, dt)
    assert S.shape == (problem.n, problem.N * problem.m + 1)
    # the same map (the rollout and the linearisation may order the sums differently)
    np.testing.assert_allclose(xN, problem.final_state(U, dt), rtol=1e-13, atol=1e-13)
    ref = central_difference_S(problem, U, dt)
    assert np.abs(S - ref).max() / np.abs(ref).max() < 1e-6
    assert column_relative_error(S, ref) < 1e-6


def test_interval_jacobians_match_central_differences(case):
    problem, U, dt = case
    lin = problem.linearize(U, dt)
    N, n, m = problem.N, problem.n, problem.m
    assert lin.X.shape == (N + 1, n) and lin.A.shape == (N, n, n)
    assert lin.B.shape == (N, n, m) and lin.c.shape == (N, n)
    np.testing.assert_allclose(lin.X, problem.rollout(U, dt), rtol=0, atol=1e-12)
    dyn = problem.workspace().dynamics
    substeps = problem.substeps(dt)

    def step(x, u, tau):
        return rollout(dyn, x, u[None, :], tau, substeps)[1]

    for k in (0, N - 1):
        x, u = lin.X[k], U[k]
        A = np.column_stack(
            [(step(x + e, u, dt) - step(x - e, u, dt)) / 2e-6 for e in 1e-6 * np.eye(n)]
        )
        B = np.column_stack(
            [(step(x, u + e, dt) - step(x, u - e, dt)) / (2 * H_U) for e in H_U * np.eye(m)]
        )
        c = (step(x, u, dt + H_DT) - step(x, u, dt - H_DT)) / (2 * H_DT)
        np.testing.assert_allclose(lin.A[k], A, rtol=1e-6, atol=1e-6 * np.abs(A).max())
        np.testing.assert_allclose(lin.B[k], B, rtol=1e-6, atol=1e-6 * np.abs(B).max())
        np.testing.assert_allclose(lin.c[k], c, rtol=1e-6, atol=1e-6 * np.abs(c).max())


def test_S_is_the_product_of_interval_jacobians(case):
    # S_uk = A_{N-1} ... A_{k+1} B_k, S_dt = sum_k A_{N-1} ... A_{k+1} c_k, built forward.
    problem, U, dt = case
    lin = problem.linearize(U, dt)
    N, n, m = problem.N, problem.n, problem.m
    Su = np.zeros((n, 0))
    s_dt = np.zeros(n)
    for k in range(N):
        Su = np.hstack((lin.A[k] @ Su, lin.B[k]))
        s_dt = lin.A[k] @ s_dt + lin.c[k]
    expected = np.hstack((Su, s_dt[:, None]))
    S = lin.final_state_jacobian()
    np.testing.assert_allclose(S, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def objective(problem, Q, U, dt):
    r = problem.final_state(U, dt) - problem.xf
    return problem.N * dt + r @ Q @ r


def test_costate_gradient_equals_S_transpose(case):
    problem, U, dt = case
    rng = np.random.default_rng(7)
    Q = np.diag(rng.uniform(1.0, 100.0, problem.n))
    lin = problem.linearize(U, dt)
    r = lin.final_state - problem.xf
    gu, gdt = costate_gradient(lin.A, lin.B, lin.c, 2 * Q @ r)
    gdt += problem.N
    grad = np.concatenate((gu.ravel(), [gdt]))
    expected = 2 * lin.final_state_jacobian().T @ Q @ r
    expected[-1] += problem.N
    np.testing.assert_allclose(grad, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def make_case_chain(robot):
    rng = np.random.default_rng(3)
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(robot.nq), np.full(robot.nq, 0.5), N=6)
    U = rng.uniform(-0.5, 0.5, (6, robot.nq)) * robot.torque_upper
    return problem, U, 0.023


def test_costate_gradient_matches_central_differences_of_J(random_chain):
    problem, U, dt = make_case_chain(random_chain)
    Q = np.diag(np.linspace(1.0, 10.0, problem.n))
    lin = problem.linearize(U, dt)
    r = lin.final_state - problem.xf
    gu, gdt = costate_gradient(lin.A, lin.B, lin.c, 2 * Q @ r)
    ref_u = np.empty_like(U)
    for k in range(problem.N):
        for j in range(problem.m):
            Up, Um = U.copy(), U.copy()
            Up[k, j] += H_U
            Um[k, j] -= H_U
            ref_u[k, j] = (objective(problem, Q, Up, dt) - objective(problem, Q, Um, dt)) / (2 * H_U)
    ref_dt = (objective(problem, Q, U, dt + H_DT) - objective(problem, Q, U, dt - H_DT)) / (2 * H_DT)
    np.testing.assert_allclose(gu, ref_u, rtol=1e-6, atol=1e-6 * np.abs(ref_u).max())
    assert gdt + problem.N == pytest.approx(ref_dt, rel=1e-6)


@pytest.mark.parametrize("method, tol", [("perturbation", 1e-5), ("perturbation-central", 1e-7)])
def test_perturbation_jacobians_agree_with_analytic(case, method, tol):
    problem, U, dt = case
    xN, S = problem.final_state_jacobian(U, dt)
    xN_p, S_p = problem.final_state_jacobian(U, dt, method=method)
    np.testing.assert_allclose(xN_p, xN, rtol=0, atol=1e-12)
    assert np.abs(S_p - S).max() / np.abs(S).max() < tol
    # forward differences lose more on small columns: allow a factor of 3 there
    assert column_relative_error(S_p, S) < 3 * tol


def test_method_argument_and_problem_setting_select_perturbation(mk2):
    problem = tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.deg2rad([90, -90, 90, 0, 0]), N=4)
    U = np.random.default_rng(4).uniform(-1, 1, (4, 5)) * mk2.torque_upper
    dt = 0.02
    _, S_analytic = problem.final_state_jacobian(U, dt)
    for method in ("perturbation", "perturbation-central"):
        _, S_call = problem.final_state_jacobian(U, dt, method=method)
        by_problem = tocopt.TimeOptimalProblem(
            mk2, np.zeros(5), np.deg2rad([90, -90, 90, 0, 0]), N=4, jacobians=method
        )
        _, S_setting = by_problem.final_state_jacobian(U, dt)
        np.testing.assert_array_equal(S_setting, S_call)
        # the numerical method was really used: it differs from the analytic one in the
        # last digits
        assert not np.array_equal(S_call, S_analytic)
        # and the call's method= overrides the problem's setting
        _, S_back = by_problem.final_state_jacobian(U, dt, method="analytic")
        np.testing.assert_array_equal(S_back, S_analytic)
        lin = by_problem.linearize(U, dt)
        np.testing.assert_array_equal(lin.final_state_jacobian(), S_call)
