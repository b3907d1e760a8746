"""The 2-DOF case of the paper's section 4 on the planar two-link arm of
``robots/two_link.urdf`` (parameters documented there; the paper does not print its own).

(0, 0) -> (90, 0) deg rest to rest, N = 20, dt in [0.005, 0.15] s, default settings from
the paper's start u = 0, dt = dt_min. Checked against:

- the same problem on a ten times finer grid (N = 200, dt bounds divided by 10 so that
  the t_f bounds stay the same), warm-started from the N = 20 solution with each control
  repeated ten times: the N = 20 optimum must be no shorter than the fine one (the N = 20
  controls are feasible on the fine grid) and within a few per cent of it (the paper:
  0.389 s with its grid against 0.387 s with free switching times). Measured: 0.410611 s
  against 0.409966 s (+0.16 %). A cold start at N = 200 stops in another local optimum
  (0.4593 s), which is why the fine solve is warm-started (design notes, section 3);
- SLSQP with the hard terminal constraint x_N = x_f on the same N = 20 problem
  (``tests/_reference.py``), from two perturbed copies of the solution (must agree to
  1e-3; measured ~1e-6, SLSQP 0.4106110 s) and from six random starts, none of which may
  find a shorter motion. Random starts land in several local optima (measured: 0.410611,
  0.460025 and 0.460511 s), so agreement with a random start is not asserted.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem

from _reference import direct_min_time, interpolate_controls, resimulated_final_state

FACTOR = 10


@pytest.fixture(scope="module")
def problem():
    return example_problem("2dof")


@pytest.fixture(scope="module")
def solution(problem):
    return tocopt.solve(problem)


@pytest.fixture(scope="module")
def fine(problem, solution):
    lo, hi = problem.dt_bounds
    fine_problem = example_problem("2dof", N=problem.N * FACTOR, dt_bounds=(lo / FACTOR, hi / FACTOR),
                                   robot=problem.robot)
    guess = (interpolate_controls(solution.controls, FACTOR), solution.dt / FACTOR)
    return fine_problem, tocopt.solve(fine_problem, initial_guess=guess)


@pytest.fixture(scope="module")
def direct(problem, solution):
    rng = np.random.default_rng(7)
    span = np.array(problem.u_upper) - np.array(problem.u_lower)
    perturbed, random = [], []
    for _ in range(2):
        U0 = np.clip(solution.controls + 0.1 * span * rng.standard_normal(solution.controls.shape),
                     problem.u_lower, problem.u_upper)
        perturbed.append(direct_min_time(problem, U0, solution.dt * (1 + 0.03 * rng.standard_normal())))
    for _ in range(6):
        U0 = 0.3 * rng.uniform(problem.u_lower, problem.u_upper, size=solution.controls.shape)
        random.append(direct_min_time(problem, U0, 0.02, maxiter=1000))
    return perturbed, random


def test_problem(problem):
    assert problem.N == 20 and problem.dt_bounds == (0.005, 0.15)
    assert np.allclose(np.degrees(problem.xf[:2]), [90, 0])
    assert np.allclose(problem.robot.gravity_torque([0.3, -1.0]), 0.0)  # horizontal plane


def test_converges_and_reaches_the_goal(problem, solution):
    assert solution.status is tocopt.Status.CONVERGED, solution.message
    x_end = resimulated_final_state(problem, solution.controls, solution.dt)
    err = x_end - np.array(problem.xf)
    assert np.max(np.abs(err[:2])) <= 1e-4 and np.max(np.abs(err[2:])) <= 1e-4
    assert solution.saturation().any(axis=1).all()


def test_fine_grid_is_shorter_by_a_few_per_cent(problem, solution, fine):
    fine_problem, fine_solution = fine
    assert fine_solution.status is tocopt.Status.CONVERGED, fine_solution.message
    x_end = resimulated_final_state(fine_problem, fine_solution.controls, fine_solution.dt)
    assert np.max(np.abs(x_end - np.array(fine_problem.xf))) <= 1e-4
    # the N = 20 controls are feasible on the fine grid: the fine optimum cannot be longer
    # (up to the penalty's final-state slack, ~1e-6 s)
    assert solution.t_final >= fine_solution.t_final * (1 - 1e-5)
    assert solution.t_final <= fine_solution.t_final * 1.03
    # the fine solution is not just the warm start: dt is not at its bound
    assert fine_problem.dt_bounds[0] < fine_solution.dt < fine_problem.dt_bounds[1]


def test_t_final_agrees_with_slsqp_hard_constraint(solution, direct):
    perturbed, random = direct
    for r in perturbed + random:
        assert r.success, r.message
        assert r.constraint_violation < 1e-8
    for r in perturbed:
        assert r.t_final == pytest.approx(solution.t_final, rel=1e-3)
    # the random starts are a search for a better local optimum: none may beat tocopt's
    assert solution.t_final <= min(r.t_final for r in perturbed + random) * (1 + 1e-5)
