"""Problems that have no solution are refused before any work, or end with a status that
says so: never a converged answer that is wrong.

- a start or goal the motors cannot hold against gravity: InfeasibleProblemError naming
  the joint and the margin (checked against Pinocchio's generalised gravity directly);
- a start or goal outside the URDF joint range: InputError naming joint and range;
- empty torque boxes (lower >= upper): InputError naming the joint;
- a goal out of reach within N * dt_max: status UNREACHABLE with the residual reported
  (checked against an independent DOP853 re-simulation).
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

import tocopt
from _status_check import assert_status_consistent, resimulated_error

HORIZONTAL = np.zeros(5)  # MK2: q = 0 holds the upper arm and forearm horizontal
VERTICAL = np.array([0.0, -np.pi / 2, 0.0, 0.0, 0.0])  # arm pointing straight up
GOAL = np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])


def pin_gravity(urdf, q) -> np.ndarray:
    """g(q) from Pinocchio on a model built here, independently of tocopt.Robot."""
    model = pin.buildModelFromUrdf(str(urdf))
    return np.array(pin.computeGeneralizedGravity(model, model.createData(), np.asarray(q, float)))


def margin_in(message: str) -> float:
    found = re.search(r"by ([-+0-9.eE]+) N m", message)
    assert found, f"no margin in {message!r}"
    return float(found.group(1))


# ------------------------------------------------------------------ gravity vs torque bounds
def test_joint2_cannot_hold_the_arm_horizontal_at_the_start(mk2_urdf):
    limits = np.array([15.0, 2.0, 5.0, 5.0, 5.0])
    g = pin_gravity(mk2_urdf, HORIZONTAL)
    assert abs(g[1]) > limits[1]  # the premise, from Pinocchio itself
    robot = tocopt.Robot.from_urdf(mk2_urdf, torque_limits=limits)
    with pytest.raises(tocopt.InfeasibleProblemError) as info:
        tocopt.TimeOptimalProblem(robot, HORIZONTAL, VERTICAL, N=10)
    msg = str(info.value)
    assert "'joint2'" in msg and "start" in msg
    assert margin_in(msg) == pytest.approx(abs(g[1]) - limits[1], rel=1e-3)
    # the holding torque itself is quoted
    assert f"{g[1]:.4g}" in msg


def test_goal_that_cannot_be_held_is_named_as_the_goal(mk2_urdf):
    limits = np.array([15.0, 10.0, 1.0, 5.0, 5.0])
    g_start = pin_gravity(mk2_urdf, VERTICAL)
    g_goal = pin_gravity(mk2_urdf, HORIZONTAL)
    assert np.all(np.abs(g_start) <= limits)  # the start can be held
    assert abs(g_goal[2]) > limits[2]  # joint 3 cannot hold the forearm out
    robot = tocopt.Robot.from_urdf(mk2_urdf, torque_limits=limits)
    with pytest.raises(tocopt.InfeasibleProblemError) as info:
        tocopt.TimeOptimalProblem(robot, VERTICAL, HORIZONTAL, N=10)
    msg = str(info.value)
    assert "goal" in msg and "'joint3'" in msg
    assert margin_in(msg) == pytest.approx(abs(g_goal[2]) - limits[2], rel=1e-3)


def test_asymmetric_bounds_below_the_holding_torque(mk2_urdf):
    # joint 2 may only push between 6 and 10 N m, but holding the arm horizontally takes
    # g_2 (about 5.5 N m): the lower bound is the one violated
    g = pin_gravity(mk2_urdf, HORIZONTAL)
    lower = np.array([-15.0, 6.0, -5.0, -5.0, -5.0])
    upper = np.array([15.0, 10.0, 5.0, 5.0, 5.0])
    assert g[1] < lower[1]
    robot = tocopt.Robot.from_urdf(mk2_urdf)
    with pytest.raises(tocopt.InfeasibleProblemError) as info:
        tocopt.TimeOptimalProblem(robot, HORIZONTAL, VERTICAL, N=10,
                                  control_bounds=(lower, upper))
    msg = str(info.value)
    assert "'joint2'" in msg
    assert margin_in(msg) == pytest.approx(lower[1] - g[1], rel=1e-3)


def test_holdable_poses_pass_and_the_check_can_be_waived(mk2_urdf):
    robot = tocopt.Robot.from_urdf(mk2_urdf, torque_limits=[15.0, 2.0, 5.0, 5.0, 5.0])
    # vertical: gravity torques ~0, held by any bound
    assert np.all(np.abs(pin_gravity(mk2_urdf, VERTICAL)) < 1e-9)
    tocopt.TimeOptimalProblem(robot, VERTICAL, VERTICAL + [0.5, 0, 0, 0, 0], N=4)
    # the caller can take responsibility for an infeasible rest pose
    problem = tocopt.TimeOptimalProblem(robot, HORIZONTAL, VERTICAL, N=4,
                                        check_feasibility=False)
    assert problem.N == 4


def test_infeasible_problem_error_is_an_input_error():
    assert issubclass(tocopt.InfeasibleProblemError, tocopt.InputError)


# ------------------------------------------------------------------ joint ranges
def _one_joint_urdf(path, lower, upper):
    path.write_text(
        '<?xml version="1.0"?>\n<robot name="pendulum"><link name="base"/>'
        '<joint name="hinge" type="revolute"><parent link="base"/><child link="arm"/>'
        '<axis xyz="0 1 0"/>'
        f'<limit effort="20" lower="{lower}" upper="{upper}" velocity="10"/>'
        '<dynamics damping="0.3"/></joint>'
        '<link name="arm"><inertial><origin xyz="0.2 0 0"/><mass value="1"/>'
        '<inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/>'
        "</inertial></link></robot>\n"
    )
    return path


@pytest.mark.parametrize("which, q0, qf, bad", [("q0", [-1.2], [0.5], -1.2),
                                                ("qf", [0.0], [2.0], 2.0)])
def test_start_or_goal_outside_the_urdf_range(tmp_path, which, q0, qf, bad):
    robot = tocopt.Robot.from_urdf(_one_joint_urdf(tmp_path / "p.urdf", -1.0, 1.5))
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(robot, q0, qf, N=4)
    msg = str(info.value)
    assert f"{which}[0]" in msg and "'hinge'" in msg
    assert "[-1, 1.5]" in msg and f"{bad:g}" in msg


def test_reversed_urdf_range_is_refused_when_loading(tmp_path):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.Robot.from_urdf(_one_joint_urdf(tmp_path / "p.urdf", 1.0, -1.0))
    msg = str(info.value)
    assert "'hinge'" in msg and "lower" in msg and "upper" in msg


# ------------------------------------------------------------------ empty torque boxes
@pytest.mark.parametrize("lower2, upper2", [(3.0, -3.0), (2.0, 2.0)])
def test_control_bounds_lower_not_below_upper(mk2, lower2, upper2):
    lower = np.array([-15.0, lower2, -5.0, -5.0, -5.0])
    upper = np.array([15.0, upper2, 5.0, 5.0, 5.0])
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(mk2, VERTICAL, GOAL, N=4, control_bounds=(lower, upper))
    msg = str(info.value)
    assert "lower < upper" in msg and "'joint2'" in msg
    assert "'joint1'" not in msg  # only the offending joint is listed


@pytest.mark.parametrize("lower5, upper5", [(1.0, -1.0), (0.5, 0.5)])
def test_robot_torque_bounds_lower_not_below_upper(mk2_urdf, lower5, upper5):
    lower = [-15.0, -10.0, -5.0, -5.0, lower5]
    upper = [15.0, 10.0, 5.0, 5.0, upper5]
    with pytest.raises(tocopt.InputError) as info:
        tocopt.Robot.from_urdf(mk2_urdf, torque_bounds=(lower, upper))
    msg = str(info.value)
    assert "lower < upper" in msg and "'joint5'" in msg


# ------------------------------------------------------------------ unreachable goals
@pytest.fixture(scope="module")
def short_horizon(mk2):
    """MK2, paper goal, at most N * dt_max = 0.08 s: far too short (the paper needs 0.56 s)."""
    return tocopt.TimeOptimalProblem(mk2, HORIZONTAL, GOAL, N=4, dt_bounds=(0.005, 0.02))


def test_goal_beyond_n_dt_max_is_unreachable(short_horizon):
    settings = tocopt.SolverSettings(max_iterations=60,
                                     penalty=tocopt.PenaltySettings(q_max=1e6))
    sol = tocopt.solve(short_horizon, settings)
    assert sol.status is tocopt.Status.UNREACHABLE
    assert sol.dt == pytest.approx(short_horizon.dt_bounds[1], rel=1e-9)
    pos, vel = assert_status_consistent(short_horizon, sol, settings)
    # the residual is reported, and it is the real one (independent DOP853)
    assert pos > 1.0  # most of the 90 degree moves are not made
    assert sol.final_state_error.position == pytest.approx(pos, rel=1e-6)
    assert "0.08" in sol.message and "residual" in sol.message


def test_goal_beyond_n_dt_max_is_never_converged_with_default_weights(short_horizon):
    # with the default (largest) penalty weight the continuation is still running when the
    # iteration limit strikes: the answer must still not claim convergence
    settings = tocopt.SolverSettings(max_iterations=20)
    sol = tocopt.solve(short_horizon, settings)
    assert sol.status is not tocopt.Status.CONVERGED
    pos, _ = assert_status_consistent(short_horizon, sol, settings)
    assert pos > 1.0
    assert np.all(sol.controls >= short_horizon.u_lower)
    assert np.all(sol.controls <= short_horizon.u_upper)


def test_reachable_neighbour_converges_and_is_checked(mk2):
    # the same arm moving 0.3 rad on joint 1 from the vertical pose within 4 * 0.1 s:
    # reachable, and a CONVERGED claim is checked independently
    problem = tocopt.TimeOptimalProblem(mk2, VERTICAL, VERTICAL + [0.3, 0, 0, 0, 0], N=4,
                                        dt_bounds=(0.005, 0.1))
    settings = tocopt.SolverSettings(max_iterations=150)
    sol = tocopt.solve(problem, settings)
    assert sol.status is tocopt.Status.CONVERGED
    assert_status_consistent(problem, sol, settings)
    pos, vel, _ = resimulated_error(problem, sol)
    assert pos <= 1e-4 and vel <= 1e-4
    assert sol.t_final < 4 * 0.1  # dt is not pinned at its upper bound
