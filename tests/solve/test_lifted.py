"""The lifted method (``SolverSettings(method="lifted")``) on problems with known optima.

- One joint, rest to rest (``test_bang_bang``'s problems): the double integrator's
  closed-form optimum ``2 sqrt(D I / U)`` and, with friction, the discrete optimum of the
  exact zero-order-hold map by linear programming (scipy linprog), from the paper's start
  (nodes on its rollout) and from the interpolated start (nodes on its path). The goal
  is met to 1e-8 in the discrete model and in an independent DOP853 re-simulation.
- The goal multipliers of the converged step QP against central differences of the
  optimal t_f over the goal x_f (the friction problem: its optimum keeps its active set
  under small changes of the goal, so t_f is smooth there).
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.solver.entry import initial_guess
from tocopt.solver.lifted.run import LiftedRun

from _reference import resimulated_final_state, single_joint_urdf
from test_bang_bang import (DISTANCE, DT_BOUNDS, FRICTION, INERTIA, N, U_MAX,
                            discrete_min_time, double_integrator_time)

LIFTED = tocopt.SolverSettings(method="lifted")


@pytest.fixture(scope="module")
def joints(tmp_path_factory):
    d = tmp_path_factory.mktemp("lifted_joint")
    return {K: tocopt.Robot.from_urdf(single_joint_urdf(d / f"joint{i}.urdf", INERTIA, U_MAX, K))
            for i, K in enumerate((0.0, FRICTION))}


def _problem(robot, qf=DISTANCE, vf=0.0):
    return tocopt.TimeOptimalProblem(robot, [0.0], [qf], v0=[0.0], vf=[vf], N=N,
                                     dt_bounds=DT_BOUNDS)


def _check_goal(problem, sol):
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert np.max(np.abs(sol.final_state_error.residual)) <= 1e-8
    x_end = resimulated_final_state(problem, sol.controls, sol.dt)
    assert np.max(np.abs(x_end - np.array(problem.xf))) <= 1e-8


@pytest.mark.parametrize("start", ["paper", "interpolated"])
def test_double_integrator_matches_closed_form(joints, start):
    problem = _problem(joints[0.0])
    sol = tocopt.solve(problem, LIFTED, starts=[start])
    _check_goal(problem, sol)
    assert sol.t_final == pytest.approx(double_integrator_time(DISTANCE, INERTIA, U_MAX), rel=1e-8)


@pytest.mark.parametrize("start", ["paper", "interpolated"])
def test_friction_matches_the_zoh_lp_optimum(joints, start):
    problem = _problem(joints[FRICTION])
    sol = tocopt.solve(problem, LIFTED, starts=[start])
    _check_goal(problem, sol)
    assert sol.t_final == pytest.approx(discrete_min_time(DISTANCE, INERTIA, FRICTION, U_MAX, N),
                                        rel=1e-8)


def _lifted(problem):
    run = LiftedRun(problem, LIFTED)
    sol = run.run(*initial_guess(problem))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    return sol.t_final, run.multipliers


def test_goal_multipliers_are_the_sensitivity_of_t_final(joints):
    robot = joints[FRICTION]
    _, lam = _lifted(_problem(robot))
    sensitivity = -lam[-1]  # d t_f / d x_f: [s/rad, s/(rad/s)]
    for i, h in ((0, 1e-4), (1, 1e-4)):
        goal = np.array([DISTANCE, 0.0])
        up, down = goal.copy(), goal.copy()
        up[i] += h
        down[i] -= h
        t_up, _ = _lifted(_problem(robot, *up))
        t_down, _ = _lifted(_problem(robot, *down))
        difference = (t_up - t_down) / (2 * h)
        assert sensitivity[i] == pytest.approx(difference, rel=1e-4, abs=1e-8)
