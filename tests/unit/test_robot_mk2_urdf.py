"""``robots/mk2.urdf`` against the paper's tables (Tables 1-3, read as in mk2.md).

References used
---------------
- Kinematics: Craig's modified DH chain
  ``T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i)``, computed
  here in plain numpy from Table 1, against Pinocchio's ``forwardKinematics`` (``data.oMi``)
  at random configurations.
- Inertial parameters: the numbers of Table 2 and the COM reading "centre of the link"
  (``a_i / 2`` along ``x_i``; link 5 on its joint axis), against ``model.inertias``; the
  whole-arm centre of mass and the gravity torque ``g(q) = -sum_j m_j J_j(q)^T g``
  rebuilt from the DH frames in numpy, against Pinocchio.
- Limits: Table 3 (15, 10, 5, 5, 5 N m; K = 0.5 N m s/rad).
- Link 1's lost Ixx/Iyy: the URDF rewritten with other values must give the same M(q)
  and forward dynamics (ABA) at random states; changing link 1's Izz, which does matter,
  must change them (so the comparison is able to see a difference).
"""

from __future__ import annotations

import re

import numpy as np
import pinocchio as pin
import pytest

import tocopt

# Table 1: (alpha_{i-1}, a_{i-1}, d_i) per row i = 1..5.
ALPHA = np.deg2rad([0.0, 90.0, 0.0, 0.0, 90.0])
A_PREV = np.array([0.0, 0.2, 0.27, 0.23, 0.15])
D = np.zeros(5)
# Table 2 and the COM reading.
MASS = np.array([2.0, 1.0, 0.5, 0.3, 0.1])
IXX_IYY_IZZ = {
    2: (0.0022, 0.0088, 0.0094),
    3: (0.0274, 0.0297, 0.0037),
    4: (0.0003, 0.0004, 0.0006),
    5: (0.0057, 0.0057, 0.0007),
}
IZZ1 = 0.333
COM = np.array([[0.1, 0, 0], [0.135, 0, 0], [0.115, 0, 0], [0.075, 0, 0], [0, 0, 0]])
GRAVITY = np.array([0.0, 0.0, -9.81])


def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    return T


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[0:2, 0:2] = [[c, -s], [s, c]]
    return T


def trans(x=0.0, z=0.0):
    T = np.eye(4)
    T[0, 3], T[2, 3] = x, z
    return T


def dh_frames(q):
    """World poses of DH frames 1..5 (4x4 each) by the modified DH convention."""
    T = np.eye(4)
    out = []
    for i in range(5):
        T = T @ rot_x(ALPHA[i]) @ trans(x=A_PREV[i]) @ rot_z(q[i]) @ trans(z=D[i])
        out.append(T.copy())
    return out


def test_forward_kinematics_matches_modified_dh(mk2):
    model = mk2.model
    data = model.createData()
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, size=(20, 5)):
        pin.forwardKinematics(model, data, q)
        for i, T in enumerate(dh_frames(q), start=1):
            # The URDF writes pi/2 with 12 digits: agreement to ~1e-11 is exact.
            np.testing.assert_allclose(data.oMi[i].rotation, T[:3, :3], atol=1e-9)
            np.testing.assert_allclose(data.oMi[i].translation, T[:3, 3], atol=1e-9)


def test_stretched_out_horizontally_at_zero(mk2):
    # mk2.md: at q = 0 the arm is stretched out horizontally, joint 1 vertical.
    data = mk2.model.createData()
    pin.forwardKinematics(mk2.model, data, np.zeros(5))
    tip = data.oMi[5].translation
    np.testing.assert_allclose(tip, [0.2 + 0.27 + 0.23 + 0.15, 0, 0], atol=1e-9)
    np.testing.assert_allclose(data.oMi[1].rotation[:, 2], [0, 0, 1], atol=1e-12)


def test_joint_names_and_types(mk2):
    assert mk2.joint_names == [f"joint{i}" for i in range(1, 6)]
    assert all(mk2.model.joints[j].shortname() == "JointModelRZ" for j in range(1, 6))


def test_inertial_parameters_match_tables(mk2):
    for i in range(1, 6):
        inertia = mk2.model.inertias[i]
        assert inertia.mass == pytest.approx(MASS[i - 1], abs=1e-12)
        np.testing.assert_allclose(inertia.lever, COM[i - 1], atol=1e-12)
        I = inertia.inertia  # about the COM, in the link (DH) frame
        if i == 1:
            # Only Izz is known; Ixx/Iyy must be physical (triangle inequality).
            assert I[2, 2] == pytest.approx(IZZ1, abs=1e-12)
            ixx, iyy, izz = np.diag(I)
            assert ixx + iyy >= izz and ixx + izz >= iyy and iyy + izz >= ixx
            np.testing.assert_allclose(I - np.diag(np.diag(I)), 0, atol=1e-15)
        else:
            np.testing.assert_allclose(I, np.diag(IXX_IYY_IZZ[i]), atol=1e-12)


