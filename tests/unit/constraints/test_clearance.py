"""The clearance constraint: distances, their Jacobians, pairs, broad phase, and the
problem-level checks (start or goal in collision).

References: central differences of coal's distances (no Jacobian involved) for the
Jacobians; closed-form sphere distances for the values; the URDF and SRDF read with
ElementTree for the pair lists.
"""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tocopt

from fixtures import ROOT
from tocopt.problem.constraints import Clearance, ConstraintSet
from tocopt.problem.scene import Obstacle, Scene

EXAMPLES = ROOT / "examples"
UR5_Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
UR5_QF = UR5_Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
# a configuration with the wrist near the obstacles below, and no symmetry
Q = np.array([0.3, -1.2, 1.4, -1.0, -1.3, 0.2])


@pytest.fixture(scope="module")
def ur5():
    return tocopt.Robot.from_example_robot_data("ur5", friction=0.5)


def _central(kind, x, h=1e-4):
    # h: GJK's distances are exact to ~1e-10 m here, the truncation error is O(h^2)
    n = x.size
    J = np.zeros((kind.rows, n))
    for i in range(n):
        e = np.zeros(n)
        e[i] = h
        J[:, i] = (kind.values((x + e)[None], exact=True)[0]
                   - kind.values((x - e)[None], exact=True)[0]) / (2 * h)
    return J


@pytest.mark.parametrize("obstacle", [
    Obstacle.box("box", (0.2, 0.2, 0.2), xyz=(0.45, 0.25, 0.55), rpy=(0.1, 0.2, 0.3)),
    Obstacle.sphere("ball", 0.08, xyz=(0.2, 0.35, 0.5)),
    Obstacle.from_mesh("cube", EXAMPLES / "fixture.obj", xyz=(0.35, 0.0, 0.3), rpy=(0.3, 0, 0.5)),
    Obstacle.cylinder("pillar", 0.04, 1.0, xyz=(0.5, 0.33, 0.5)),
], ids=["box", "sphere", "mesh", "cylinder"])
def test_jacobian_against_central_differences(ur5, obstacle):
    kind = Clearance(ur5, Scene([obstacle]), clearance=0.02)
    x = np.concatenate((Q, np.zeros(6)))
    g = kind.values(x[None], exact=True)[0]
    J = kind.state_jacobian(x[None])[0]
    Jn = _central(kind, x)
    active = g > -kind.near
    assert active.sum() >= 1  # the pose puts a body within reach of the obstacle
    np.testing.assert_allclose(J[active], Jn[active], atol=1e-5)
    assert np.all(J[:, :, 6:] == 0) if J.ndim == 3 else np.all(J[:, 6:] == 0)  # no v dependence


def test_self_collision_jacobian_both_bodies_move(ur5):
    kind = Clearance(ur5, None, clearance=0.02, self_collision=True)
    x = np.concatenate((Q, np.zeros(6)))
    g = kind.values(x[None], exact=True)[0]
    J = kind.state_jacobian(x[None])[0]
    Jn = _central(kind, x)
    active = g > -kind.near
    moving = [r for r in np.flatnonzero(active)
              if kind._joint[kind.pairs[r, 0]] > 0 and kind._joint[kind.pairs[r, 1]] > 0]
    assert moving, "no self pair with two moving bodies near at this pose"
    np.testing.assert_allclose(J[active], Jn[active], atol=1e-5)


def test_penetration_is_negative_and_differentiable(ur5):
    # a sphere pushed 1 cm into the forearm along coal's normal: the signed distance
    # (EPA) is -1 cm and still differentiable
    probe = Clearance(ur5, Scene([Obstacle.sphere("in", 0.05, xyz=(0.45, 0.3, 0.55))]))
    r = probe.labels.index("clearance forearm_link_0 - in")
    pd = probe.pair_distances(Q)[r]
    assert pd.distance > 0
    centre = np.array([0.45, 0.3, 0.55]) - (pd.distance + 0.01) * pd.normal
    kind = Clearance(ur5, Scene([Obstacle.sphere("in", 0.05, xyz=centre)]), clearance=0.0)
    x = np.concatenate((Q, np.zeros(6)))
    g = kind.values(x[None], exact=True)[0]
    assert g[r] == pytest.approx(0.01, abs=1e-6)
    J = kind.state_jacobian(x[None])[0]
    np.testing.assert_allclose(J[r], _central(kind, x)[r], atol=1e-5)


def test_distance_to_a_sphere_against_closed_form(ur5):
    """A sphere obstacle against a sphere robot body: ``|c1 - c2| - r1 - r2``."""
    ee = ur5.collision_model.geometryObjects[-1]
    assert ee.name == "ee_link_0"
    kind = Clearance(ur5, Scene([Obstacle.sphere("s", 0.1, xyz=(0.8, 0.4, 0.3))]), clearance=0.0)
    data = ur5.model.createData()
    gdata = pin.GeometryData(ur5.collision_model)
    pin.updateGeometryPlacements(ur5.model, data, ur5.collision_model, gdata, Q)
    # the ee box's distance to the sphere: the box's closest point, clipped in its frame
    M = gdata.oMg[ur5.collision_model.ngeoms - 1]
    half = np.array(ee.geometry.halfSide)
    local = M.actInv(np.array([0.8, 0.4, 0.3]))
    closest = np.clip(local, -half, half)
    d_ref = np.linalg.norm(local - closest) - 0.1
    g = kind.values(np.concatenate((Q, np.zeros(6)))[None], exact=True)[0]
    r = kind.labels.index("clearance ee_link_0 - s")
    assert -g[r] == pytest.approx(d_ref, abs=1e-9)


