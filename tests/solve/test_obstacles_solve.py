"""Solves with obstacles: a UR5 reaching over a box on its table, and an obstacle out of
reach.

Independent check: the motion is re-simulated with DOP853 (rtol 1e-10) at 20 points per
interval and every point is checked with Pinocchio's ``computeDistances`` on the URDF's
own collision meshes (coal's triangle-mesh queries, not the convex hulls the solver
uses; a hull contains its mesh, so the mesh distance is at least the solver's).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import tocopt
from tocopt.problem.scene import Obstacle, Scene

Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
QF = Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
SETTINGS = dict(max_iterations=150)


@pytest.fixture(scope="module")
def ur5():
    return tocopt.Robot.from_example_robot_data("ur5", friction=0.5)


@pytest.fixture(scope="module")
def free(ur5):
    """The move without obstacles (joint limits off: the torque-bounded optimum)."""
    problem = tocopt.TimeOptimalProblem(ur5, Q0, QF, N=10, state_limits=False)
    return tocopt.solve(problem, tocopt.SolverSettings(**SETTINGS))


def _mesh_distances(robot, scene, sol):
    """min over DOP853 samples of the distance of every moving robot mesh to every
    obstacle [m], with the time of the minimum."""
    gm = pin.GeometryModel()
    for go in robot.collision_model.geometryObjects:
        gm.addGeometryObject(pin.GeometryObject(go))
    n = gm.ngeoms
    for ob in scene:
        gm.addGeometryObject(pin.GeometryObject(ob.name, 0, 0, ob.placement(), ob.geometry()))
    for i in range(n):
        if robot.collision_model.geometryObjects[i].parentJoint > 0:
            for j in range(n, gm.ngeoms):
                gm.addCollisionPair(pin.CollisionPair(i, j))
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    _, t, X = sol.problem.resimulate(sol.controls, sol.dt, dense_points=20, rtol=1e-10, atol=1e-12)
    assert len(t) >= 20 * sol.problem.N
    best, when = np.inf, None
    for tk, x in zip(t, X):
        pin.computeDistances(robot.model, data, gm, gd, x[: robot.nq])
        d = min(r.min_distance for r in gd.distanceResults)
        if d < best:
            best, when = d, tk
    return best, when


def test_out_of_reach_obstacle_gives_the_unconstrained_result_exactly(ur5, free):
    """Its rows stay below -near (never in a QP, never violated): every step, line search
    and check sees the same numbers, so the iterates are the same bit for bit."""
    far = Scene([Obstacle.box("far", (0.3, 0.3, 0.3), xyz=(2.5, 0.0, 0.5))])
    problem = tocopt.TimeOptimalProblem(ur5, Q0, QF, N=10, state_limits=False, scene=far,
                                        clearance=0.02)
    sol = tocopt.solve(problem, tocopt.SolverSettings(**SETTINGS))
    assert free.converged and sol.converged
    assert sol.t_final == free.t_final
    np.testing.assert_array_equal(sol.controls, free.controls)
    assert sol.iterations == free.iterations
    assert sol.clearance.minimum > 1.5 and sol.clearance.bodies[1] == "far"


@pytest.mark.slow
def test_reaching_over_a_box_on_the_table(ur5, free):
    box = Scene([Obstacle.box("box", (0.25, 0.25, 0.3), xyz=(0.24, 0.14, 0.0))])
    clearance = 0.02
    # the unconstrained optimum dips the wrist into the box
    d_free, _ = _mesh_distances(ur5, box, free)
    assert d_free <= 1e-9  # the meshes touch or cross (coal reports 0 or less)
    problem = tocopt.TimeOptimalProblem(ur5, Q0, QF, N=10, state_limits=False, scene=box,
                                        clearance=clearance)
    sol = tocopt.solve(problem, tocopt.SolverSettings(**SETTINGS))
    print(f"\nfree t_f = {free.t_final:.6f} s (min distance {d_free:.4f} m); "
          f"constrained t_f = {sol.t_final:.6f} s, {sol.iterations} iterations; {sol.clearance.line()}")
    assert sol.converged, sol.message
    assert sol.t_final >= free.t_final
    d, when = _mesh_distances(ur5, box, sol)
    assert d >= clearance - 1e-4, (d, when)
    # the report: the minimum over the same dense motion (hulls: at most the mesh distance)
    rep = sol.clearance
    assert rep.within and clearance - 1e-4 <= rep.minimum <= d + 1e-9
    assert rep.bodies[1] == "box" and 0 < rep.time < sol.t_final
    assert np.linalg.norm(np.subtract(rep.p2, rep.p1)) == pytest.approx(rep.minimum, abs=1e-6)
    assert "minimum clearance" in sol.summary()


def test_self_collision_that_does_not_bind(ur5, free):
    """With self-collision at 1 cm the move's closest self pair stays 5 cm apart: the
    rows enter the QP (within `near`) but never bind, so t_f is the unconstrained one up
    to the stopping tolerance (inactive rows change the QP's rounding: 5.5e-9 s here),
    and the report names a self pair."""
    problem = tocopt.TimeOptimalProblem(ur5, Q0, QF, N=10, state_limits=False,
                                        self_collision=True, clearance=0.01)
    sol = tocopt.solve(problem, tocopt.SolverSettings(**SETTINGS))
    assert sol.converged
    assert abs(sol.t_final - free.t_final) <= 1e-7
    rep = sol.clearance
    assert rep.within and rep.minimum > 0.04
    names = {g.name for g in ur5.collision_model.geometryObjects}
    assert set(rep.bodies) <= names  # two robot bodies
