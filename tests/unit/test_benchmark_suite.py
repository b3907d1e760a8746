"""The benchmark suite's data (benchmarks/suite/): the problem list and its generated URDFs.

- every problem is a valid tocopt problem (inside the ranges, holdable), ids are unique,
  and every group the suite promises is there;
- the holdout set (``holdout/problems.json``) has the suite's random groups, none of its
  moves, ids of its own, and a best-known t_f for every problem;
- the MK2 read with standard DH (``mk2_standard_dh.urdf``) has the forward kinematics of
  the standard-DH product RotZ(q) TransX(a) RotX(alpha), computed here with numpy;
- the other MK2 readings change exactly what they say: link 1's inertia about the joint
  axis is 0.333 kg m^2, link 3's x and z moments are swapped, link 5's COM is moved.

The suite's scripts (compare.py, portfolio.py, make_suite.py) are tested beside them, in
``benchmarks/suite/test_suite_tools.py``: the tests and the benchmarks import nothing from
each other.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

import tocopt

from fixtures import MK2_URDF, ROOT

SUITE = ROOT / "benchmarks" / "suite"
PROBLEMS = json.loads((SUITE / "problems.json").read_text())["problems"]
HOLDOUT = json.loads((SUITE / "holdout" / "problems.json").read_text())["problems"]


def _robot(spec, cache={}):
    key = json.dumps([spec["robot"], spec["friction"], spec["gravity"]])
    if key not in cache:
        r = spec["robot"]
        if "example_robot_data" in r:
            robot = tocopt.Robot.from_example_robot_data(r["example_robot_data"],
                                                        friction=spec["friction"])
        else:
            robot = tocopt.Robot.from_urdf(ROOT / r["urdf"], friction=spec["friction"])
        if spec["gravity"] is not None:
            robot.model.gravity = pin.Motion(np.asarray(spec["gravity"], float), np.zeros(3))
        cache[key] = robot
    return cache[key]


def test_problem_list_covers_the_suite():
    ids = [p["id"] for p in PROBLEMS]
    assert len(ids) == len(set(ids))
    assert len(PROBLEMS) >= 40
    groups = {p["group"] for p in PROBLEMS}
    assert {"mk2-random", "mk2-reading", "ur5-random", "panda-random", "planar2", "planar3",
            "chain", "limits"} <= groups
    frictionless = [p for p in PROBLEMS if p["friction"] == 0.0]
    assert {p["group"] for p in frictionless} >= {"planar2", "planar3", "mk2-reading"}
    sizes = {_robot(p).nq for p in PROBLEMS if p["group"] == "chain"}
    assert sizes <= set(range(2, 7)) and len(sizes) >= 3


def test_holdout_set_is_the_random_groups_on_other_moves():
    ids = [p["id"] for p in HOLDOUT]
    assert len(ids) == len(set(ids)) and not set(ids) & {p["id"] for p in PROBLEMS}
    random_groups = {"mk2-random", "ur5-random", "panda-random", "planar2", "planar3",
                     "two-link-nofriction", "chain"}
    assert {p["group"] for p in HOLDOUT} == random_groups
    assert not any(p["limits"] for p in HOLDOUT)
    suite_moves = {json.dumps([p["robot"], p["q0"], p["qf"]]) for p in PROBLEMS}
    assert not any(json.dumps([p["robot"], p["q0"], p["qf"]]) in suite_moves for p in HOLDOUT)
    reference = json.loads((SUITE / "holdout" / "reference.json").read_text())["problems"]
    assert set(reference) == set(ids)
    assert all(reference[i]["success"] and reference[i]["t_final"] > 0 for i in ids)


@pytest.mark.parametrize("spec", PROBLEMS + HOLDOUT, ids=[p["id"] for p in PROBLEMS + HOLDOUT])
def test_every_problem_is_a_valid_tocopt_problem(spec):
    robot = _robot(spec)
    problem = tocopt.TimeOptimalProblem(robot, spec["q0"], spec["qf"], N=spec["N"],
                                        dt_bounds=tuple(spec["dt_bounds"]))
    assert problem.N == spec["N"]
    q0, qf = np.asarray(spec["q0"]), np.asarray(spec["qf"])
    assert np.all(q0 >= robot.position_lower) and np.all(qf <= robot.position_upper)
    assert not np.allclose(q0, qf)


def _dh(theta, a, alpha):
    """Standard DH: RotZ(theta) TransZ(0) TransX(a) RotX(alpha), 4x4."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct],
                     [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, 0],
                     [0, 0, 0, 1.0]])


def test_standard_dh_urdf_has_the_standard_dh_kinematics():
    model = pin.buildModelFromUrdf(str(SUITE / "robots" / "mk2_standard_dh.urdf"))
    data = model.createData()
    alpha = np.deg2rad([0, 90, 0, 0, 90])
    a = [0.0, 0.2, 0.27, 0.23, 0.15]
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 5)
        pin.forwardKinematics(model, data, q)
        T = np.eye(4)
        for i in range(5):
            # pinocchio's joint i+1 frame is DH frame i turned by q_{i+1}
            Tj = T @ np.array([[np.cos(q[i]), -np.sin(q[i]), 0, 0],
                               [np.sin(q[i]), np.cos(q[i]), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
            assert np.allclose(data.oMi[i + 1].homogeneous, Tj, atol=1e-12)
            T = T @ _dh(q[i], a[i], alpha[i])
        # the last link's COM sits at a_5 / 2 along x_5
        com = data.oMi[5].act(model.inertias[5].lever)
        assert np.allclose(com, (T @ [-a[4] / 2, 0, 0, 1])[:3], atol=1e-12)


def test_mk2_reading_urdfs_change_what_they_say():
    def model(name):
        return pin.buildModelFromUrdf(str(name))

    base = model(MK2_URDF)
    izz = model(SUITE / "robots" / "mk2_link1_izz_axis.urdf")
    # link 1 about the joint axis (z through its origin): Izz_com + m (0.1 m)^2 = 0.333
    I = izz.inertias[1]
    assert I.inertia[2, 2] + I.mass * (I.lever[0] ** 2 + I.lever[1] ** 2) == pytest.approx(0.333)
    sw = model(SUITE / "robots" / "mk2_link3_swapped.urdf")
    assert sw.inertias[3].inertia[0, 0] == pytest.approx(base.inertias[3].inertia[2, 2])
    assert sw.inertias[3].inertia[2, 2] == pytest.approx(base.inertias[3].inertia[0, 0])
    z10 = model(SUITE / "robots" / "mk2_link5_com_z10.urdf")
    x5 = model(SUITE / "robots" / "mk2_link5_com_x5.urdf")
    assert np.allclose(z10.inertias[5].lever, [0, 0, 0.1])
    assert np.allclose(x5.inertias[5].lever, [0.05, 0, 0])
    for variant in (izz, sw, z10, x5):  # everything else unchanged
        for j in range(1, 6):
            assert np.allclose(variant.jointPlacements[j].homogeneous,
                               base.jointPlacements[j].homogeneous)
            assert variant.inertias[j].mass == base.inertias[j].mass
