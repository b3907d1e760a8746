"""The stopping rule that ends a stage once the goal is met and J no longer falls."""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import ROBOTS_DIR
from tocopt.solver.stopping import stage_stalled

from _reference import direct_min_time

TOL = np.full(4, 1e-4)


def test_stalls_only_with_the_goal_met_and_j_flat():
    flat = [1.0] * 5 + [0.5 + 1e-7 * k for k in range(12, 0, -1)]
    met = np.full(4, 5e-5)
    assert stage_stalled(flat, met, TOL, window=10, rtol=1e-5)
    # the goal not met: keep going, the continuation needs the stage's end state
    assert not stage_stalled(flat, np.full(4, 2e-4), TOL, window=10, rtol=1e-5)
    # J still falling by more than rtol |J| over the window
    falling = [0.5 + 1e-4 * k for k in range(20, 0, -1)]
    assert not stage_stalled(falling, met, TOL, window=10, rtol=1e-5)
    # too few iterations in the stage to judge, or the rule off
    assert not stage_stalled(flat[-10:], met, TOL, window=10, rtol=1e-5)
    assert not stage_stalled(flat, met, TOL, window=0, rtol=1e-5)


def test_settings_refuse_a_negative_window():
    with pytest.raises(tocopt.InputError, match="stall_window"):
        s = tocopt.SolverSettings()
        s.replace(switching=type(s.switching)(stall_window=-1)).validate(10)


@pytest.fixture(scope="module")
def mk2_half_move():
    mk2 = tocopt.Robot.from_urdf(ROBOTS_DIR / "mk2.urdf")
    return tocopt.TimeOptimalProblem(mk2, np.zeros(5), [0.5, 0.5, 0.5, 0, 0], N=20)


def test_a_move_that_used_to_creep_to_the_iteration_limit_converges(mk2_half_move):
    """This move meets the tolerance at iteration ~20 and then crept to max_iterations
    with J falling ~1e-7 an iteration (t_f 0.338167 s after 200 iterations); now the
    stage ends there and the optimality QP certifies the point. SLSQP with the terminal
    state as a hard equality, from the same point, finds the exact-constraint optimum
    0.1 % lower (0.33781 s): the penalty's point, which the stall rule does not move."""
    sol = tocopt.solve(mk2_half_move)
    assert sol.converged, sol.message
    assert sol.iterations < 60
    assert "stopped improving" in sol.message
    ref = direct_min_time(mk2_half_move, sol.controls, sol.dt)
    assert ref.constraint_violation < 1e-8
    assert ref.t_final <= sol.t_final <= ref.t_final * (1 + 2e-3)


def test_newton_landed():
    from tocopt.solver.stopping import newton_landed

    met, missed = np.full(4, 5e-5), np.array([5e-5, 5e-5, 2e-4, 0.0])
    assert newton_landed("NT", 1.0, met, TOL)
    assert not newton_landed("NT", 0.5, met, TOL)     # cut: not the step's own optimum
    assert not newton_landed("NT", 1.0, missed, TOL)  # the goal not met
    assert not newton_landed("GN", 1.0, met, TOL)
