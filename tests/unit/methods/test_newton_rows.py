"""The Newton step with path-constraint rows (tocopt.solver.steps.newton, tocopt.problem.constraints).

- the chained substep sensitivities at the end of the motion against the problem's own
  final-state Jacobian;
- the Hessian of ``lambda^T x_N + mu^T g`` (forward differences of the exact S and G)
  against second differences of the rollout and the constraint values alone, and the
  same differences re-weighted by other multipliers;
- the multipliers against a case with known exact ones, and with a row whose
  multiplier would be negative;
- the step with rows against scipy's SLSQP on the same QP.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import tocopt
from tocopt.problem.constraints import ConstraintSet
from tocopt.model.integration import rollout
from tocopt.solver.steps.newton import (lagrange_multipliers, lagrangian_hessian, newton_step,
                                   reweighted_hessian, terminal_multipliers)

from fixtures import second_differences

UR5_Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
UR5_QF = UR5_Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def ur5_problem():
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    return tocopt.TimeOptimalProblem(robot, UR5_Q0, UR5_QF, N=3)


def _point(problem, seed=4, dt=0.031):
    rng = np.random.default_rng(seed)
    U = rng.uniform(-0.6, 0.6, (problem.N, problem.m)) * problem.u_upper
    return U, dt


def test_chained_sensitivities_end_at_the_final_state_jacobian(ur5_problem):
    problem = ur5_problem
    cs = ConstraintSet(problem.constraints())
    U, dt = _point(problem)
    S = problem.substeps(dt)
    G, P = cs.sample_jacobians(problem, U, dt, S, np.array([2, 3 * S]), np.array([0, 7]),
                               final=True)
    S_ref = problem.final_state_jacobian(U, dt)[1]
    assert np.allclose(P, S_ref, rtol=1e-9, atol=1e-9 * np.abs(S_ref).max())
    # and without `final` the same rows, no final Jacobian
    G2, P2 = cs.sample_jacobians(problem, U, dt, S, np.array([2, 3 * S]), np.array([0, 7]))
    assert P2 is None and np.allclose(G, G2, rtol=1e-12, atol=1e-12)


def test_reused_substeps_give_the_whole_chain(ur5_problem):
    """sample_jacobians around one point (``reuse``): at a point whose controls differ
    from interval k on, the reused first k S substeps give the same G and dx_N/dp as the
    whole horizon linearised and chained again."""
    problem = ur5_problem
    cs = ConstraintSet(problem.constraints())
    U, dt = _point(problem)
    S = problem.substeps(dt)
    samples, which = np.array([1, S, S + 2, 2 * S + 1, 3 * S]), np.array([7, 0, 9, 2, 11])
    reuse: dict = {}
    G0, P0 = cs.sample_jacobians(problem, U, dt, S, samples, which, final=True, reuse=reuse)
    assert reuse and reuse["P"].shape == (problem.N + 1, problem.n, U.size + 1)
    for k, dt_q in ((0, dt), (1, dt), (2, dt), (1, dt * (1 + 1e-6))):
        Uq = U.copy()
        Uq[k, 2] += 1e-2
        G, P = cs.sample_jacobians(problem, Uq, dt_q, S, samples, which, final=True)
        Gr, Pr = cs.sample_jacobians(problem, Uq, dt_q, S, samples, which, final=True,
                                     reuse=reuse)
        assert np.max(np.abs(Gr - G)) <= 1e-12 * np.abs(G).max()
        assert np.max(np.abs(Pr - P)) <= 1e-12 * np.abs(P).max()
        assert not np.allclose(P, P0)  # the point did move
    # the point itself: everything reused
    Gs, Ps = cs.sample_jacobians(problem, U.copy(), dt, S, samples, which, final=True,
                                 reuse=reuse)
    assert np.array_equal(Gs, G0) and np.array_equal(Ps, P0)


def test_rows_hessian_against_second_differences_of_the_values(ur5_problem):
    """H of lambda^T x_N + mu^T g at fixed samples: the solver's forward differences of
    the analytic Jacobians against central second differences of x_N and g themselves."""
    problem = ur5_problem
    cs = ConstraintSet(problem.constraints())
    U, dt = _point(problem)
    S = problem.substeps(dt)
    N, m = U.shape
    p = np.concatenate((U.ravel(), [dt]))
    # samples inside intervals and at a knot, speed rows (6..11) and range rows (0..5)
    samples = np.array([1, S + 2, 2 * S, 3 * S - 1])
    which = np.array([7, 9, 2, 11])
    rng = np.random.default_rng(8)
    lam = rng.normal(size=problem.n)
    mu = np.array([0.4, 1.3, 0.7, 0.2])
    free = np.array([0, 4, 7, 11, 15, p.size - 1])

    def jacobians(q):
        Gq, Sq = cs.sample_jacobians(problem, q[:-1].reshape(N, m), q[-1], S, samples, which,
                                     final=True)
        return Sq, Gq

    S0, G0 = jacobians(p)
    H = lagrangian_hessian(jacobians, p, S0, lam, free, problem.u_upper.max() * np.ones(p.size),
                           rel_step=1e-8, G=G0, mu=mu)

    def phi(q):
        X = rollout(problem.workspace().dynamics, np.array(problem.x0),
                    np.repeat(q[:-1].reshape(N, m), S, axis=0), q[-1] / S, 1)
        g = cs.raw_values(X[samples])[np.arange(samples.size), which]
        return float(lam @ X[-1] + mu @ g)

    H_fd = second_differences(phi, p, free, [1e-5 if i == p.size - 1 else 1e-2 for i in free])
    scale = np.abs(H_fd).max()
    assert scale > 1e-6  # a curvature worth checking
    assert np.abs(H - H_fd).max() < 1e-3 * scale
    # the rows' part matters: without mu the same comparison fails
    keep = {}
    H_no = lagrangian_hessian(jacobians, p, S0, lam, free, problem.u_upper.max() * np.ones(p.size),
                              rel_step=1e-8, G=G0, mu=np.zeros(4), keep=keep)
    assert np.abs(H_no - H_fd).max() > 1e-2 * scale
    # the kept differences re-weighted by other multipliers are the Hessian of those
    assert keep["S"].shape == (free.size, problem.n, free.size)
    assert keep["G"].shape == (free.size, 4, free.size)
    assert np.allclose(reweighted_hessian(keep["S"], lam, keep["G"], mu), H,
                       rtol=0, atol=1e-12 * np.abs(H).max())


def test_multipliers_recover_known_ones():
    """A stationarity system built around chosen lambda, mu > 0 (exact solution known)."""
    rng = np.random.default_rng(2)
    n, k, nv, N = 2, 3, 5, 7
    A = rng.normal(size=(nv, n + k))
    x_true = np.concatenate((rng.normal(size=n), rng.uniform(0.5, 2.0, k)))
    b = A @ x_true
    # an invertible T with T b = -N e_dt: then [T A] x_true = -N e_dt exactly
    target = np.zeros(nv)
    target[-1] = -N
    T = np.eye(nv) + np.outer(target - b, b) / (b @ b)
    TA = T @ A
    S, G = TA[:, :n].T, TA[:, n:].T
    lam, mu = lagrange_multipliers(S, G, N, np.arange(nv))
    assert np.allclose(np.concatenate((lam, mu)), x_true, rtol=1e-8, atol=1e-8)


def test_multipliers_hold_mu_nonnegative_and_match_the_terminal_ones_without_rows():
    rng = np.random.default_rng(3)
    S = rng.normal(size=(2, 6))
    free = np.arange(6)
    lam0 = terminal_multipliers(S, 5, free)
    # a row that can only help stationarity with a negative multiplier: its direction is
    # the residual of the terminal fit, so mu >= 0 leaves it at 0 where that sign is wrong
    g = np.zeros(6)
    g[-1] = 5
    resid = g + S.T @ lam0
    lam, mu = lagrange_multipliers(S, resid[None, :], 5, free)
    assert mu[0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(lam, lam0, atol=1e-10)
    lam2, mu2 = lagrange_multipliers(S, -resid[None, :], 5, free)  # the right sign
    assert mu2[0] > 0
    assert np.linalg.norm(g + S.T @ lam2 - resid * mu2[0]) < 1e-10 * np.linalg.norm(g)
    lam3, mu3 = lagrange_multipliers(S, np.zeros((0, 6)), 5, free)
    assert mu3.size == 0 and np.array_equal(lam3, lam0)


def test_step_with_rows_matches_slsqp():
    """min N d_dt + d^T H d / 2 s.t. S_F d = -r, G_F d <= h, box: the interior-point answer
    against SLSQP, with a row and a bound that bind at the optimum."""
    rng = np.random.default_rng(11)
    nv, n, k, N = 8, 2, 3, 6
    M = rng.normal(size=(nv, nv))
    H = M @ M.T / nv + 0.1 * np.eye(nv)
    S = rng.normal(size=(n, nv))
    r = 0.1 * rng.normal(size=n)
    G = rng.normal(size=(k, nv))
    h = np.array([0.02, 0.5, 0.3])
    lower, upper = np.full(nv, -0.3), np.full(nv, 0.3)
    free = np.arange(nv)
    step = newton_step(S, r, N, H, free, lower, upper, floor=1e-8, rows=(G, h))
    assert step.solved
    c = np.zeros(nv)
    c[-1] = N

    ref = minimize(lambda d: c @ d + 0.5 * d @ H @ d, np.zeros(nv), jac=lambda d: c + H @ d,
                   method="SLSQP", bounds=list(zip(lower, upper)),
                   constraints=[{"type": "eq", "fun": lambda d: S @ d + r, "jac": lambda d: S},
                                {"type": "ineq", "fun": lambda d: h - G @ d, "jac": lambda d: -G}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    d = step.d
    assert np.abs(S @ d + r).max() < 1e-8
    assert np.all(G @ d <= h + 1e-8)
    # something binds (else the rows would not be tested)
    assert np.any(np.abs(G @ ref.x - h) < 1e-8) or np.any(np.abs(np.abs(ref.x) - 0.3) < 1e-8)
    f = lambda d: c @ d + 0.5 * d @ H @ d  # noqa: E731
    assert f(d) == pytest.approx(f(ref.x), rel=1e-6, abs=1e-9)
    assert np.allclose(d, ref.x, atol=1e-5)