def test_pairs_exclude_adjacent_and_srdf(ur5):
    kind = Clearance(ur5, None, self_collision=True)
    names = {g.name: g.parentJoint for g in ur5.collision_model.geometryObjects}
    parents = ur5.model.parents
    for a, b in kind.pairs:
        ja, jb = names[kind.body_names[a]], names[kind.body_names[b]]
        assert ja != jb and parents[ja] != jb and parents[jb] != ja
    srdf = Path(ur5.urdf_path).parents[1] / "srdf" / "ur5.srdf"
    with_srdf = Clearance(ur5, None, self_collision=True, srdf=srdf)
    disabled = {tuple(sorted((d.get("link1"), d.get("link2"))))
                for d in ET.parse(srdf).getroot().iter("disable_collisions")}
    link = lambda n: n.rsplit("_", 1)[0]  # noqa: E731 - geometry "forearm_link_0" of link "forearm_link"
    left = {tuple(sorted((link(with_srdf.body_names[a]), link(with_srdf.body_names[b]))))
            for a, b in with_srdf.pairs}
    assert not (left & disabled)
    assert with_srdf.rows == kind.rows - with_srdf.excluded["srdf"] > 0


def test_broad_phase_keeps_the_working_set(ur5):
    """Culled rows are below -near: the QP's rows and the violation are those of the
    exact distances."""
    kind = Clearance(ur5, Scene.from_file(EXAMPLES / "cell.yaml"), clearance=0.02,
                     self_collision=True)
    rng = np.random.default_rng(0)
    X = np.concatenate((UR5_Q0 + rng.uniform(-1, 1, (30, 6)), np.zeros((30, 6))), axis=1)
    kind.broad_phase = True
    culled = kind.values(X)
    exact = kind.values(X, exact=True)
    assert kind.counts["culled"] > 0
    near = exact > -kind.near
    np.testing.assert_array_equal(culled > -kind.near, near)
    np.testing.assert_allclose(culled[near], exact[near], atol=1e-9)  # GJK warm starts differ
    assert np.all(culled >= exact - 1e-9)  # the sphere bound is conservative


def test_start_or_goal_in_collision(ur5):
    data = ur5.model.createData()
    pin.forwardKinematics(ur5.model, data, UR5_QF)
    wrist = data.oMi[5].translation
    scene = Scene([Obstacle.sphere("ball", 0.05, xyz=wrist)])
    with pytest.raises(tocopt.InfeasibleProblemError, match=r"goal qf is in collision: .* and ball overlap by"):
        tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10, scene=scene)
    with pytest.raises(tocopt.InfeasibleProblemError, match=r"start q0 is in collision"):
        tocopt.TimeOptimalProblem(ur5, UR5_QF, UR5_Q0, N=10, scene=scene)
    near = Scene([Obstacle.sphere("ball", 0.05, xyz=wrist + np.array([0, 0, 0.3]))])
    d = min(p.distance for p in Clearance(ur5, near).pair_distances(UR5_QF))
    assert 0 < d < 0.5
    with pytest.raises(tocopt.InfeasibleProblemError, match="closer than the clearance"):
        tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10, scene=near, clearance=d + 0.01)


def test_problem_arguments_are_checked(ur5):
    scene = Scene([Obstacle.sphere("far", 0.1, xyz=(3, 3, 3))])
    for kwargs, words in [
        (dict(scene=scene, clearance=-0.01), "clearance must be >= 0"),
        (dict(scene=scene, self_collision="yes"), "self_collision must be True or False"),
        (dict(scene=42), "scene must be a tocopt.Scene"),
        (dict(self_collision=True, srdf="/nonexistent.srdf"), "srdf file not found"),
        (dict(scene=scene, clearance=float("nan")), "clearance"),
    ]:
        with pytest.raises(tocopt.InputError, match=words):
            tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10, **kwargs)
    # clearance without a scene or self-collision has nothing to act on
    assert [k.name for k in tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10,
                                                      clearance=0.02).constraints()] == ["joint range", "joint speed"]
    p = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=10, scene=str(EXAMPLES / "cell.yaml"),
                                  clearance=0.02, self_collision=True)
    kinds = [k.name for k in p.constraints()]
    assert kinds == ["joint range", "joint speed", "clearance"]
    assert p.replace(N=12).constraints()[-1].rows == p.constraints()[-1].rows
    assert p.describe()["scene"]["obstacles"][0]["name"] == "pillar"


def test_constraint_set_chains_clearance_jacobians(ur5):
    """dg/dp of the clearance rows through the substep rollout, against central
    differences of the rows' values over the decision vector."""
    pr = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=4, state_limits=False,
                                   scene=Scene([Obstacle.cylinder("pillar", 0.04, 1.2, xyz=(0.42, 0.33, 0.6))]),
                                   clearance=0.02)
    cs = ConstraintSet(pr.constraints())
    rng = np.random.default_rng(1)
    U = rng.uniform(-0.3, 0.3, (4, 6)) * pr.u_upper
    dt = 0.0613  # not where the substep count changes (0.06 = 12 x 0.005)
    cv = cs.evaluate(pr, U, dt)
    lin = cs.linearize(pr, U, dt, cv)
    assert lin.G.shape[0] > 0
    p0 = np.concatenate((U.ravel(), [dt]))
    h = 1e-5
    for col in [0, 7, 13, 23, 24]:
        e = np.zeros_like(p0)
        e[col] = h
        vals = []
        for s in (1, -1):
            p = p0 + s * e
            cvp = cs.evaluate(pr, p[:-1].reshape(4, 6), p[-1])
            vals.append(cvp.values[lin.samples, lin.rows])
        fd = (vals[0] - vals[1]) / (2 * h)
        np.testing.assert_allclose(lin.G[:, col], fd, atol=1e-4 * max(1e-3, np.abs(fd).max()))
