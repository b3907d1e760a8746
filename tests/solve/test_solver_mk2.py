"""The 5-DOF MK2 case of the paper's section 4, checked against independent answers.

q0 = 0, qf = (90, -90, 90, 0, 0) deg, N = 20, dt in [0.005, 0.25] s, started (the paper's
way) from u = 0, dt = dt_min, default settings. Checked:

- the re-simulated final state (scipy DOP853 from the problem's right-hand side, in this
  file, not the solver's report) is within 1e-4 rad and 1e-4 rad/s of the goal;
- every interval has at least one control at its bound (the paper's Figure 1 remark);
- t_f agrees with a different method on the same discrete problem: SLSQP with the hard
  terminal constraint x_N = x_f (``tests/_reference.py``), started from two perturbed
  copies of the tocopt solution (5 % of the torque range, 3 % on dt). Measured: SLSQP 0.4574565 s, tocopt 0.4574558 s
  (relative gap ~1.5e-6: the penalty lets tocopt stop ~1e-6 rad short of the goal);
  asserted to 1e-3.

The paper reports 0.56 s; no reading of its tables gives that (see docs/benchmarks.md,
"Against the paper"), so this test does not compare with it.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem

from _reference import direct_min_time, resimulated_final_state


@pytest.fixture(scope="module")
def problem():
    return example_problem("mk2")


@pytest.fixture(scope="module")
def solution(problem):
    return tocopt.solve(problem)


@pytest.fixture(scope="module")
def direct(problem, solution):
    """SLSQP from two perturbed starts around the tocopt solution (each ~100 SLSQP
    iterations, ~10 s)."""
    rng = np.random.default_rng(20)
    span = np.array(problem.u_upper) - np.array(problem.u_lower)
    results = []
    for _ in range(2):
        U0 = np.clip(solution.controls + 0.05 * span * rng.standard_normal(solution.controls.shape),
                     problem.u_lower, problem.u_upper)
        dt0 = solution.dt * (1.0 + 0.03 * rng.standard_normal())
        results.append(direct_min_time(problem, U0, dt0))
    return results


def test_problem_is_the_papers(problem):
    assert problem.N == 20
    assert problem.dt_bounds == (0.005, 0.25)
    assert np.allclose(np.degrees(problem.xf[:5]), [90, -90, 90, 0, 0])
    assert np.allclose(problem.x0, 0.0) and np.allclose(problem.xf[5:], 0.0)
    assert np.allclose(problem.u_upper, [15, 10, 5, 5, 5])
    assert np.allclose(problem.robot.friction, 0.5)


def test_converges_with_default_settings(solution):
    assert solution.status is tocopt.Status.CONVERGED, solution.message
    assert solution.initial_guess["dt"] == 0.005
    assert np.allclose(solution.initial_guess["controls"], 0.0)
    lo, hi = solution.problem.dt_bounds
    assert lo <= solution.dt <= hi
    assert np.all(solution.controls >= solution.problem.u_lower)
    assert np.all(solution.controls <= solution.problem.u_upper)


def test_final_state_reached_when_resimulated(problem, solution):
    x_end = resimulated_final_state(problem, solution.controls, solution.dt)
    err = x_end - np.array(problem.xf)
    assert np.max(np.abs(err[:5])) <= 1e-4  # rad
    assert np.max(np.abs(err[5:])) <= 1e-4  # rad/s
    # and the solver's own report says the same
    assert solution.final_state_error.position == pytest.approx(np.max(np.abs(err[:5])), abs=1e-8)
    assert solution.final_state_error.velocity == pytest.approx(np.max(np.abs(err[5:])), abs=1e-8)


def test_at_least_one_control_saturated_in_every_interval(problem, solution):
    U = solution.controls
    lo, hi = np.array(problem.u_lower), np.array(problem.u_upper)
    at_bound = np.isclose(U, lo, rtol=0, atol=1e-6 * (hi - lo)) | np.isclose(
        U, hi, rtol=0, atol=1e-6 * (hi - lo))
    assert at_bound.any(axis=1).all(), at_bound.any(axis=1)


def test_t_final_agrees_with_slsqp_hard_constraint(solution, direct):
    for r in direct:
        assert r.success, r.message
        assert r.constraint_violation < 1e-8
        assert r.t_final == pytest.approx(solution.t_final, rel=1e-3)
    # the penalty can only let tocopt stop short of the goal, never make it slower
    best = min(r.t_final for r in direct)
    assert solution.t_final <= best * (1 + 1e-5)


def test_slsqp_solution_is_reached_when_resimulated(problem, direct):
    r = min(direct, key=lambda r: r.t_final)
    x_end = resimulated_final_state(problem, r.controls, r.dt)
    assert np.max(np.abs(x_end - np.array(problem.xf))) <= 1e-4
