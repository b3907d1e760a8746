"""Bad input to the foundation (Robot, TimeOptimalProblem, the final-state map) raises
:class:`tocopt.InputError` before any work, with a message that says what is wrong.

References used
---------------
Each case is a deliberately broken input written here (bad URDFs go to ``tmp_path``);
the test asserts the exception type and key words of the message (the offending joint's
name, the parameter's name, the expected length), and, where an override exists, that
the override makes the same file load.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt

OK_LIMIT = '<limit effort="5" lower="-3" upper="3" velocity="10"/>'


def chain_urdf(joints, name="bad"):
    """A URDF text with one link per joint; ``joints`` = [(name, type, limit_xml), ...]."""
    parts = ['<?xml version="1.0"?>', f'<robot name="{name}">', '  <link name="base"/>']
    parent = "base"
    for jname, jtype, limit in joints:
        child = f"{jname}_link"
        parts += [
            f'  <link name="{child}"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
            '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>'
            "</inertial></link>",
            f'  <joint name="{jname}" type="{jtype}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>{limit}'
            '<dynamics damping="0.1"/></joint>',
        ]
        parent = child
    parts.append("</robot>")
    return "\n".join(parts)


@pytest.fixture
def write(tmp_path):
    def _write(text, name="robot.urdf"):
        path = tmp_path / name
        path.write_text(text)
        return path

    return _write


def raises(match_words, func, *args, **kwargs):
    """Call ``func`` expecting InputError whose message contains every word given."""
    with pytest.raises(tocopt.InputError) as info:
        func(*args, **kwargs)
    message = str(info.value)
    for word in match_words:
        assert word in message, (word, message)
    return info.value


# ----------------------------------------------------------------------------- URDF files
def test_input_error_is_a_value_error():
    assert issubclass(tocopt.InputError, ValueError)
    assert issubclass(tocopt.InfeasibleProblemError, tocopt.InputError)


def test_missing_file(tmp_path):
    raises(["not found", "nowhere.urdf"], tocopt.Robot.from_urdf, tmp_path / "nowhere.urdf")


def test_malformed_xml(write):
    path = write('<robot name="x"><link name="a"></robot>')
    raises(["not well-formed XML"], tocopt.Robot.from_urdf, path)
    raises(["not well-formed XML"], tocopt.Robot.from_urdf, write("", "empty.urdf"))


def test_xml_that_is_not_urdf(write):
    path = write('<?xml version="1.0"?><sdf version="1.6"><model name="x"/></sdf>')
    raises(["<sdf>", "<robot>"], tocopt.Robot.from_urdf, path)


@pytest.mark.parametrize(
    "jtype, limit",
    [
        ("prismatic", OK_LIMIT),
        ("continuous", '<limit effort="5" velocity="10"/>'),
    ],
)
def test_non_revolute_joint_is_named(write, jtype, limit):
    path = write(chain_urdf([("shoulder", "revolute", OK_LIMIT), ("slider", jtype, limit)]))
    raises(["'slider'", jtype, "revolute"], tocopt.Robot.from_urdf, path)


def test_floating_base(write):
    path = write(chain_urdf([("base_free", "floating", ""), ("elbow", "revolute", OK_LIMIT)]))
    raises(["'base_free'", "floating"], tocopt.Robot.from_urdf, path)


def test_robot_without_movable_joint(write):
    path = write(chain_urdf([("weld", "fixed", "")]))
    raises(["no movable joint"], tocopt.Robot.from_urdf, path)


def test_zero_effort_named_and_override_fixes_it(write):
    zero = '<limit effort="0" lower="-3" upper="3" velocity="10"/>'
    path = write(chain_urdf([("shoulder", "revolute", OK_LIMIT), ("wrist", "revolute", zero)]))
    raises(["'wrist'", "torque_limits"], tocopt.Robot.from_urdf, path)
    robot = tocopt.Robot.from_urdf(path, torque_limits=[5.0, 2.0])
    np.testing.assert_array_equal(robot.torque_upper, [5.0, 2.0])
    np.testing.assert_array_equal(robot.torque_lower, [-5.0, -2.0])
    # asymmetric bounds override it too
    robot = tocopt.Robot.from_urdf(path, torque_bounds=([-1.0, -2.0], [3.0, 4.0]))
    np.testing.assert_array_equal(robot.torque_upper, [3.0, 4.0])


@pytest.mark.parametrize(
    "limit, words",
    [
        ('<limit effort="-2" lower="-3" upper="3" velocity="10"/>', ["'wrist'", "-2", "> 0"]),
        ('<limit lower="-3" upper="3" velocity="10"/>', ["'wrist'", "effort"]),
        ("", ["'wrist'", "effort"]),  # no <limit> at all
    ],
)
def test_negative_or_missing_effort_names_the_joint(write, limit, words):
    # Pinocchio's URDF parser refuses these files itself, so no override can rescue them;
    # the message must still say which joint and what to write.
    path = write(chain_urdf([("shoulder", "revolute", OK_LIMIT), ("wrist", "revolute", limit)]))
    raises(words, tocopt.Robot.from_urdf, path)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"torque_limits": [15, 10, 5]}, ["torque_limits", "5 entries"]),
        ({"torque_limits": [15, 10, 5, 5, float("nan")]}, ["torque_limits", "finite"]),
        ({"torque_limits": [15, 10, 5, 5, 0]}, ["torque_limits", "'joint5'"]),
        ({"torque_limits": [15, 10, -5, 5, 5]}, ["torque_limits", "'joint3'"]),
        ({"friction": [0.5, 0.5]}, ["friction", "5 entries"]),
        ({"friction": [0.5, 0.5, np.nan, 0.5, 0.5]}, ["friction", "finite"]),
        ({"friction": float("nan")}, ["friction", "finite"]),
        ({"friction": [0.5, 0.5, -0.1, 0.5, 0.5]}, ["friction", ">= 0"]),
        ({"torque_bounds": ([1, 1, 1, 1, 1], [0, 2, 2, 2, 2])}, ["lower < upper", "'joint1'"]),
    ],
)
def test_bad_overrides(mk2_urdf, kwargs, words):
    raises(words, tocopt.Robot.from_urdf, mk2_urdf, **kwargs)


def test_overrides_are_applied(mk2_urdf):
    robot = tocopt.Robot.from_urdf(mk2_urdf, torque_limits=[1, 2, 3, 4, 5], friction=0.25)
    np.testing.assert_array_equal(robot.torque_upper, [1, 2, 3, 4, 5])
    np.testing.assert_array_equal(robot.friction, np.full(5, 0.25))


def test_unknown_example_robot():
    raises(["'kuka'", "ur5"], tocopt.Robot.from_example_robot_data, "kuka")


# ------------------------------------------------------------------------------ problems
Q0 = np.zeros(5)
QF = np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"q0": [0, 0, 0]}, ["q0", "5 entries"]),
        ({"qf": np.zeros(6)}, ["qf", "5 entries"]),
        ({"q0": [0, 0, np.nan, 0, 0]}, ["q0", "finite"]),
        ({"qf": [0, 0, 0, np.inf, 0]}, ["qf", "finite"]),
        ({"q0": None}, ["q0", "required"]),
        ({"q0": "abc"}, ["q0"]),
        ({"N": 0}, ["N", ">= 1"]),
        ({"N": -3}, ["N", ">= 1"]),
        ({"N": 2.5}, ["N", "whole number"]),
        ({"N": "many"}, ["N", "whole number"]),
        ({"dt_bounds": (0.0, 0.1)}, ["dt_bounds", "0 < dt_min <= dt_max"]),
        ({"dt_bounds": (-0.01, 0.1)}, ["dt_bounds", "0 < dt_min <= dt_max"]),
        ({"dt_bounds": (0.2, 0.1)}, ["dt_bounds", "0 < dt_min <= dt_max"]),
        ({"dt_bounds": (0.01,)}, ["dt_bounds", "pair"]),
        ({"dt_bounds": (0.01, np.nan)}, ["dt_max", "finite"]),
        ({"jacobians": "finite-differences"}, ["jacobians", "perturbation"]),
        ({"q0": [0, 0, 0, 0, 4.0]}, ["q0[4]", "'joint5'", "range"]),
    ],
)
def test_bad_problem_definitions(mk2, kwargs, words):
    args = {"q0": Q0, "qf": QF, "N": 20, "dt_bounds": (0.005, 0.25)}
    args.update(kwargs)
    raises(words, tocopt.TimeOptimalProblem, mk2, **args)


def test_integer_valued_N_is_accepted(mk2):
    # 20.0 and numpy integers are whole numbers: accepted, stored as int
    assert tocopt.TimeOptimalProblem(mk2, Q0, QF, N=20.0).N == 20
    assert tocopt.TimeOptimalProblem(mk2, Q0, QF, N=np.int64(7)).N == 7


@pytest.fixture(scope="module")
def small_problem(mk2):
    return tocopt.TimeOptimalProblem(mk2, Q0, QF, N=3)


@pytest.mark.parametrize(
    "controls, dt, words",
    [
        (np.zeros((2, 5)), 0.02, ["controls", "(3, 5)"]),
        (np.zeros((3, 4)), 0.02, ["controls", "(3, 5)"]),
        (np.zeros(15), 0.02, ["controls", "(3, 5)"]),
        (np.full((3, 5), np.nan), 0.02, ["controls", "NaN"]),
        (np.full((3, 5), np.inf), 0.02, ["controls", "finite"]),
        ([["a"] * 5] * 3, 0.02, ["controls", "numeric"]),
        (np.zeros((3, 5)), 0.0, ["dt", "> 0"]),
        (np.zeros((3, 5)), -0.01, ["dt", "> 0"]),
        (np.zeros((3, 5)), np.nan, ["dt", "finite"]),
    ],
)
@pytest.mark.parametrize("call", ["final_state", "final_state_jacobian", "linearize", "resimulate"])
def test_bad_controls(small_problem, controls, dt, words, call):
    raises(words, getattr(small_problem, call), controls, dt)


def test_unknown_jacobian_method(small_problem):
    raises(["method", "perturbation-central"], small_problem.final_state_jacobian,
           np.zeros((3, 5)), 0.02, method="numeric")
