"""Bounded time and memory, and no false `converged` from huge numbers: refused before
any work with a message that says why and what to do."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

import tocopt
from tocopt.model.integration import HARD_MAX_SUBSTEPS, MAX_SUBSTEPS
from fixtures import MK2_URDF, TWO_LINK_URDF

TWO_LINK = TWO_LINK_URDF


@pytest.fixture
def no_work(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("dynamics integrated before the input was refused")

    monkeypatch.setattr(pin, "computeABADerivatives", forbidden)
    monkeypatch.setattr(pin, "aba", forbidden)


def _refused(words, *args, **kwargs):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(*args, **kwargs)
    message = str(info.value)
    for w in words:
        assert w in message, (w, message)
    return message


def _light_tip_urdf(tmp_path, mass=0.001, damping=0.1):
    text = TWO_LINK.read_text()
    text = text.replace('<mass value="0.5"/>', f'<mass value="{mass}"/>')
    scale = mass / 0.5
    text = text.replace('ixx="0.0001" ixy="0" ixz="0" iyy="0.00375" iyz="0" izz="0.00375"',
                        f'ixx="{1e-4 * scale}" ixy="0" ixz="0" iyy="{0.00375 * scale}" iyz="0" izz="{0.00375 * scale}"')
    text = text.replace('<dynamics damping="0.1" friction="0"/>\n  </joint>\n  <link name="link2">',
                        f'<dynamics damping="{damping}" friction="0"/>\n  </joint>\n  <link name="link2">')
    path = tmp_path / "tip.urdf"
    path.write_text(text)
    return path


def test_a_massless_link_is_refused_naming_its_joint(tmp_path, no_work):
    robot = tocopt.Robot.from_urdf(_light_tip_urdf(tmp_path, 1e-300, 0.1))
    _refused(["joint 'elbow'", "inertia of", "real mass and inertia"],
             robot, [0, 0], [0.5, 0], N=10, dt_bounds=(0.005, 0.25))


@pytest.mark.parametrize("mass, damping", [(1e-6, 0.1), (0.5, 1e3), (0.5, 1e6)])
def test_stiff_joint_is_refused_naming_it_and_its_time_constant(tmp_path, no_work, mass, damping):
    robot = tocopt.Robot.from_urdf(_light_tip_urdf(tmp_path, mass, damping))
    # the independent figure: the elbow's own I/K with the shoulder held (the fastest
    # mode's effective inertia is at most this, so its time constant at most this)
    l2 = 0.3
    I_elbow = 0.00375 * (mass / 0.5) + mass * (l2 / 2) ** 2
    tau_elbow = I_elbow / damping
    message = _refused(["joint 'elbow'", "time constant I/K", "substeps per interval",
                        f"cap of {MAX_SUBSTEPS}", "friction", "lock the joint"],
                       robot, [0, 0], [0.5, 0], N=10, dt_bounds=(0.005, 0.25))
    tau = float(message.split("I/K = ")[1].split(" s")[0])
    assert 0.2 * tau_elbow <= tau <= tau_elbow * 1.0001
    needed = int(message.split("needs ")[1].split(" substeps")[0])
    assert needed == pytest.approx(0.25 / tau / 0.5, rel=5e-3)  # tau is printed to 3 digits


def test_a_one_gram_tip_warns_that_the_solve_will_be_slow(tmp_path):
    robot = tocopt.Robot.from_urdf(_light_tip_urdf(tmp_path, 0.001, 0.1))
    with pytest.warns(RuntimeWarning, match="slow solve ahead.*joint 'elbow'"):
        tocopt.TimeOptimalProblem(robot, [0, 0], [0.5, 0], N=10, dt_bounds=(0.005, 0.25))


@pytest.mark.parametrize("integ, words", [
    (dict(substeps_fixed=0), ["substeps_fixed", "between 1 and"]),
    (dict(substeps_fixed=10**9), ["substeps_fixed", str(HARD_MAX_SUBSTEPS)]),
    (dict(substeps_fixed=1e9), ["substeps_fixed", "whole number"]),
    (dict(substeps_fixed=True), ["substeps_fixed", "whole number"]),
    (dict(max_substep=0.0), ["max_substep", "> 0"]),
    (dict(max_substep=float("nan")), ["max_substep", "finite"]),
    (dict(step_rate="fast"), ["step_rate", "number"]),
    (dict(min_substeps=0), ["min_substeps", "between 1 and"]),
])
def test_integrator_settings_are_checked(integ, words):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.Integrator(**integ)
    for w in words:
        assert w in str(info.value)


def test_a_tiny_max_substep_is_refused_before_it_hangs(no_work):
    robot = tocopt.Robot.from_urdf(TWO_LINK)
    _refused(["substeps per interval", str(HARD_MAX_SUBSTEPS), "max_substep"],
             robot, [0, 0], [0.5, 0], N=10, integrator=tocopt.Integrator(max_substep=1e-300))


def test_memory_beyond_the_machine_is_refused(no_work, monkeypatch):
    import tocopt.problem.time_optimal as tp

    robot = tocopt.Robot.from_urdf(MK2_URDF)
    monkeypatch.setattr(tp, "available_memory", lambda: 2 * 2**30)  # a 2 GiB machine
    N = 2000
    S = robot and tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]),
                                            N=20, dt_bounds=(0.005, 0.25)).substeps(0.25)
    expected = 16 * N * S * 16**2 / 2**30  # 16 bytes per entry of (T = N S) x (3 m + 1)^2
    message = _refused(["GiB for its Jacobians", "2.0 GiB is available", "lower N"],
                       robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=N, dt_bounds=(0.005, 0.25))
    assert f"{expected:.1f} GiB" in message


def test_a_large_problem_warns_of_its_memory(monkeypatch):
    import tocopt.problem.time_optimal as tp

    robot = tocopt.Robot.from_urdf(MK2_URDF)
    monkeypatch.setattr(tp, "available_memory", lambda: 64 * 2**30)
    with pytest.warns(RuntimeWarning, match="GiB for its Jacobians"):
        tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=2000,
                                  dt_bounds=(0.005, 0.25))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=20,
                                  dt_bounds=(0.005, 0.25))


@pytest.mark.parametrize("limit", [1e12, 1e16, 1e30, 1e300])
def test_torque_bounds_the_arm_cannot_feel_are_refused(limit, no_work):
    robot = tocopt.Robot.from_urdf(TWO_LINK)
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(robot.__class__.from_urdf(TWO_LINK, torque_limits=[limit] * 2),
                                  [0, 0], [0.5, 0], N=10, dt_bounds=(0.005, 0.15))
    message = str(info.value)
    assert "beyond what the arm can feel" in message and "joint 'shoulder'" in message
    # the scale in the message is the independent one: M_11(q) 4 pi / dt_min^2 at the start
    M11 = robot.mass_matrix([0, 0])[0, 0]
    feel = float(message.split("kg m^2, which ")[1].split(" N m")[0])
    assert feel == pytest.approx(max(M11, robot.mass_matrix([0.5, 0])[0, 0]) * 4 * math.pi / 0.005**2, rel=1e-2)


@pytest.mark.parametrize("v0", [1e6, -5e4])
def test_boundary_velocities_beyond_resolution_are_refused(v0, no_work):
    robot = tocopt.Robot.from_urdf(TWO_LINK)
    _refused(["v0[0]", "joint 'shoulder'", "full revolution per dt_min"],
             robot, [0, 0], [0.5, 0], N=10, v0=[v0, 0], dt_bounds=(0.005, 0.15))
