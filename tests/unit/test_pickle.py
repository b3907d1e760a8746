"""Robots, problems, settings and solutions pickle (how they travel to Dask workers), the
pickles are small (no Pinocchio ``Data``, no workspaces, no meshes), and a problem solved
after a round trip gives the bit-identical result of the original."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pinocchio as pin
import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem


def _callback(record) -> None:  # module level: picklable
    pass


@pytest.fixture(scope="module")
def two_link():
    problem = example_problem("2dof", N=10)
    return problem, tocopt.solve(problem)


def test_problem_round_trip_solves_bit_identically(two_link):
    problem, solution = two_link
    problem.workspace()  # a workspace exists: it must not travel
    again = pickle.loads(pickle.dumps(problem))
    assert again is not problem
    assert again.workspace() is not problem.workspace()
    np.testing.assert_array_equal(again.x0, problem.x0)
    np.testing.assert_array_equal(again.xf, problem.xf)
    assert again.stiffness == problem.stiffness
    settings = pickle.loads(pickle.dumps(tocopt.SolverSettings()))
    assert settings == tocopt.SolverSettings()
    resolved = tocopt.solve(again, settings)
    assert np.array_equal(resolved.controls, solution.controls)
    assert resolved.dt == solution.dt
    assert np.array_equal(resolved.states, solution.states)
    assert resolved.iterations == solution.iterations
    assert resolved.status is solution.status


def test_robot_round_trip_keeps_dynamics():
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.3)
    again = pickle.loads(pickle.dumps(robot))
    q = np.array([0.3, -1.1, 0.9, 0.2, -0.4, 0.7])
    # Pinocchio's CRBA and RNEA on a fresh Data of each model, element for element.
    np.testing.assert_array_equal(again.mass_matrix(q), robot.mass_matrix(q))
    np.testing.assert_array_equal(again.gravity_torque(q), robot.gravity_torque(q))
    v, a = np.linspace(-1, 1, 6), np.linspace(2, -2, 6)
    tau = pin.rnea(robot.model, robot.model.createData(), q, v, a)
    tau2 = pin.rnea(again.model, again.model.createData(), q, v, a)
    np.testing.assert_array_equal(tau2, tau)
    for name in ("torque_lower", "torque_upper", "friction", "position_lower", "position_upper"):
        np.testing.assert_array_equal(getattr(again, name), getattr(robot, name))
    assert (again.name, again.source, again.urdf_path) == (robot.name, robot.source, robot.urdf_path)
    assert again.describe() == robot.describe()
    # The meshes (177 MB pickled) stay behind; the model alone is tens of kB.
    assert robot.visual_model is not None and again.visual_model is None


def test_pickles_are_small(two_link):
    problem, solution = two_link
    ur5 = tocopt.Robot.from_example_robot_data("ur5")
    ur5_problem = tocopt.TimeOptimalProblem(ur5, np.zeros(6), [1, -2, 2, 0, 0, 0], N=10)
    ur5_problem.workspace()
    sizes = {
        "problem": len(pickle.dumps(problem)),
        "solution": len(pickle.dumps(solution)),
        "settings": len(pickle.dumps(tocopt.SolverSettings())),
        "ur5 problem": len(pickle.dumps(ur5_problem)),
    }
    # Measured: 2-DOF problem ~6 kB, its solution ~11 kB, settings ~0.9 kB, UR5 problem
    # ~21 kB. A Data or a visual model in them would add 100 kB to 177 MB.
    assert sizes["settings"] < 4_000, sizes
    assert max(sizes.values()) < 64_000, sizes
    assert "_local" not in problem.__getstate__()


def test_solution_round_trip(two_link, tmp_path):
    _, solution = two_link
    again = pickle.loads(pickle.dumps(solution))
    for name in ("controls", "states", "weights"):
        assert np.array_equal(getattr(again, name), getattr(solution, name))
    assert again.dt == solution.dt and again.t_final == solution.t_final
    assert again.status is tocopt.Status(solution.status.value)
    assert again.history == solution.history
    np.testing.assert_array_equal(
        again.final_state_error.residual_resimulated, solution.final_state_error.residual_resimulated
    )
    # The unpickled problem still computes: its final state from the solution's controls.
    np.testing.assert_array_equal(
        again.problem.final_state(again.controls, again.dt), solution.states[-1]
    )
    # and it saves the same result file as the original.
    a, b = solution.save(tmp_path / "a.json"), again.save(tmp_path / "b.json")
    assert a.read_text() == b.read_text()


def test_settings_callback():
    with_function = tocopt.SolverSettings(callback=_callback)
    assert pickle.loads(pickle.dumps(with_function)).callback is _callback
    with_lambda = tocopt.SolverSettings(callback=lambda record: None)
    with pytest.raises(pickle.PicklingError, match="callback .* cannot be pickled.*module-level"):
        pickle.dumps(with_lambda)
    # copies in the same process keep any callback
    assert copy.deepcopy(with_lambda).callback is with_lambda.callback


def test_a_problem_with_obstacles_refuses_to_pickle_and_says_why():
    problem = example_problem("2dof", N=10)
    far = tocopt.Scene([tocopt.Obstacle.sphere("far", 0.1, xyz=(5.0, 5.0, 5.0))])
    with_scene = problem.replace(scene=far, clearance=0.01)
    with pytest.raises(pickle.PicklingError, match="scene or self_collision"):
        pickle.dumps(with_scene)
    # the robot itself still pickles, without its shapes
    again = pickle.loads(pickle.dumps(with_scene.robot))
    assert again.collision_model is None and again.nq == problem.robot.nq
