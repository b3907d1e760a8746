"""The methods of section 3, alone and together.

Whole solves (``SolverSettings(method=...)``):

- MK2 (N = 20, the paper's start): Gauss-Newton alone and the switching rule reach the
  same t_f (measured: 0.4574558 s both) within 1e-3.
- 2-DOF (``robots/two_link.urdf``): the switching rule reaches 0.410611 s. Gauss-Newton
  alone from the paper's start u = 0, dt = dt_min ends in *another* local optimum,
  0.460366 s (the elbow folds the other way); that it is a genuine local optimum and not a
  stall is checked by SLSQP with the hard terminal constraint started there (it stays, to
  ~1e-6). Started from a perturbed copy of the switching solution, Gauss-Newton alone
  reaches the same t_f as the switching rule within 1e-3.
- Conjugate gradients alone do not reach the optimum in any practical number of
  iterations, as the paper says ("converges prohibitively slow"). Measured with the
  switching tolerance set to 1e-14 (so that only the iteration cap stops it): after 300
  iterations t_f = 2.996 s on the 2-DOF case (optimum 0.4106 s) and 2.261 s on the
  frictionless single joint (optimum 2 sqrt(D I / U) = 0.447 s); with the paper's
  21 + 21 grid search the 2-DOF run ends at dt = dt_max (t_f = 3.0 s). The reason is
  scaling: in the raw variables [u (N m), dt (s)] the dt component of the gradient of the
  penalised J is ~1e6 times the control components (dJ/d dt = N + lambda^T dx_N/d dt
  with Q = 1e4), so the steepest-descent step is all dt, the trust region on dt
  (0.5 s, eq. 13) is hit at alpha ~1e-7, and the best step along it moves the controls
  by ~1e-5 N m. CG alone therefore stops by the switching rule (three steps
  |alpha dp| <= 1e-5) far from the optimum. What is tested of CG alone is what must hold
  regardless: J never increases, every iterate is within the bounds, and the optimum is a
  fixed point.

Unit tests of each piece: ``clip`` and ``projected_direction`` (eqs. 9-10),
``conjugate_direction`` (eq. 12, ratio of norms), ``trust_region_alpha`` (eq. 13), the
grid line search (21 log-spaced trials then 21 refined; rollouts counted; the minimum of
an exactly quadratic J along a direction), the model line search, ``GaussNewtonQP.step``
against the same QP solved by scipy's ``lsq_linear``, and ``SwitchingRule`` sequences.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem
from tocopt.solver.steps import (
    GaussNewtonQP,
    Objective,
    SwitchingRule,
    clip,
    conjugate_direction,
    line_search,
    projected_direction,
    trust_region_alpha,
)
from tocopt.solver.steps.linesearch import model_alpha
from tocopt.solver.settings import GaussNewtonSettings, LineSearchSettings, SwitchingSettings

from _reference import bvls_gauss_newton_qp, direct_min_time, gauss_newton_qp_value


# =========================================================================== whole solves
@pytest.fixture(scope="module")
def two_link():
    problem = example_problem("2dof")
    return problem, tocopt.solve(problem)


@pytest.fixture(scope="module")
def two_link_gn(two_link):
    problem, _ = two_link
    return tocopt.solve(problem, tocopt.SolverSettings(method="gn"))


@pytest.fixture(scope="module")
def two_link_cg(two_link):
    problem, _ = two_link
    settings = tocopt.SolverSettings(method="cg", max_iterations=60,
                                     switching=SwitchingSettings(tol=1e-14))
    return tocopt.solve(problem, settings)


def _perturbed(problem, solution, seed, amplitude=0.05):
    rng = np.random.default_rng(seed)
    span = np.array(problem.u_upper) - np.array(problem.u_lower)
    U = np.clip(solution.controls + amplitude * span * rng.standard_normal(solution.controls.shape),
                problem.u_lower, problem.u_upper)
    return U, solution.dt * 1.02


@pytest.mark.slow
def test_mk2_gauss_newton_alone_matches_switching():
    problem = example_problem("mk2")
    switching = tocopt.solve(problem)
    gn = tocopt.solve(problem, tocopt.SolverSettings(method="gn"))
    assert switching.status is tocopt.Status.CONVERGED, switching.message
    assert gn.status is tocopt.Status.CONVERGED, gn.message
    assert gn.t_final == pytest.approx(switching.t_final, rel=1e-3)
    assert all(r.method == "GN" for r in gn.history)
    assert {r.method for r in switching.history} == {"CG", "GN"}


@pytest.mark.slow
def test_two_link_gauss_newton_alone_is_a_local_optimum(two_link, two_link_gn):
    problem, switching = two_link
    gn = two_link_gn
    assert gn.status is tocopt.Status.CONVERGED, gn.message
    assert all(r.method == "GN" for r in gn.history)
    # not shorter than the switching rule's optimum ...
    assert gn.t_final >= switching.t_final * (1 - 1e-5)
    # ... and a genuine local optimum of the hard-constrained problem: SLSQP stays there
    ref = direct_min_time(problem, gn.controls, gn.dt)
    assert ref.success and ref.constraint_violation < 1e-8
    assert ref.t_final == pytest.approx(gn.t_final, rel=1e-3)


@pytest.mark.slow
def test_two_link_gauss_newton_alone_reaches_switching_t_final_nearby(two_link):
    problem, switching = two_link
    for seed in (1, 2):
        gn = tocopt.solve(problem, tocopt.SolverSettings(method="gn"),
                          initial_guess=_perturbed(problem, switching, seed))
        assert gn.status is tocopt.Status.CONVERGED, gn.message
        assert gn.t_final == pytest.approx(switching.t_final, rel=1e-3)


@pytest.mark.slow
def test_two_link_switching_from_perturbed_start_reaches_same_t_final(two_link):
    problem, switching = two_link
    again = tocopt.solve(problem, initial_guess=_perturbed(problem, switching, 3))
    assert again.status is tocopt.Status.CONVERGED, again.message
    assert again.t_final == pytest.approx(switching.t_final, rel=1e-3)


@pytest.mark.slow
def test_cg_alone_descends_within_bounds(two_link, two_link_cg):
    problem, _ = two_link
    cg = two_link_cg
    assert cg.iterations > 0 and all(r.method == "CG" for r in cg.history)
    # J never increases within a penalty stage (the line search accepts decreases only)
    by_stage: dict[int, list[float]] = {}
    for r in cg.history:
        by_stage.setdefault(r.stage, []).append(r.J)
    for Js in by_stage.values():
        assert np.all(np.diff(Js) <= 1e-12 * np.abs(Js[:-1]))
    assert np.all(cg.controls >= problem.u_lower) and np.all(cg.controls <= problem.u_upper)
    assert problem.dt_bounds[0] <= cg.dt <= problem.dt_bounds[1]
    # the first iteration moves away from the start: J falls below the start's
    start_J = problem.N * problem.dt_bounds[0] + float(
        np.sum(1e4 * (np.array(problem.x0) - np.array(problem.xf)) ** 2))
    assert cg.history[-1].J < 0.5 * start_J


@pytest.mark.slow
def test_cg_alone_keeps_the_optimum(two_link):
    problem, switching = two_link
    cg = tocopt.solve(problem, tocopt.SolverSettings(method="cg", max_iterations=50),
                      initial_guess=switching)
    assert cg.t_final == pytest.approx(switching.t_final, rel=1e-3)
    assert cg.final_state_error.max <= 1e-4


# =========================================================================== clipping
def test_clip_is_elementwise_min_max():
    lo = np.array([-1.0, 0.0, 2.0])
    hi = np.array([1.0, 5.0, 3.0])
    p = np.array([-3.0, 2.5, 7.0])
    assert np.array_equal(clip(p, lo, hi), [-1.0, 2.5, 3.0])
    assert np.array_equal(clip(lo, lo, hi), lo)


def test_projected_direction_drops_only_outward_components_at_active_bounds():
    lo = np.array([-1.0, -1.0, -1.0, -1.0, 0.005])
    hi = np.array([1.0, 1.0, 1.0, 1.0, 0.25])
    p = np.array([-1.0, 1.0, 0.2, -1.0, 0.005])
    d = np.array([-2.0, 3.0, -4.0, 5.0, -1.0])
    out = projected_direction(p, d, lo, hi)
    # at lower going down, at upper going up, dt at dt_min going down: dropped
    assert np.array_equal(out, [0.0, 0.0, -4.0, 5.0, 0.0])
    assert np.array_equal(d, [-2.0, 3.0, -4.0, 5.0, -1.0])  # input untouched
    # p + alpha * out stays feasible for small alpha without clipping
    assert np.all(p + 1e-3 * out >= lo) and np.all(p + 1e-3 * out <= hi)


# =========================================================================== eq. 12
def test_conjugate_direction_is_eq_12_with_the_ratio_of_norms():
    d_new = np.array([3.0, 4.0, 0.0])  # |d_new| = 5
    d_old = np.array([0.0, 0.0, 2.0])  # |d_old| = 2
    out = conjugate_direction(d_new, d_old)
    assert np.allclose(out, d_new + 2.5 * d_old)  # 5 / 2, not (5 / 2)^2
    assert np.array_equal(conjugate_direction(d_new, None), d_new)
    assert np.array_equal(conjugate_direction(d_new, np.zeros(3)), d_new)


# =========================================================================== eq. 13
def test_trust_region_alpha_is_the_largest_alpha_within_eq_13():
    m = 2
    du_max = np.array([2.5, 1.0])  # u_max / 2 for u_max = (5, 2)
    d = np.array([1.0, 0.1, -5.0, 0.2, 0.5, -0.4, 0.01])  # N = 3, then d_dt
    a = trust_region_alpha(d, du_max, 0.5, m)
    # per joint: max |d| is 5 (joint 0) and 0.4 (joint 1): alpha <= 0.5, 2.5; dt: 50
    assert a == pytest.approx(0.5)
    steps = np.abs(a * d[:-1]).reshape(-1, m)
    assert np.all(steps <= du_max * (1 + 1e-12))
    assert abs(a * d[-1]) <= 0.5
    # dt binds
    d2 = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 10.0])
    assert trust_region_alpha(d2, du_max, 0.5, m) == pytest.approx(0.05)
    # a direction with no dt part, and the zero direction
    d3 = np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert trust_region_alpha(d3, du_max, 0.5, m) == pytest.approx(2.0)
    assert trust_region_alpha(np.zeros(7), du_max, 0.5, m) == np.inf


# =========================================================================== line search
@pytest.fixture(scope="module")
def integrator_problem():
    """x' = u: x_N = x_0 + dt sum_k u_k is linear in u, so J along a control-only
    direction is exactly quadratic in alpha."""
    system = tocopt.ODESystem(
        f=lambda x, u: np.array([u[0]]),
        jacobian=lambda x, u: (np.zeros((1, 1)), np.ones((1, 1))),
        state_dim=1, control_dim=1, control_lower=[-100.0], control_upper=[100.0],
    )
    return tocopt.TimeOptimalProblem.from_states(system, [0.0], [1.0], N=10, dt_bounds=(0.01, 1.0))


def _quadratic_case(problem, weight=10.0):
    obj = Objective(problem, np.array([weight]))
    U = np.zeros((problem.N, 1))
    dt = 0.1
    start = obj.linearize(obj.pack(U, dt))
    d = np.concatenate((np.linspace(1.0, 2.0, problem.N), [0.0]))
    # x_N(alpha) = alpha dt sum(d_u): J = N dt + w (alpha dt s - 1)^2, minimum at 1/(dt s)
    s = float(np.sum(d[:-1]))
    alpha_star = 1.0 / (dt * s)
    return obj, start, d, alpha_star


def test_grid_line_search_counts_42_rollouts_and_finds_the_quadratic_minimum(integrator_problem):
    obj, start, d, alpha_star = _quadratic_case(integrator_problem)
    alpha_max = trust_region_alpha(d, np.array([50.0]), 0.5, 1)
    assert alpha_max > alpha_star  # the minimum is inside the searched range
    before = obj.rollouts
    res = line_search(obj, start, d, alpha_max, LineSearchSettings(kind="grid"))
    assert res.trials == 42
    assert obj.rollouts - before == 42
    assert res.improved
    # the refined grid spacing is (1e-4)^(2/20 / 20) ~ 4.7 %: alpha within one spacing
    assert res.alpha == pytest.approx(alpha_star, rel=0.05)
    J_star = obj.evaluate(clip(start.p + alpha_star * d, obj.lower, obj.upper)).J
    assert J_star <= res.point.J <= J_star + 0.01 * (start.J - J_star)
    # the trials span alpha_max down to 1e-4 alpha_max: a grid of 21 only (no refine)
    res21 = line_search(obj, start, d, alpha_max, LineSearchSettings(kind="grid", refine=0))
    assert res21.trials == 21
    grid = alpha_max * (1e-4) ** (np.arange(21) / 20)
    assert np.any(np.isclose(res21.alpha, grid, rtol=1e-12))


def test_grid_line_search_respects_bounds_and_rejects_ascent(integrator_problem):
    obj, start, d, _ = _quadratic_case(integrator_problem)
    # an ascent direction: no trial lowers J, the start is kept
    res = line_search(obj, start, -d, 1.0, LineSearchSettings(kind="grid"))
    assert not res.improved and res.alpha == 0.0 and res.point is start
    # far beyond the bounds: every trial is clipped into them
    res = line_search(obj, start, d, 1e6, LineSearchSettings(kind="grid"))
    assert np.all(res.point.p >= obj.lower) and np.all(res.point.p <= obj.upper)


def test_model_line_search_hits_the_quadratic_minimum_first(integrator_problem):
    obj, start, d, alpha_star = _quadratic_case(integrator_problem)
    assert model_alpha(obj, start, d) == pytest.approx(alpha_star, rel=1e-10)
    res = line_search(obj, start, d, 1e3, LineSearchSettings(kind="model"))
    assert res.trials == 1 and res.alpha == pytest.approx(alpha_star, rel=1e-10)


# =========================================================================== Gauss-Newton
@pytest.mark.parametrize("qp_solver", ["interior-point", "proxsuite"])
@pytest.mark.parametrize("eps", [1e-3, 1e-6])
def test_gauss_newton_step_matches_scipy(two_link, eps, qp_solver):
    problem, switching = two_link
    # a realistic QP: the 2-DOF Jacobian at a perturbed optimum, the solver's box
    U, dt = _perturbed(problem, switching, 5)
    lin = problem.linearize(U, dt)
    S = lin.final_state_jacobian()
    r = lin.final_state - np.array(problem.xf)
    w = np.full(problem.n, 1e4)
    obj = Objective(problem, w)
    p = obj.pack(U, dt)
    tr = np.concatenate((np.tile(0.5 * problem.u_upper, problem.N), [0.5]))
    lower = np.maximum(obj.lower - p, -tr)
    upper = np.minimum(obj.upper - p, tr)
    qp = GaussNewtonQP(problem.num_variables, problem.n,
                       GaussNewtonSettings(eps=eps, qp_solver=qp_solver))
    dp = qp.step(S, r, w, problem.N, lower, upper)
    ref = bvls_gauss_newton_qp(S, r, w, problem.N, eps, lower, upper)
    assert np.all(dp >= lower) and np.all(dp <= upper)
    f_qp = gauss_newton_qp_value(dp, S, r, w, problem.N, eps)
    f_ref = gauss_newton_qp_value(ref, S, r, w, problem.N, eps)
    # the accuracy the solver needs: a small fraction of J (its smallest decision
    # threshold is 1e-8 |J|), here |r|_Q^2 ~ 1e3 at the perturbed point
    J = max(1.0, float(r @ (w * r)))
    assert f_qp == pytest.approx(f_ref, abs=1e-8 * J)
    # strong convexity: f(dp) - f* >= eps |dp - dp*|^2, so the step is as close to the
    # minimiser as its value allows
    excess = max(f_qp - f_ref, 0.0) + 1e-12 * J
    assert np.linalg.norm(dp - ref) <= 1.01 * np.sqrt(excess / eps)
    # warm-started second call on a different QP
    dp2 = qp.step(S, 0.5 * r, w, problem.N, lower, upper)
    ref2 = bvls_gauss_newton_qp(S, 0.5 * r, w, problem.N, eps, lower, upper)
    assert gauss_newton_qp_value(dp2, S, 0.5 * r, w, problem.N, eps) == pytest.approx(
        gauss_newton_qp_value(ref2, S, 0.5 * r, w, problem.N, eps), abs=1e-8 * J)


# =========================================================================== switching
def _run(rule, steps):
    modes = []
    for s in steps:
        if rule.terminated:
            break
        modes.append(rule.current)
        rule.report(s)
    return "".join("C" if m == "CG" else "G" for m in modes)


def test_switching_rule_paper_sequence():
    tol = 1e-5
    rule = SwitchingRule("switching", 3, tol)
    big, small = 1.0, 1e-7
    # 3 CG (any size), GN until small, 3 CG: one not small -> back to GN
    seq = _run(rule, [big, big, big, big, big, small, small, big, small, big, small, small, small, small])
    assert seq == "CCCGGGCCCGGCCC"
    assert rule.terminated


def test_switching_rule_terminates_after_three_small_cg_steps():
    rule = SwitchingRule("switching", 3, 1e-5)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-6, 1e-6, 1e-6, 1e-6]) == "CCCGCCC"
    assert rule.terminated
    # GN stops on |step| < tol strictly; CG counts |step| <= tol as small
    rule = SwitchingRule("switching", 3, 1e-5)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-5, 1e-5]) == "CCCGG"
    assert not rule.terminated and rule.current == "GN"


def test_switching_rule_single_methods_and_warm_restart():
    gn = SwitchingRule("gn", 3, 1e-5)
    assert _run(gn, [1.0, 1.0, 1e-6, 1.0]) == "GGG" and gn.terminated
    cg = SwitchingRule("cg", 3, 1e-5)
    assert _run(cg, [1e-6, 1e-6, 1.0, 1e-6, 1e-6, 1e-6, 1.0]) == "CCCCCC" and cg.terminated
    warm = SwitchingRule("switching", 3, 1e-5, start_with_cg=False)
    assert _run(warm, [1e-6, 1e-6, 1e-6, 1e-6]) == "GCCC" and warm.terminated


def test_switching_rule_a_cg_iteration_without_a_step_ends_its_run():
    """skip_repeats: a CG iteration that took no step (its line search found no decrease)
    ends its run of CG iterations, which would repeat it from the same point; a small
    but nonzero step does not."""
    rule = SwitchingRule("switching", 3, 1e-5, skip_repeats=True)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-6, 0.0]) == "CCCGC" and rule.terminated
    # a nonzero small step first, then none: the check ends there, all small
    rule = SwitchingRule("switching", 3, 1e-5, skip_repeats=True)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-6, 1e-7, 0.0]) == "CCCGCC" and rule.terminated
    # a large step in the check, then none: back to Gauss-Newton, not terminated
    rule = SwitchingRule("switching", 3, 1e-5, skip_repeats=True)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-6, 1.0, 0.0]) == "CCCGCC"
    assert not rule.terminated and rule.current == "GN"
    # the initial CG iterations: one without a step hands over to Gauss-Newton
    rule = SwitchingRule("switching", 3, 1e-5, skip_repeats=True)
    assert _run(rule, [0.0, 1.0]) == "CG" and rule.current == "GN"
    cg = SwitchingRule("cg", 3, 1e-5, skip_repeats=True)
    assert _run(cg, [1.0, 0.0, 1.0]) == "CC" and cg.terminated
    # without skip_repeats (the paper preset) every iteration is counted
    rule = SwitchingRule("switching", 3, 1e-5)
    assert _run(rule, [1.0, 1.0, 1.0, 1e-6, 0.0, 0.0, 0.0]) == "CCCGCCC" and rule.terminated


def test_the_cg_iterations_skipped_after_a_failed_one_would_repeat_it():
    """What skip_repeats relies on: from the point where a CG line search found no
    decrease, eq. 12 gives twice the steepest-descent direction, and the model line
    search from it tries the same points (so it fails the same way)."""
    problem = example_problem("2dof")
    obj = Objective(problem, np.full(problem.n, 1e4))
    U, dt = tocopt.solver.entry.initial_guess(problem)
    e = obj.linearize(obj.pack(U, dt))
    lo, hi = obj.lower, obj.upper
    # as the solver's CG iteration makes them, at the same point each time
    d1 = projected_direction(e.p, -e.gradient, lo, hi)
    d2 = conjugate_direction(d1, projected_direction(e.p, d1, lo, hi))
    d3 = conjugate_direction(d1, projected_direction(e.p, d2, lo, hi))
    assert np.any(d1) and np.allclose(d2, 2 * d1) and np.allclose(d3, 2 * d1)
    du_max, ddt_max, m = np.full(problem.m, 1.0), 0.01, problem.m
    for d in (d2, d3):
        assert model_alpha(obj, e, d) * d == pytest.approx(model_alpha(obj, e, d1) * d1)
        assert (trust_region_alpha(d, du_max, ddt_max, m) * d
                == pytest.approx(trust_region_alpha(d1, du_max, ddt_max, m) * d1))


@pytest.mark.slow
@pytest.mark.parametrize("example", ["2dof", "mk2"])
def test_gauss_newton_backtracking_start_does_not_change_the_answer(example):
    """Starting the Gauss-Newton backtracking at 2x the last accepted alpha (the default)
    or at 1 reaches the same discrete optimum."""
    problem = example_problem(example)
    base = tocopt.SolverSettings()
    from_one = base.replace(gn_line_search=LineSearchSettings(kind="backtracking"))
    a, b = tocopt.solve(problem), tocopt.solve(problem, from_one)
    assert a.status == b.status == tocopt.Status.CONVERGED
    assert a.t_final == pytest.approx(b.t_final, rel=1e-6)


