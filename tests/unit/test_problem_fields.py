"""TimeOptimalProblem.replace() and describe() cover every field.

Both are derived from ``dataclasses.fields``: ``replace`` must carry every constructor
field (one changed at a time, the rest kept), and every field must either appear in
``describe()`` or say in its metadata why it does not; the description must then rebuild
the same problem through a result file.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import tocopt
from tocopt.model.integration import Integrator
from tocopt.problem.time_optimal import _SKIP

GOAL = np.radians([90, -90, 90, 0, 0])


@pytest.fixture(scope="module")
def base(mk2):
    return tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6)


def _other_values(problem):
    """A value different from the current one for each constructor field."""
    ub = problem.u_upper
    return {
        "robot": tocopt.Robot.from_urdf(problem.robot.source, friction=0.5),
        "q0": np.full(5, 0.01),
        "qf": GOAL * 0.5,
        "N": 9,
        "dt_bounds": (0.01, 0.2),
        "v0": np.full(5, 0.02),
        "vf": np.full(5, -0.01),
        "control_bounds": (-0.9 * ub, 0.8 * ub),
        "integrator": Integrator(step_rate=0.4, max_substep=0.003, min_substeps=3),
        "jacobians": "perturbation",
        "check_feasibility": False,
        "state_limits": False,
        # obstacles (the MK2's URDF has no <collision> tags: its <visual> cylinders and
        # boxes stand in; example-robot-data's UR5 SRDF names no MK2 link: no pair left out)
        "scene": tocopt.Scene([tocopt.Obstacle.sphere("far", 0.1, xyz=(3.0, 3.0, 3.0))]),
        "clearance": 0.01,
        "self_collision": True,
        "srdf": str(Path(tocopt.Robot.from_example_robot_data("ur5").urdf_path).parents[1]
                    / "srdf" / "ur5.srdf"),
        "torque_margin": 0.1,
    }


def test_every_constructor_field_has_a_test_value(base):
    init = {f.name for f in dataclasses.fields(base) if f.init}
    assert init == set(_other_values(base))


def _same(a, b) -> bool:
    if a is b:
        return True
    if a is None or b is None:
        return False
    if isinstance(a, (tuple, list, np.ndarray)) or isinstance(b, (tuple, list, np.ndarray)):
        return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    return a == b


def test_replace_changes_one_field_and_keeps_the_others(base):
    init = [f.name for f in dataclasses.fields(base) if f.init]
    for name, value in _other_values(base).items():
        copy = base.replace(**{name: value})
        assert _same(getattr(copy, name), value), name
        assert not _same(getattr(base, name), value), name  # the test value is a change
        for other in init:
            if other != name:
                assert _same(getattr(copy, other), getattr(base, other)), (name, other)


def test_replace_refuses_unknown_fields(base):
    with pytest.raises(tocopt.InputError, match="unknown fields.*'steps'"):
        base.replace(steps=3)


def test_every_field_is_described_or_says_why_not(base):
    described = base.describe()
    for f in dataclasses.fields(base):
        if _SKIP in f.metadata:
            assert f.metadata[_SKIP]  # a reason, not a blank
            continue
        key = f.metadata.get("describe_key", f.name)
        assert key in described, f.name
    # JSON-ready
    assert json.loads(json.dumps(described)) == described


def test_description_round_trips_through_a_result_file(base, tmp_path):
    changed = base.replace(**{k: v for k, v in _other_values(base).items() if k != "robot"})
    sol = tocopt.solve(changed, tocopt.SolverSettings(max_iterations=1))
    back = tocopt.load(sol.save(tmp_path / "r.json"))
    assert back.problem.describe() == changed.describe()
    for name in ("N", "dt_bounds", "integrator", "jacobians"):
        assert getattr(back.problem, name) == getattr(changed, name), name
    for name in ("x0", "xf", "u_lower", "u_upper"):
        np.testing.assert_array_equal(getattr(back.problem, name), getattr(changed, name))
    # the resolved inputs: q0/v0 and qf/vf are x0 and xf, the control bounds u_lower/upper
    np.testing.assert_array_equal(back.problem.x0, np.r_[np.full(5, 0.01), np.full(5, 0.02)])
    np.testing.assert_array_equal(back.problem.u_upper_physical, 0.8 * base.u_upper)
    # planned within the 10 % margin: the range [-0.9 ub, 0.8 ub] shrunk about its middle
    mid, half = -0.05 * base.u_upper, 0.85 * base.u_upper * 0.9
    np.testing.assert_allclose(back.problem.u_upper, mid + half, rtol=1e-15)
    np.testing.assert_allclose(back.problem.u_lower, mid - half, rtol=1e-15)
