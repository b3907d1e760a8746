"""Joint ranges and speed limits: data, validation and the constraint Jacobians.

References: the URDF's own numbers (read with ElementTree, not Pinocchio) and central
differences of the constraint values through the fixed-step rollout.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

import tocopt
from tocopt.problem.constraints import ConstraintSet, JointRange, JointSpeed

from fixtures import MK2_URDF, TWO_LINK_URDF

UR5_Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
UR5_QF = UR5_Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def ur5():
    return tocopt.Robot.from_example_robot_data("ur5", friction=0.5)


def _urdf_limits(path):
    root = ET.parse(path).getroot()
    out = {}
    for j in root.iter("joint"):
        lim = j.find("limit")
        if j.get("type") == "revolute" and lim is not None:
            out[j.get("name")] = {k: float(v) for k, v in lim.attrib.items()}
    return out


def test_urdf_speed_limits_are_read(ur5):
    limits = _urdf_limits(ur5.urdf_path)
    for i, name in enumerate(ur5.joint_names):
        assert ur5.velocity_limit[i] == limits[name]["velocity"]
        assert ur5.position_lower[i] == limits[name]["lower"]
        assert ur5.position_upper[i] == limits[name]["upper"]


def test_overrides_and_record(ur5):
    r = tocopt.Robot.from_example_robot_data(
        "ur5", friction=0.5, velocity_limits=[2, 2, 2, 3, 3, np.inf],
        position_limits=([-1] * 6, [1.5] * 6))
    assert r.velocity_limit.tolist() == [2, 2, 2, 3, 3, np.inf]
    assert r.position_upper.tolist() == [1.5] * 6
    d = r.describe()
    assert d["velocity_limit"] == [2, 2, 2, 3, 3, None]
    assert d["position_lower"] == [-1] * 6


@pytest.mark.parametrize("bad, what", [
    ([2, 2, 0, 3, 3, 3], "'elbow_joint' = 0"),
    ([2, 2, 2, -1, 3, 3], "'wrist_1_joint' = -1"),
    ([2, 2, 2, 3, 3, np.nan], "'wrist_3_joint' = nan"),
    ([2, 2, 2], "must have 6 entries"),
])
def test_bad_speed_limits(bad, what):
    with pytest.raises(tocopt.InputError, match=what):
        tocopt.Robot.from_example_robot_data("ur5", velocity_limits=bad)


def test_bad_position_limits():
    with pytest.raises(tocopt.InputError, match="'shoulder_pan_joint'"):
        tocopt.Robot.from_example_robot_data("ur5", position_limits=([1] + [-1] * 5, [0] * 6))
    with pytest.raises(tocopt.InputError, match="pair"):
        tocopt.Robot.from_example_robot_data("ur5", position_limits=[0] * 6)


def test_missing_urdf_speed_is_no_limit(tmp_path):
    path = TWO_LINK_URDF
    # URDF parsers require the attribute; velocity="0" is the URDF way to say "none"
    text = path.read_text().replace(' velocity="100"', ' velocity="0"')
    p = tmp_path / "nospeed.urdf"
    p.write_text(text)
    r = tocopt.Robot.from_urdf(p)
    assert np.all(np.isinf(r.velocity_limit))
    assert JointSpeed.of(r) is None
    assert r.describe()["velocity_limit"] == [None, None]
    missing = tmp_path / "missing.urdf"
    missing.write_text(path.read_text().replace(' velocity="100"', "", 1))
    with pytest.raises(tocopt.InputError, match="joint 'shoulder' has no <limit velocity"):
        tocopt.Robot.from_urdf(missing)


def test_start_goal_outside_limits(ur5):
    with pytest.raises(tocopt.InputError, match="v0.*'shoulder_lift_joint'.*above its speed limit"):
        tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, v0=[0, 3.3, 0, 0, 0, 0])
    with pytest.raises(tocopt.InputError, match="vf.*'wrist_3_joint'"):
        tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, vf=[0, 0, 0, 0, 0, -3.5])
    # the old behaviour on request
    tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, v0=[0, 3.3, 0, 0, 0, 0], state_limits=False)
    narrow = tocopt.Robot.from_example_robot_data(
        "ur5", position_limits=([-1] * 6, [1.5] * 6))
    with pytest.raises(tocopt.InputError, match="qf\\[1\\].*'shoulder_lift_joint'.*outside"):
        tocopt.TimeOptimalProblem(narrow, [0, -1, 1.2, 0, 0, 0], [0, -2, 1.2, 0, 0, 0])
    with pytest.raises(tocopt.InputError, match="state_limits must be"):
        tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, state_limits="yes")


def test_goal_on_a_range_end_written_to_12_decimals():
    """A goal on a range end, as text rounds it (90 deg = 1.570796326795, 2e-13 rad beyond
    pi/2), is on the end; one 1e-6 rad beyond it is outside."""
    mk2 = tocopt.Robot.from_urdf(MK2_URDF, position_limits=(np.deg2rad([0, -90, 0, -90, -90]),
                                                            np.deg2rad([90, 0, 90, 90, 90])))
    goal = [1.570796326795, -1.570796326795, 1.570796326795, 0.0, 0.0]
    assert goal[0] > np.pi / 2
    tocopt.TimeOptimalProblem(mk2, np.zeros(5), goal, N=4)
    with pytest.raises(tocopt.InputError, match="qf\\[0\\].*outside"):
        tocopt.TimeOptimalProblem(mk2, np.zeros(5), [np.pi / 2 + 1e-6, *goal[1:]], N=4)


def test_constraint_jacobians_match_central_differences(ur5):
    """dg/dp at knots and at interior substep samples against central differences of
    the same samples' g through the substep rollout."""
    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=6)
    cs = ConstraintSet(problem.constraints())
    rng = np.random.default_rng(3)
    U = rng.uniform(-0.6, 0.6, (6, 6)) * problem.u_upper
    dt = 0.031
    cv = cs.evaluate(problem, U, dt)
    assert cv.S > 1

    cl = cs.linearize(problem, U, dt, cv, all_rows=True)
    interior = (cl.samples % cv.S) != 0
    assert interior.any() and (~interior).any()
    p = np.concatenate((U.ravel(), [dt]))
    S = cv.S

    def g_at(pp):
        Uq, t = pp[:-1].reshape(6, 6), pp[-1]
        # the same substep index: hold S fixed (the map is piecewise in S)
        from tocopt.model.integration import rollout
        X = rollout(problem.workspace().dynamics, np.array(problem.x0),
                    np.repeat(Uq, S, axis=0), t / S, 1)
        return cs.raw_values(X[cl.samples])[np.arange(cl.rows.size), cl.rows]

    G_fd = np.empty_like(cl.G)
    for i in range(p.size):
        h = 1e-6 * max(1.0, abs(p[i]))
        e = np.zeros_like(p)
        e[i] = h
        G_fd[:, i] = (g_at(p + e) - g_at(p - e)) / (2 * h)
    scale = np.abs(G_fd).max(axis=1, keepdims=True)
    # central differences at h = 1e-6: truncation and rounding ~1e-6 of a row's size
    assert np.max(np.abs(cl.G - G_fd) / scale) < 1e-5
    assert np.allclose(g_at(p), cl.g)


