"""Solves with joint ranges and speed limits enforced.

References: tests/test_limits_speed_reference.py has the closed form and the exact LP;
here the MK2 with ranges that forbid overshoot against the direct method's figure in
the MK2 design notes (0.4861 s with the ranges held at the knots, multiple shooting
solved to 1e-8), the paper's MK2 case (unchanged: its +-pi ranges and 100 rad/s speeds
do not bind), an unreachable case, the old behaviour on request, and the result file.
Every converged motion is re-simulated here with DOP853 at 40 points per interval,
independently of the solver's own check.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.problem.constraints import solution_limits
from tocopt.problem.paper_cases import example_problem, example_robot
from _reference import single_joint_urdf

# whole solves (see tests/conftest.py: `pytest -m 'not slow'` is the quick loop)
pytestmark = pytest.mark.slow


def _dense_states(sol, points=40):
    _, t, X = sol.problem.resimulate(sol.controls, sol.dt, dense_points=points,
                                     rtol=1e-11, atol=1e-12)
    return t, X


def _assert_within(sol):
    robot = sol.problem.robot
    m = robot.nq
    _, X = _dense_states(sol)
    q, v = X[:, :m], X[:, m:]
    assert np.all(q >= robot.position_lower - 1e-4)
    assert np.all(q <= robot.position_upper + 1e-4)
    assert np.all(np.abs(v) <= robot.velocity_limit * (1 + 1e-3))


@pytest.fixture(scope="module")
def joint_urdf(tmp_path_factory):
    return single_joint_urdf(tmp_path_factory.mktemp("lim") / "joint.urdf", 0.05, 1.0, 0.0)


def test_mk2_narrow_ranges_against_the_direct_method():
    base = example_robot("mk2")
    lo = np.radians([0, -90, 0, -90, -90])
    hi = np.radians([90, 0, 90, 90, 90])
    robot = tocopt.Robot.from_urdf(base.urdf_path, position_limits=(lo, hi))
    problem = example_problem("mk2", robot=robot)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=300))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    _assert_within(sol)
    # the direct method holds the ranges at the knots only: 0.4861 s. tocopt also holds
    # them between the knots, so it may be slightly slower (0.48621 s when written)
    assert 0.4861 * (1 - 5e-4) <= sol.t_final <= 0.4861 * (1 + 2e-3)
    # the ranges bind: q2 and q4 come within 1e-4 rad of an end between start and goal
    assert sol.limits.lower_clearance[1] < 1e-4 or sol.limits.upper_clearance[1] < 1e-4
    assert sol.limits.within


def test_mk2_paper_case_unchanged_by_its_limits():
    problem = example_problem("mk2")
    assert problem.state_limits
    sol = tocopt.solve(problem)
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert sol.t_final == pytest.approx(0.457456, abs=5e-7)
    # +-pi and 100 rad/s: far from binding
    assert np.all(sol.limits.speed_ratio < 0.2)
    assert np.all(np.minimum(sol.limits.lower_clearance, sol.limits.upper_clearance) > 0.5)
    _assert_within(sol)


def test_mk2_paper_case_iterates_are_those_without_limits():
    """Limits that never come near (the working set stays empty) change nothing the
    solve computes: every iterate and the controls are those of the same solve with
    state_limits=False, bit for bit (and the DOP853 final state, which the dense check
    takes from scipy's interpolant at each interval's end, agrees to rounding)."""
    on = tocopt.solve(example_problem("mk2"))
    problem = example_problem("mk2")
    off = tocopt.solve(problem.replace(state_limits=False))
    assert on.limits is not None and off.limits is None
    assert np.array_equal(on.controls, off.controls) and on.dt == off.dt
    assert [h.J for h in on.history] == [h.J for h in off.history]
    assert [h.alpha for h in on.history] == [h.alpha for h in off.history]
    assert (on.rollouts, on.linearizations) == (off.rollouts, off.linearizations)
    assert np.allclose(on.final_state_error.residual_resimulated,
                       off.final_state_error.residual_resimulated, rtol=0, atol=1e-12)


def test_unreachable_names_the_binding_joint(joint_urdf):
    # 1 rad at 1 rad/s needs at least 1 s; N dt_max = 0.5 s
    robot = tocopt.Robot.from_urdf(joint_urdf, velocity_limits=[1.0])
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [1.0], N=10, dt_bounds=(0.005, 0.05))
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=100))
    assert sol.status is tocopt.Status.UNREACHABLE, sol.message
    assert "joint 'joint' speed" in sol.message


def test_old_behaviour_on_request_and_measured(joint_urdf):
    robot = tocopt.Robot.from_urdf(joint_urdf, velocity_limits=[2.5])
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [1.0], N=10, dt_bounds=(0.0005, 0.25),
                                        state_limits=False)
    sol = tocopt.solve(problem)
    assert sol.status is tocopt.Status.CONVERGED
    assert sol.limits is None
    assert sol.t_final == pytest.approx(2 * np.sqrt(1.0 * 0.05 / 1.0), rel=1e-4)
    report = solution_limits(sol)
    assert not report.within and not report.enforced
    # bang-bang peak speed sqrt(D U / I) = 4.47 rad/s, against the limit 2.5
    assert report.peak_speed[0] == pytest.approx(np.sqrt(20.0), rel=1e-3)
    assert "not enforced" in sol.summary()


def test_result_file_round_trip(joint_urdf, tmp_path):
    robot = tocopt.Robot.from_urdf(joint_urdf, velocity_limits=[2.5])
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [1.0], N=10, dt_bounds=(0.0005, 0.25))
    sol = tocopt.solve(problem)
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    _assert_within(sol)
    path = sol.save(tmp_path / "result.json")
    back = tocopt.load(path)
    assert back.problem.state_limits
    assert back.problem.robot.velocity_limit.tolist() == [2.5]
    assert back.limits.to_dict() == sol.limits.to_dict()
    assert "peak |v|" in back.summary()