def test_gravity_along_minus_z(mk2):
    np.testing.assert_allclose(mk2.model.gravity.linear, GRAVITY, atol=1e-12)


def test_centre_of_mass_and_gravity_torque_from_dh(mk2):
    # Rebuild the COM and g(q) = -sum_j m_j (dp_j/dq)^T g from the DH frames: for a
    # revolute joint k with axis z_k through o_k, dp_j/dq_k = z_k x (p_j - o_k), k <= j.
    model = mk2.model
    data = model.createData()
    rng = np.random.default_rng(2)
    for q in rng.uniform(-np.pi, np.pi, size=(10, 5)):
        frames = dh_frames(q)
        p = np.array([T[:3, :3] @ COM[j] + T[:3, 3] for j, T in enumerate(frames)])
        com = MASS @ p / MASS.sum()
        np.testing.assert_allclose(pin.centerOfMass(model, data, q), com, atol=1e-10)
        g = np.zeros(5)
        for k, Tk in enumerate(frames):
            z, o = Tk[:3, 2], Tk[:3, 3]
            for j in range(k, 5):
                g[k] -= MASS[j] * np.cross(z, p[j] - o) @ GRAVITY
        np.testing.assert_allclose(mk2.gravity_torque(q), g, atol=1e-9)


def test_limits_and_friction_match_table_3(mk2):
    np.testing.assert_array_equal(mk2.torque_upper, [15, 10, 5, 5, 5])
    np.testing.assert_array_equal(mk2.torque_lower, [-15, -10, -5, -5, -5])
    np.testing.assert_array_equal(mk2.model.effortLimit, [15, 10, 5, 5, 5])
    np.testing.assert_array_equal(mk2.friction, [0.5] * 5)
    np.testing.assert_array_equal(mk2.model.damping, [0.5] * 5)


def _rewrite_link1_inertia(text: str, **values: float) -> str:
    """Replace attributes of link 1's <inertia> element."""
    start = text.index('<link name="link1">')
    end = text.index("</link>", start)
    block = text[start:end]
    for key, value in values.items():
        block, count = re.subn(rf'{key}="[^"]*"', f'{key}="{value}"', block)
        assert count == 1, key
    return text[:start] + block + text[end:]


def _dynamics_at_random_states(robot, seed=3, count=10):
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(seed)
    masses, accelerations = [], []
    for _ in range(count):
        q = rng.uniform(-np.pi, np.pi, 5)
        v = rng.uniform(-5, 5, 5)
        u = rng.uniform(-1, 1, 5) * robot.torque_upper
        masses.append(robot.mass_matrix(q))
        accelerations.append(pin.aba(model, data, q, v, u - robot.friction * v).copy())
    return np.array(masses), np.array(accelerations)


@pytest.mark.parametrize("ixx, iyy", [(0.2, 0.3), (0.5, 0.4), (0.1665, 0.1665)])
def test_lost_link1_inertias_do_not_matter(mk2, mk2_urdf, tmp_path, ixx, iyy):
    # Link 1 turns only about z_1 = z_0 and carries no other joint's motion, so Ixx/Iyy
    # about its COM never enter M(q) or the forward dynamics.
    other = tmp_path / "mk2_other_inertia.urdf"
    other.write_text(_rewrite_link1_inertia(mk2_urdf.read_text(), ixx=ixx, iyy=iyy))
    robot = tocopt.Robot.from_urdf(other)
    assert robot.model.inertias[1].inertia[0, 0] == pytest.approx(ixx)
    M_ref, a_ref = _dynamics_at_random_states(mk2)
    M_new, a_new = _dynamics_at_random_states(robot)
    np.testing.assert_allclose(M_new, M_ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(a_new, a_ref, rtol=1e-10, atol=1e-10)


def test_link1_izz_does_matter(mk2, mk2_urdf, tmp_path):
    # Control for the test above: the comparison must see a change of Izz of link 1.
    other = tmp_path / "mk2_other_izz.urdf"
    other.write_text(_rewrite_link1_inertia(mk2_urdf.read_text(), izz=0.5))
    robot = tocopt.Robot.from_urdf(other)
    M_ref, _ = _dynamics_at_random_states(mk2)
    M_new, _ = _dynamics_at_random_states(robot)
    # M_11 grows by exactly the change of Izz (the joint-1 axis is parallel to z of link 1).
    np.testing.assert_allclose(M_new[:, 0, 0] - M_ref[:, 0, 0], 0.5 - IZZ1, rtol=1e-10)