def test_substep_rollout_is_the_rollout(ur5):
    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=5)
    cs = ConstraintSet(problem.constraints())
    U = np.full((5, 6), 10.0)
    cv = cs.evaluate(problem, U, 0.02)
    assert np.array_equal(cv.X_sub[:: cv.S], problem.rollout(U, 0.02))


def test_kept_substep_jacobians_give_the_same_rows(ur5):
    """The substep Jacobians kept by the analytic linearisation and those of a separate
    substep linearisation give the same constraint rows (and the same substep states)."""
    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=4)
    cs = ConstraintSet(problem.constraints())
    rng = np.random.default_rng(5)
    U = rng.uniform(-0.5, 0.5, (4, 6)) * problem.u_upper
    keep = {}
    problem.linearize(U, 0.03, keep=keep)
    cv = cs.evaluate(problem, U, 0.03)
    assert np.allclose(keep["X_sub"], cv.X_sub, rtol=0, atol=1e-12)
    a = cs.linearize(problem, U, 0.03, cv, keep["G"], all_rows=True)
    b = cs.linearize(problem, U, 0.03, cv, None, all_rows=True)
    assert np.allclose(a.G, b.G, rtol=1e-9, atol=1e-12)


def test_integration_linearize_keeps_the_substeps_for_a_robot(ur5):
    """tocopt.model.integration.linearize with ``keep`` fills the same substep states as the
    problem's linearisation, and returns the same interval Jacobians as without it."""
    from tocopt.model import integration

    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=3)
    U = np.random.default_rng(2).uniform(-0.5, 0.5, (3, 6)) * problem.u_upper
    dyn, S = problem.workspace().dynamics, problem.substeps(0.03)
    keep = {}
    X, A, B, c = integration.linearize(dyn, np.array(problem.x0), U, 0.03, S, keep=keep)
    cv = ConstraintSet(problem.constraints()).evaluate(problem, U, 0.03)
    assert np.allclose(keep["X_sub"], cv.X_sub, rtol=0, atol=1e-12)
    assert keep["G"].shape == (3 * S, 12 + 6 + 1, 12 + 6 + 1)  # (x, u, dt)
    X2, A2, B2, c2 = integration.linearize(dyn, np.array(problem.x0), U, 0.03, S)
    assert all(np.array_equal(a, b) for a, b in ((X, X2), (A, A2), (B, B2), (c, c2)))


def test_rows_in_any_order_and_repeated_are_the_same_rows(ur5):
    """sample_jacobians on (substep, row) samples shuffled, repeated and with several rows
    at one substep gives, row by row, the rows of the whole working set (which the test
    above checks against central differences), and dx_N/dp the problem's own."""
    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=5)
    cs = ConstraintSet(problem.constraints())
    rng = np.random.default_rng(11)
    U = rng.uniform(-0.6, 0.6, (5, 6)) * problem.u_upper
    dt = 0.029
    cv = cs.evaluate(problem, U, dt)
    cl = cs.linearize(problem, U, dt, cv, all_rows=True)
    pick = rng.choice(cl.rows.size, size=60, replace=True)
    G, P = cs.sample_jacobians(problem, U, dt, cv.S, cl.samples[pick], cl.rows[pick],
                               final=True)
    assert np.allclose(G, cl.G[pick], rtol=1e-12, atol=1e-12 * np.abs(cl.G).max())
    S_ref = problem.final_state_jacobian(U, dt)[1]
    assert np.allclose(P, S_ref, rtol=1e-9, atol=1e-9 * np.abs(S_ref).max())
