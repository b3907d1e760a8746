"""Feedback gains: the Riccati recursion against scipy and against a closed form."""

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import tocopt
from tocopt.execution.feedback import riccati_gains
from tocopt.model.integration import rollout
from tocopt.solver.solution import FinalStateError, Solution, Status


def test_a_long_horizon_gives_the_infinite_horizon_gain_of_scipy():
    rng = np.random.default_rng(3)
    n, m, N = 4, 2, 600
    A = np.eye(n) + 0.1 * rng.standard_normal((n, n))  # unstable in general
    B = rng.standard_normal((n, m))
    Q = np.diag(rng.uniform(0.5, 2.0, n))
    R = np.diag(rng.uniform(0.5, 2.0, m))
    K, P = riccati_gains(np.broadcast_to(A, (N, n, n)), np.broadcast_to(B, (N, n, m)),
                         Q, R, np.zeros((n, n)))
    P_inf = solve_discrete_are(A, B, Q, R)
    K_inf = -np.linalg.solve(R + B.T @ P_inf @ B, B.T @ P_inf @ A)
    np.testing.assert_allclose(P[0], P_inf, rtol=1e-9)
    np.testing.assert_allclose(K[0], K_inf, rtol=1e-9, atol=1e-12)
    # the end of the horizon is not converged: K_{N-1} sees only Q_final = 0
    np.testing.assert_array_equal(K[-1], np.zeros((m, n)))


def _integrator_solution(N=8, dt=0.05):
    """x' = u on [-1, 1]: a Solution of controls u = 0.25 (not optimal; the gains do not care)."""
    system = tocopt.ODESystem(f=lambda x, u: np.array(u, dtype=float),
                              jacobian=lambda x, u: (np.zeros((1, 1)), np.eye(1)),
                              state_dim=1, control_dim=1, control_lower=[-1.0], control_upper=[1.0])
    problem = tocopt.TimeOptimalProblem.from_states(system, [0.0], [N * dt * 0.25], N=N,
                                                    dt_bounds=(0.01, 0.1))
    U = np.full((N, 1), 0.25)
    X = problem.rollout(U, dt)
    err = FinalStateError(np.zeros(1), np.zeros(1), 0.0, 0.0, 0.0)
    return Solution(problem, U, dt, X, Status.CONVERGED, "", err, 0)


def test_integrator_gains_and_perturbation_follow_the_closed_form():
    # x_{k+1} = x_k + dt u_k, Q = 0, Q_N = qf: 1/p_k = 1/qf + (N - k) dt^2 / r, so
    # K_k = -dt / (r/qf + (N - k) dt^2) and e_N = (r/qf) / (r/qf + N dt^2) e_0
    N, dt, r, qf = 8, 0.05, 0.002, 3.0
    sol = _integrator_solution(N, dt)
    K = sol.feedback_gains(Q=[0.0], R=[r], Q_final=[qf])
    assert K.shape == (N, 1, 1)
    k = np.arange(N)
    np.testing.assert_allclose(K[:, 0, 0], -dt / (r / qf + (N - k) * dt**2), rtol=1e-12)
    # the feedback loop on the problem's own interval map, from a perturbed start
    dyn = sol.problem.workspace().dynamics
    e0 = 1e-3
    x = sol.states[0] + e0
    for i in range(N):
        u = sol.controls[i] + K[i] @ (x - sol.states[i])
        x = rollout(dyn, x, u[None, :], dt, sol.problem.substeps(dt))[1]
    e_N = float(x[0] - sol.states[-1][0])
    np.testing.assert_allclose(e_N, (r / qf) / (r / qf + N * dt**2) * e0, rtol=1e-9)
    assert abs(e_N) < 0.1 * e0  # open loop keeps all of e0


def test_default_weights_and_bad_weights(mk2):
    problem = tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=4)
    U = np.zeros((4, 5)) + mk2.gravity_torque(np.zeros(5))
    from tocopt.execution.feedback import default_weights, gains_for

    Q, R, Qf = default_weights(problem)
    np.testing.assert_allclose(np.diag(Q), [1e4] * 5 + [1e2] * 5)
    np.testing.assert_allclose(np.diag(R), (0.1 * mk2.torque_upper) ** -2.0)  # symmetric bounds
    np.testing.assert_allclose(Qf, 100 * Q)
    for kw, match in (({"Q": np.ones(3)}, "Q must be"), ({"R": np.zeros(5)}, "R must be positive definite"),
                      ({"Q": -np.eye(10)}, "semi-definite"), ({"Q_final": np.triu(np.ones((10, 10)))}, "symmetric")):
        with pytest.raises(tocopt.InputError, match=match):
            gains_for(problem, U, 0.05, **kw)
