"""Obstacles in the 3D replay: translucent shapes and a mark at the closest approach.

:func:`draw_obstacles` adds to any meshcat viewer (the live one or the recording behind
``replay.html``) every obstacle of the solution's scene, in translucent orange, and, when
the solution has a clearance report, two small red spheres at the witness points of the
closest approach joined by a red line, under ``/obstacles``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["draw_obstacles"]

OBSTACLE_COLOR = 0xF39C12
OBSTACLE_OPACITY = 0.35
CLOSEST_COLOR = 0xE74C3C


def _pose(obstacle) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(obstacle.rotation, float)
    T[:3, 3] = obstacle.xyz
    return T


def _geometry(obstacle):
    """The meshcat geometry and the extra transform that aligns it with coal's shape."""
    import meshcat.geometry as mg

    s = obstacle.size
    align = np.eye(4)
    if obstacle.shape == "box":
        return mg.Box(list(s)), align
    if obstacle.shape == "sphere":
        return mg.Sphere(s[0]), align
    if obstacle.shape in ("cylinder", "capsule"):
        # meshcat's cylinders have their axis along y, coal's along z
        align[:3, :3] = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
        length = s[1] + (2 * s[0] if obstacle.shape == "capsule" else 0.0)
        return mg.Cylinder(length, s[0]), align
    if obstacle.shape == "halfspace":
        # a 3 m x 3 m x 1 cm slab on the plane, on the solid side
        n, d = np.array(s[:3]), s[3]
        z = np.array([0.0, 0.0, 1.0])
        axis = np.cross(z, n)
        if np.linalg.norm(axis) < 1e-12:
            R = np.eye(3) if n[2] > 0 else np.diag([1.0, -1.0, -1.0])
        else:
            import pinocchio as pin

            angle = np.arccos(np.clip(n @ z, -1, 1))
            R = pin.AngleAxis(angle, axis / np.linalg.norm(axis)).matrix()
        align[:3, :3] = R
        align[:3, 3] = (d - 0.005) * n
        return mg.Box([3.0, 3.0, 0.01]), align
    pts = np.asarray(obstacle.geometry().points(), float)
    from scipy.spatial import ConvexHull

    hull = ConvexHull(pts)
    return mg.TriangularMeshGeometry(pts, hull.simplices), align


def draw_obstacles(viewer, solution) -> int:
    """Draw the solution's obstacles and closest approach into a meshcat ``viewer``.

    Returns the number of obstacles drawn (0 when the problem has no scene).
    """
    import meshcat.geometry as mg

    problem = solution.problem
    scene = getattr(problem, "scene", None)
    n = 0
    if scene is not None:
        material = mg.MeshLambertMaterial(color=OBSTACLE_COLOR, opacity=OBSTACLE_OPACITY,
                                          transparent=True)
        for ob in scene:
            geom, align = _geometry(ob)
            node = viewer["obstacles"][ob.name]
            node.set_object(geom, material)
            node.set_transform(_pose(ob) @ align)
            n += 1
    report = getattr(solution, "clearance", None)
    if report is not None:
        red = mg.MeshLambertMaterial(color=CLOSEST_COLOR)
        for i, p in enumerate((report.p1, report.p2)):
            T = np.eye(4)
            T[:3, 3] = p
            viewer["obstacles"]["closest"][f"p{i + 1}"].set_object(mg.Sphere(0.012), red)
            viewer["obstacles"]["closest"][f"p{i + 1}"].set_transform(T)
        line = np.array([report.p1, report.p2], float).T
        viewer["obstacles"]["closest"]["line"].set_object(
            mg.Line(mg.PointsGeometry(line), mg.LineBasicMaterial(color=CLOSEST_COLOR, linewidth=3)))
    return n


def clearance_profile(solution, kind=None, dense_points: int = 20):
    """(t (k,), minimum distance over the pairs at each t (k,) [m]) of a DOP853
    re-simulation; ``kind`` (a :class:`tocopt.problem.constraints.Clearance`) defaults to the
    problem's own."""
    kind = kind if kind is not None else solution.problem.clearance_constraint
    _, t, X = solution.problem.resimulate(solution.controls, solution.dt,
                                          dense_points=dense_points, rtol=1e-10, atol=1e-12)
    d = kind.clearance - kind.values(X, exact=True)
    return t, d.min(axis=1)


def plot_clearance(curves, clearance: float, *, figsize=(6.4, 3.6)):
    """A Figure of the minimum robot-obstacle distance [mm] against time [s].

    Parameters
    ----------
    curves : sequence of (label, t (k,), distance (k,) [m])
    clearance : float
        Drawn dashed [m].
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    ax = fig.subplots()
    for (label, t, d), style in zip(curves, ("-", "--", "-.")):
        ax.plot(t, 1000 * np.asarray(d), style, label=label)
    ax.axhline(1000 * clearance, color="k", ls=":", lw=1, label=f"clearance {1000 * clearance:g} mm")
    ax.axhline(0.0, color="0.6", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("closest distance to an obstacle [mm]")
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig
