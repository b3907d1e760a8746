"""The Newton step on the Lagrangian (tocopt.solver.steps.newton).

- the Hessian of lambda^T x_N (forward differences of the exact S) against second
  differences of the rollout alone, which never touch S;
- the multipliers against the stationarity they are defined by;
- the step against the KKT system of the same equality-constrained QP solved by numpy,
  and with a bound that binds against scipy's SLSQP;
- when the step is due (a pure function of the Gauss-Newton alphas).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import tocopt
from tocopt.solver.steps.newton import (free_variables, lagrangian_hessian, least_norm_correction,
                                   newton_correction_residual, newton_cut, newton_due, newton_reach_now, newton_step,
                                   released_variables, terminal_multipliers)

from fixtures import TWO_LINK_URDF, second_differences


@pytest.fixture(scope="module")
def problem():
    robot = tocopt.Robot.from_urdf(TWO_LINK_URDF, friction=0.2)
    return tocopt.TimeOptimalProblem(robot, [0.0, 0.0], [1.2, -0.6], N=4)


def _point(problem, seed=0):
    rng = np.random.default_rng(seed)
    U = rng.uniform(0.3, 0.7, (problem.N, problem.m)) * problem.u_upper
    # dt clear of the substep rule's steps (problem.substeps changes at multiples of its
    # largest substep): the maps are smooth in dt only between them
    return np.concatenate((U.ravel(), [0.047]))


def _final_state(problem, p):
    return problem.rollout(p[:-1].reshape(problem.N, problem.m), p[-1])[-1]


def _jacobian(problem, p):
    return problem.final_state_jacobian(p[:-1].reshape(problem.N, problem.m), p[-1])[1]


def test_lagrangian_hessian_against_second_differences_of_the_rollout(problem):
    p = _point(problem)
    lam = np.array([0.3, -0.2, 0.05, 0.1])
    free = np.array([0, 3, 5, 6, p.size - 1])  # controls of three intervals and dt
    widths = np.full(p.size, 1.0)
    S = _jacobian(problem, p)
    H = lagrangian_hessian(lambda q: _jacobian(problem, q), p, S, lam, free, widths)

    def phi(q):
        return float(lam @ _final_state(problem, q))

    H_fd = second_differences(phi, p, free, [1e-5 if i == p.size - 1 else 1e-3 for i in free])
    scale = np.abs(H_fd).max()
    assert scale > 1e-3  # a curvature worth checking
    assert np.abs(H - H_fd).max() < 1e-4 * scale
    assert np.array_equal(H, H.T)


def test_multipliers_make_the_lagrangian_stationary_on_the_free_set(problem):
    p = _point(problem, 1)
    S = _jacobian(problem, p)
    free = np.arange(p.size)  # 9 variables, 4 states: an overdetermined system
    lam = terminal_multipliers(S, problem.N, free)
    g = np.zeros(p.size)
    g[-1] = problem.N
    resid = g + S.T @ lam
    # least squares: the residual is orthogonal to the range of S^T
    assert np.abs(S @ resid).max() < 1e-9 * problem.N * np.abs(S).max()
    # without dt in the free set the objective does not move: lambda = 0
    assert np.array_equal(terminal_multipliers(S, problem.N, free[:-1]), np.zeros(4))


def _random_equality_qp(seed, nv=9, n=3):
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(n, nv))
    r = 0.1 * rng.normal(size=n)
    A = rng.normal(size=(nv, nv))
    H = A @ A.T / nv + 0.1 * np.eye(nv)
    return S, r, H


def test_step_is_the_kkt_solution_when_no_bound_binds():
    S, r, H = _random_equality_qp(0)
    nv, n, N = S.shape[1], S.shape[0], 5
    free = np.arange(nv)
    step = newton_step(S, r, N, H, free, np.full(nv, -1e3), np.full(nv, 1e3), floor=1e-12,
                       tol=1e-15)
    g = np.zeros(nv)
    g[-1] = N
    K = np.block([[H, S.T], [S, np.zeros((n, n))]])
    x = np.linalg.solve(K, np.concatenate((-g, -r)))[:nv]
    assert step.solved
    assert np.allclose(step.d, x, atol=1e-8 * max(1.0, np.abs(x).max()))


def test_step_with_a_binding_bound_and_fixed_variables_against_slsqp():
    S, r, H = _random_equality_qp(1)
    nv, N = S.shape[1], 5
    free = np.array([0, 1, 2, 4, 5, 6, 8])  # variables 3 and 7 stay
    lo, hi = np.full(nv, -0.05), np.full(nv, 0.05)
    step = newton_step(S, r, N, H[np.ix_(free, free)], free, lo, hi, floor=1e-12, tol=1e-15)
    assert step.solved and np.all(step.d[[3, 7]] == 0.0)

    def f(x):
        return N * x[-1] + 0.5 * x @ H[np.ix_(free, free)] @ x

    ref = minimize(f, np.zeros(free.size), method="SLSQP", bounds=[(-0.05, 0.05)] * free.size,
                   constraints=[{"type": "eq", "fun": lambda x: r + S[:, free] @ x}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    assert np.any(np.abs(np.abs(ref.x) - 0.05) < 1e-9)  # a bound binds
    assert np.allclose(step.d[free], ref.x, atol=1e-6)


@pytest.mark.parametrize("size", [3e-3, 1e-2])
def test_the_second_order_correction_lands_where_the_whole_step_missed(problem, size):
    """A whole Newton step meets the linearised goal but its rollout misses it by x_N's
    second-order term; the same QP with the goal shifted by that miss
    (newton_correction_residual) gives a step whose rollout (problem.rollout, not the
    linearisation) lands at least ten times closer, with nearly the same change of dt."""
    p = _point(problem)
    S = _jacobian(problem, p)
    xN = _final_state(problem, p)
    lo = np.concatenate((np.tile(problem.u_lower, problem.N), [0.02])) - p
    hi = np.concatenate((np.tile(problem.u_upper, problem.N), [0.08])) - p
    free = np.arange(p.size)
    H = np.eye(p.size)
    goal = xN + size * np.array([1.0, -1.0, 2.0, 1.0])  # a goal the step must move to
    step = newton_step(S, xN - goal, problem.N, H, free, lo, hi, floor=1e-12, tol=1e-15)
    assert step.solved
    miss = _final_state(problem, p + step.d) - goal
    assert np.abs(miss).max() > 1e-7  # the second-order term is there to correct
    soc = newton_step(S, newton_correction_residual(miss, S, step.d), problem.N, H, free,
                      lo, hi, floor=1e-12, tol=1e-15)
    assert soc.solved
    landed = _final_state(problem, p + soc.d) - goal
    assert np.abs(landed).max() <= 0.1 * np.abs(miss).max()
    assert soc.d[-1] == pytest.approx(step.d[-1], rel=0.05, abs=1e-6)


def test_eigenvalues_below_the_floor_are_raised():
    S, r, H = _random_equality_qp(2)
    nv = S.shape[1]
    w, V = np.linalg.eigh(H)
    H_ind = (V * np.where(np.arange(nv) < 2, -1.0, w)) @ V.T  # two negative curvatures
    a = newton_step(S, r, 5, H_ind, np.arange(nv), np.full(nv, -1e3), np.full(nv, 1e3),
                    floor=0.5, tol=1e-15)
    b = newton_step(S, r, 5, (V * np.where(np.arange(nv) < 2, 0.5, np.maximum(w, 0.5))) @ V.T,
                    np.arange(nv), np.full(nv, -1e3), np.full(nv, 1e3), floor=0.0, tol=1e-15)
    assert a.solved and np.allclose(a.d, b.d, atol=1e-8)


def test_free_variables():
    p = np.array([0.0, 0.5, 1.0, 1e-7, 0.9999])
    lo, hi = np.zeros(5), np.ones(5)
    assert free_variables(p, lo, hi, 1e-6).tolist() == [1, 4]


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("side", ["lower", "upper"])
def test_released_variables_are_those_the_full_qp_moves_off_their_bound(seed, side):
    # min g^T d + d^T H d / 2, S d = -r, with one variable j bounded on one side: its
    # optimum with d_j held at the bound (numpy's KKT solve) gives the multipliers, and
    # the Lagrangian's gradient there releases j exactly where the whole QP, solved by
    # SLSQP, moves d_j off the bound
    rng = np.random.default_rng(seed)
    nv, n, j = 6, 2, 2
    S, r = rng.normal(size=(n, nv)), 0.1 * rng.normal(size=n)
    A = rng.normal(size=(nv, nv))
    H, g = A @ A.T / nv + 0.1 * np.eye(nv), rng.normal(size=nv)
    lo, hi = np.full(nv, -1e3), np.full(nv, 1e3)
    (lo if side == "lower" else hi)[j] = 0.0
    F = np.delete(np.arange(nv), j)
    K = np.block([[H[np.ix_(F, F)], S[:, F].T], [S[:, F], np.zeros((n, n))]])
    sol = np.linalg.solve(K, np.concatenate((-g[F], -r)))
    d = np.zeros(nv)
    d[F], lam = sol[:F.size], sol[F.size:]
    gradient = g + H @ d + S.T @ lam
    assert np.abs(gradient[F]).max() < 1e-9  # stationary on the free set
    released = released_variables(d, lo, hi, F, gradient, 1e-9)

    ref = minimize(lambda x: g @ x + 0.5 * x @ H @ x, d, jac=lambda x: g + H @ x,
                   method="SLSQP", bounds=list(zip(lo, hi)),
                   constraints=[{"type": "eq", "fun": lambda x: r + S @ x,
                                 "jac": lambda x: S}],
                   options={"ftol": 1e-14, "maxiter": 500})
    assert ref.success
    moved = abs(ref.x[j]) > 1e-6
    assert released.tolist() == ([j] if moved else [])


def test_released_variables_keep_the_bound_of_the_right_sign():
    p = np.array([0.0, 1.0, 0.0, 1.0, 0.5])
    lo, hi = np.zeros(5), np.ones(5)
    gradient = np.array([-1.0, 1.0, 1.0, -1.0, 5.0])  # wrong, wrong, right, right, free
    assert released_variables(p, lo, hi, np.array([4]), gradient, 1e-3).tolist() == [0, 1]
    # below the threshold a wrong sign is rounding
    assert released_variables(p, lo, hi, np.array([4]), 1e-4 * gradient, 1e-3).size == 0


@pytest.mark.parametrize("alphas, since, wait, due", [
    ([0.05, 0.02, 0.01], 3, 3, True),
    ([0.05, 0.5, 0.01], 3, 3, False),   # one step was not cut
    ([0.02, 0.01], 3, 3, False),        # not enough Gauss-Newton iterations
    ([0.05, 0.02, 0.01], 2, 3, False),  # too soon after the last try
    ([0.9, 0.05, 0.02, 0.01], 6, 3, True),
    ([0.05, 0.02, 0.01], 3, 0, False),  # off
])
def test_newton_due(alphas, since, wait, due):
    near, reach = np.array([1e-3, -2e-3]), np.full(2, 1e-2)
    assert newton_due(alphas, since, wait, 0.1, near, reach) is due
    # far from the goal: never
    assert newton_due(alphas, since, wait, 0.1, np.array([1e-3, 0.05]), reach) is False


def test_with_perturbation_jacobians_the_hessian_is_differenced_against_the_analytic_s(
        monkeypatch, problem):
    """The Hessian's forward differences use the analytic S at both ends: with
    ``jacobians="perturbation"`` the iterate's own S (forward differences of rollouts)
    is not the base they are taken from."""
    from tocopt.solver import loop as solver_module

    pert = problem.replace(jacobians="perturbation", state_limits=False)
    solver = solver_module.SolverRun(pert, tocopt.SolverSettings())
    point = _point(problem)
    current = solver.obj.linearize(point)
    seen = {}
    real = solver_module.lagrangian_hessian

    def spy(jacobian, p, S, *args, **kwargs):
        seen["S"] = S.copy()
        return real(jacobian, p, S, *args, **kwargs)

    monkeypatch.setattr(solver_module, "lagrangian_hessian", spy)
    solver._newton_iteration(current)
    S_analytic = _jacobian(problem, point)
    S_perturbation = current.lin.final_state_jacobian()
    scale = np.abs(S_analytic).max()
    assert np.abs(S_perturbation - S_analytic).max() > 1e-8 * scale  # they differ
    assert np.allclose(seen["S"], S_analytic, rtol=0, atol=1e-12 * scale)


def test_the_cut_sees_the_alternating_alphas_of_an_expanding_line_search():
    """The Gauss-Newton line search starts at twice the last alpha, so where the model
    fails its accepted alphas alternate between c and 2c: the default cut (0.3) counts
    both as cut, 0.1 does not; on a problem with path constraints the cut is 0.1."""
    gn = tocopt.GaussNewtonSettings()
    reach = np.full(4, 1e-2)
    near = np.full(4, 5e-5)
    alternating = [0.1, 0.2, 0.056, 0.111]
    assert newton_due(alternating, 2, 2, newton_cut(gn, constrained=False), near, reach)
    assert not newton_due(alternating, 2, 2, 0.1, near, reach)
    assert newton_cut(gn, constrained=True) == 0.1
    assert newton_cut(gn, constrained=False) == gn.newton_cut == 0.3
    # far from the goal it still waits
    assert not newton_due(alternating, 2, 2, 0.3, np.full(4, 0.5), reach)


def test_the_reach_is_lifted_once_a_start_has_run_far_after_iterations():
    reach = np.full(4, 1e-2)
    assert np.array_equal(newton_reach_now(reach, 99, 100), reach)
    assert np.all(np.isinf(newton_reach_now(reach, 100, 100)))
    assert np.array_equal(newton_reach_now(reach, 10_000, None), reach)
    # and newton_due then takes a residual far outside the reach
    far = np.array([0.5, -0.2, 1e-3, 0.0])
    assert not newton_due([0.05, 0.02], 2, 2, 0.3, far, newton_reach_now(reach, 99, 100))
    assert newton_due([0.05, 0.02], 2, 2, 0.3, far, newton_reach_now(reach, 100, 100))


# ---------------------------------------------------------------- least_norm_correction
def _least_norm_closed_form(S, r, unit, free):
    """min |d / unit| s.t. S_F d_F = -r, by the normal equations of the scaled system
    (d_F = D^2 S_F^T y, S_F D^2 S_F^T y = -r, D = diag(unit_F)): not lstsq."""
    D2 = unit[free] ** 2
    SF = S[:, free]
    y = np.linalg.solve((SF * D2) @ SF.T, -r)
    d = np.zeros(S.shape[1])
    d[free] = D2 * (SF.T @ y)
    return d


def test_least_norm_correction_meets_the_linearised_goal_with_the_least_scaled_step():
    rng = np.random.default_rng(5)
    n, nv = 4, 11
    S = rng.normal(size=(n, nv))
    r = 0.1 * rng.normal(size=n)
    p = np.zeros(nv)
    lo, hi = np.full(nv, -10.0), np.full(nv, 10.0)
    unit = rng.uniform(0.5, 20.0, nv)
    free = np.ones(nv, bool)
    d = least_norm_correction(S, r, p, lo, hi, unit, free)
    np.testing.assert_allclose(S @ d, -r, atol=1e-12)
    np.testing.assert_allclose(d, _least_norm_closed_form(S, r, unit, free), rtol=1e-9,
                               atol=1e-14)
    # the units decide who moves: a variable with a tenth of the unit moves ~100x less
    # (d_i = unit_i^2 (S^T y)_i)
    y = np.linalg.lstsq((S * unit**2).T, d, rcond=None)[0]
    np.testing.assert_allclose(d, unit**2 * (S.T @ y), rtol=1e-8, atol=1e-14)


def test_least_norm_correction_freezes_a_variable_it_would_push_past_its_bound():
    rng = np.random.default_rng(6)
    n, nv = 3, 9
    S = rng.normal(size=(n, nv))
    r = rng.normal(size=n)
    p = np.zeros(nv)
    unit = np.ones(nv)
    free = np.ones(nv, bool)
    unbounded = least_norm_correction(S, r, p, np.full(nv, -1e9), np.full(nv, 1e9), unit, free)
    k = int(np.argmax(np.abs(unbounded)))
    lo, hi = np.full(nv, -1e9), np.full(nv, 1e9)
    # a bound just inside the unbounded step's reach for variable k
    if unbounded[k] > 0:
        hi[k] = 0.5 * unbounded[k]
    else:
        lo[k] = 0.5 * unbounded[k]
    d = least_norm_correction(S, r, p, lo, hi, unit, free)
    assert d[k] == 0.0
    rest = free.copy()
    rest[k] = False
    np.testing.assert_allclose(d, _least_norm_closed_form(S, r, unit, rest), rtol=1e-9,
                               atol=1e-14)
    np.testing.assert_allclose(S @ d, -r, atol=1e-12)
    # the variables already held (free False) never move
    held = free.copy()
    held[:2] = False
    d2 = least_norm_correction(S, r, p, lo, hi, unit, held)
    assert np.all(d2[:2] == 0.0)
    # one pass only: the step is returned as solved, the caller clips
    d1 = least_norm_correction(S, r, p, lo, hi, unit, free, passes=1)
    np.testing.assert_allclose(d1, unbounded, rtol=1e-12)
