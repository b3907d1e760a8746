"""Clearance: ``d_ab(q) >= clearance`` [m] between robot bodies and obstacles, and between
pairs of the robot's own bodies, over the whole motion.

One row per pair, ``g = clearance - d(q)``, with ``d`` the signed distance (negative:
penetration depth) from coal between the two convex shapes, and

    dd/dq = n^T (J_p2(q) - J_p1(q))

where ``p1``, ``p2`` are coal's witness points on the two shapes, ``n`` the unit normal
from shape 1 to shape 2 and ``J_p`` the Jacobian of the velocity of the body point that
sits at ``p`` (Pinocchio joint Jacobian in LOCAL_WORLD_ALIGNED, shifted from the joint
origin to ``p``): the envelope theorem, as in Pinocchio's and Crocoddyl's collision
residuals. Obstacles are fixed (``J_p2 = 0``).

Shapes. The robot's bodies are the URDF's ``<collision>`` shapes (``Robot.collision_model``);
mesh bodies are replaced by their convex hulls (distances to a hull are signed, by coal's
GJK/EPA, and cost ~5 us against ~90 us for the triangle mesh; a hull contains its mesh, so
a clearance held by the hull holds for the mesh). Scene meshes are hulls too
(:mod:`tocopt.problem.scene`).

Pairs. Robot-obstacle: every body that moves (bodies fixed to the base are mounted on
the cell and their distance does not depend on q). Self-collision: every pair of bodies
on different joints that are not adjacent (parent and child joint), minus the pairs an
SRDF disables (``pinocchio.removeCollisionPairs``).

Broad phase. Every shape has a bounding sphere (centre and radius of its local AABB, from
coal). With ``broad_phase = True``, for a pair whose spheres are farther apart than
``clearance + cull`` the exact query is skipped and the row's value is the sphere bound
``clearance - (|c_a - c_b| - r_a - r_b)``, a conservative value (the spheres' gap never
exceeds the shapes' distance) below ``-cull``: such a row is neither in the QP's working
set nor violated, so the solve is the same. It is off for the values (one C++ call over
every pair is faster, see ``broad_phase``) and always on for the Jacobians (rows whose
spheres are farther than ``clearance + 2 cull`` get none).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from tocopt.errors import InfeasibleProblemError, InputError
from tocopt.problem.constraints.base import PathConstraint

__all__ = ["Clearance", "ClearanceReport", "clearance_report", "PairDistance"]

_HULLS: dict = {}


def _convex(geom, key):
    """The convex hull of a coal BVH mesh (cached per mesh file and scale), or the shape."""
    import coal

    if not isinstance(geom, coal.BVHModelBase):
        return geom
    hit = _HULLS.get(key)
    if hit is None:
        geom.buildConvexHull(True, "Qt")
        hit = geom.convex
        hit.computeLocalAABB()
        _HULLS[key] = hit
    return hit


@dataclass(frozen=True)
class PairDistance:
    """One pair's distance at one configuration: ``distance`` [m] (signed), witness
    points ``p1`` on body ``a`` and ``p2`` on body ``b`` (world frame, (3,) each) and the
    unit ``normal`` from a to b."""

    a: str
    b: str
    distance: float
    p1: np.ndarray
    p2: np.ndarray
    normal: np.ndarray


class Clearance(PathConstraint):
    """Rows ``clearance - d_ab(q) <= 0`` [m], one per collision pair (state ``x = [q, v]``).

    Parameters
    ----------
    robot : tocopt.Robot
        With ``collision_model`` (the URDF's ``<collision>`` shapes; a URDF without any
        uses its ``<visual>`` shapes).
    scene : tocopt.Scene or None
        Fixed obstacles.
    clearance : float
        Smallest allowed distance [m], >= 0.
    self_collision : bool
        Also hold the robot's non-adjacent body pairs apart.
    srdf : str or None
        An SRDF whose ``<disable_collisions>`` pairs are left out.
    tolerance : float
        Largest accepted shortfall in the DOP853 check [m] (1e-4).
    near : float
        A row whose interval peak has ``d < clearance + near`` [m] enters the QP's
        working set there (see :mod:`tocopt.problem.constraints.base`).
    tight : float
        ... and at every substep with ``d < clearance + tight`` [m].
    """

    name = "clearance"

    def __init__(self, robot, scene=None, clearance: float = 0.0, self_collision: bool = False,
                 srdf=None, tolerance: float = 1e-4, near: float = 0.05, tight: float = 0.0) -> None:
        import coal
        import pinocchio as pin

        shapes = robot.collision_model
        if shapes is None:
            # a URDF without <collision> tags: its <visual> shapes stand in (the MK2's
            # cylinders and boxes are both)
            shapes = getattr(robot, "visual_model", None)
        if shapes is None or not shapes.ngeoms:
            raise InputError(
                f"robot {robot.name!r} has no <collision> (nor <visual>) shapes in its URDF; "
                "clearance and self-collision need them"
            )
        self.model = robot.model
        self.m = robot.nq
        self.clearance = float(clearance)
        gm = pin.GeometryModel()
        for go in shapes.geometryObjects:
            g = pin.GeometryObject(go)
            key = (go.meshPath, tuple(np.asarray(go.meshScale, float).round(12)))
            g.geometry = _convex(go.geometry, key)
            g.geometry.computeLocalAABB()
            gm.addGeometryObject(g)
        n_robot = gm.ngeoms
        self.obstacles = tuple(scene) if scene is not None else ()
        for ob in self.obstacles:
            geom = ob.geometry()
            geom.computeLocalAABB()
            gm.addGeometryObject(pin.GeometryObject(f"obstacle:{ob.name}", 0, 0, ob.placement(), geom))
        self.geometry_model = gm
        self.n_robot = n_robot
        names = [g.name for g in gm.geometryObjects]
        self.body_names = [g.name for g in gm.geometryObjects[:n_robot]] + [o.name for o in self.obstacles]
        joint = np.array([g.parentJoint for g in gm.geometryObjects])
        self._joint = joint

        pairs: list[tuple[int, int]] = []
        self.excluded = {"fixed to the base": 0, "adjacent or same joint": 0, "srdf": 0}
        for j in range(len(self.obstacles)):
            ib = n_robot + j
            for ia in range(n_robot):
                if joint[ia] == 0:
                    self.excluded["fixed to the base"] += 1
                    continue
                pairs.append((ia, ib))
        if self_collision:
            parents = self.model.parents
            allowed = set()
            for ia in range(n_robot):
                for ib in range(ia + 1, n_robot):
                    ja, jb = int(joint[ia]), int(joint[ib])
                    if ja == jb or parents[ja] == jb or parents[jb] == ja:
                        self.excluded["adjacent or same joint"] += 1
                        continue
                    allowed.add((ia, ib))
            if srdf is not None:
                # pinocchio reads the SRDF's disabled pairs on a geometry model holding
                # every robot pair, and removes them
                sub = pin.GeometryModel()
                for go in shapes.geometryObjects:
                    sub.addGeometryObject(pin.GeometryObject(go))
                sub.addAllCollisionPairs()
                before = {(cp.first, cp.second) for cp in sub.collisionPairs}
                try:
                    pin.removeCollisionPairs(self.model, sub, str(srdf), False)
                except Exception as exc:  # Pinocchio raises on unreadable SRDFs
                    raise InputError(f"{srdf}: cannot read this SRDF ({exc})") from None
                after = {(cp.first, cp.second) for cp in sub.collisionPairs}
                removed = before - after
                n_allowed = len(allowed)
                allowed -= {tuple(sorted(p)) for p in removed}
                self.excluded["srdf"] = n_allowed - len(allowed)
            pairs.extend(sorted(allowed))
        self.pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        self.rows = int(self.pairs.shape[0])
        self.labels = [f"clearance {self.body_names[a]} - {self.body_names[b]}" for a, b in self.pairs]
        self.joints = np.full(self.rows, -1, dtype=int)
        self.tolerance = np.full(self.rows, float(tolerance))
        self.near = np.full(self.rows, float(near))
        self.tight = np.full(self.rows, float(tight))
        self.cull = float(near)

        # bounding spheres: centre (in the parent joint's frame) and radius of each
        # shape's local AABB; halfspaces are bounded by their plane instead
        for a, b in self.pairs:
            gm.addCollisionPair(pin.CollisionPair(int(a), int(b)))
        ng = gm.ngeoms
        self._centre = np.zeros((ng, 3))
        self._radius = np.zeros(ng)
        self._plane: dict[int, tuple] = {}
        for i, go in enumerate(gm.geometryObjects):
            g = go.geometry
            M = go.placement
            if isinstance(g, coal.Halfspace):
                n = M.rotation @ np.array(g.n, float)
                self._plane[i] = (n, float(g.d) + n @ M.translation)  # fixed: world frame
                continue
            self._centre[i] = M.rotation @ np.array(g.aabb_center, float) + M.translation
            self._radius[i] = float(g.aabb_radius)
        self._joints_used = np.unique(joint[joint > 0])
        self._halfpairs = [r for r in range(self.rows) if int(self.pairs[r, 1]) in self._plane]
        #: counters of the distance queries: pairs asked, pairs the sphere bound answered
        self.counts = {"pairs": 0, "culled": 0, "states": 0}
        #: skip the exact query of pairs whose bounding spheres are farther apart than
        #: clearance + cull. Off by default: measured (benchmarks/obstacles.py), one
        #: Pinocchio computeDistances over every pair (C++) is 1.5x-2x (51 pairs) and
        #: 2x-4x (7 pairs) faster than the spheres in numpy plus one call per kept pair
        self.broad_phase = False
        self._local = threading.local()

    # ------------------------------------------------------------------ scratch
    def _ws(self):
        ws = getattr(self._local, "ws", None)
        if ws is None:
            import coal
            import pinocchio as pin

            gdata = pin.GeometryData(self.geometry_model)
            for req in gdata.distanceRequests:
                req.enable_signed_distance = True
                # GJK stopped on the duality gap in metres: curved shapes (cylinders,
                # capsules) otherwise stop ~1e-7 m short, too coarse for the Jacobian
                # checks and for a 1e-4 m acceptance
                req.gjk_convergence_criterion = coal.GJKConvergenceCriterion.DualityGap
                req.gjk_convergence_criterion_type = coal.GJKConvergenceCriterionType.Absolute
                req.gjk_tolerance = 1e-10
                req.gjk_max_iterations = 1000
                req.epa_tolerance = 1e-10
            ws = (self.model.createData(), gdata)
            self._local.ws = ws
        return ws

    def _fk(self, q, with_jacobians=False):
        """Kinematics at q and every shape's placement (in the workspace's GeometryData)."""
        import pinocchio as pin

        data, gdata = self._ws()
        if with_jacobians:
            pin.computeJointJacobians(self.model, data, q)
        else:
            pin.forwardKinematics(self.model, data, q)
        pin.updateGeometryPlacements(self.model, data, self.geometry_model, gdata)
        return data, gdata

    def _bounds(self, data):
        """Lower bounds on every pair's distance [m] from the bounding spheres (planes)."""
        nj = self.model.njoints
        R = np.empty((nj, 3, 3))
        t = np.empty((nj, 3))
        R[0], t[0] = np.eye(3), 0.0
        for j in self._joints_used:
            M = data.oMi[int(j)]
            R[j], t[j] = M.rotation, M.translation
        J = self._joint
        c = np.einsum("gij,gj->gi", R[J], self._centre) + t[J]
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        lb = np.linalg.norm(c[a] - c[b], axis=1) - self._radius[a] - self._radius[b]
        for r in self._halfpairs:
            n, off = self._plane[int(b[r])]
            lb[r] = n @ c[a[r]] - off - self._radius[a[r]]
        return lb

    def _distance(self, r, gdata):
        """Exact signed distance of pair r at the placements in gdata, and coal's result."""
        import pinocchio as pin

        pin.computeDistance(self.geometry_model, gdata, int(r))
        res = gdata.distanceResults[int(r)]
        return float(res.min_distance), res

    # ------------------------------------------------------------------ the kind
    def values(self, X, exact: bool = False):
        """g at states X (k, n): shape (k, rows) [m]; ``exact``: no sphere bounds."""
        import pinocchio as pin

        X = np.atleast_2d(X)
        out = np.empty((X.shape[0], self.rows))
        model, gm = self.model, self.geometry_model
        cull = self.broad_phase and not exact
        for k, x in enumerate(X):
            q = x[: self.m]
            if not cull:
                data, gdata = self._ws()
                pin.computeDistances(model, data, gm, gdata, q)
                out[k] = self.clearance - np.array([r.min_distance for r in gdata.distanceResults])
                self.counts["pairs"] += self.rows
                self.counts["states"] += 1
                continue
            data, gdata = self._fk(q)
            lb = self._bounds(data)
            far = lb > self.clearance + self.cull
            out[k] = self.clearance - lb
            for r in np.flatnonzero(~far):
                pin.computeDistance(gm, gdata, int(r))
                out[k, r] = self.clearance - gdata.distanceResults[int(r)].min_distance
            self.counts["pairs"] += self.rows
            self.counts["culled"] += int(far.sum())
            self.counts["states"] += 1
        return out

    def state_jacobian(self, X):
        """dg/dx at states X (k, n): shape (k, rows, n); rows the broad phase culls
        (bounding spheres farther apart than ``clearance + 2 near``) are left zero: they
        are far from binding, and the QP reads them only as a peak's neighbours."""
        import pinocchio as pin

        X = np.atleast_2d(X)
        J = np.zeros((X.shape[0], self.rows, X.shape[1]))
        LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k, x in enumerate(X):
            data, gdata = self._fk(x[: self.m], with_jacobians=True)
            lb = self._bounds(data)
            cache: dict[int, np.ndarray] = {}
            for r in np.flatnonzero(lb <= self.clearance + 2 * self.cull):
                d, res = self._distance(r, gdata)
                n = np.array(res.normal, float)
                p = (np.array(res.getNearestPoint1(), float), np.array(res.getNearestPoint2(), float))
                dd = np.zeros(self.m)
                for side, sign in ((0, -1.0), (1, 1.0)):
                    j = int(self._joint[self.pairs[r, side]])
                    if j == 0:
                        continue  # fixed to the base: the point does not move
                    Jj = cache.get(j)
                    if Jj is None:
                        Jj = cache[j] = pin.getJointJacobian(self.model, data, j, LWA)
                    o = data.oMi[j].translation
                    Jp = Jj[:3] - _skew(p[side] - o) @ Jj[3:]
                    dd += sign * (n @ Jp)
                J[k, r, : self.m] = -dd
        return J

    # ------------------------------------------------------------------ queries
    def pair_distances(self, q) -> list[PairDistance]:
        """Exact distance of every pair at configuration q (m,), no culling."""
        _, gdata = self._fk(np.asarray(q, float))
        out = []
        for r in range(self.rows):
            d, res = self._distance(r, gdata)
            a, b = self.pairs[r]
            out.append(PairDistance(self.body_names[a], self.body_names[b], d,
                                    np.array(res.getNearestPoint1(), float),
                                    np.array(res.getNearestPoint2(), float),
                                    np.array(res.normal, float)))
        return out

    def check_state(self, q, label: str) -> None:
        """InfeasibleProblemError if configuration q is in collision or closer than the
        clearance (by more than the tolerance) for some pair."""
        worst = None
        for pd in self.pair_distances(q):
            if pd.distance < self.clearance - self.tolerance[0] and (worst is None or pd.distance < worst.distance):
                worst = pd
        if worst is None:
            return
        if worst.distance < 0:
            what = f"is in collision: {worst.a} and {worst.b} overlap by {-worst.distance:.4g} m"
        else:
            what = (f"is closer than the clearance {self.clearance:g} m: {worst.a} and {worst.b} "
                    f"are {worst.distance:.4g} m apart")
        hint = "move it" if worst.b in {o.name for o in self.obstacles} else \
            "move it, or pass srdf=... to disable this pair if it can never collide"
        raise InfeasibleProblemError(f"the {label} {what}; {hint}")

    def describe(self) -> dict:
        return {"kind": self.name, "clearance": self.clearance, "rows": list(self.labels),
                "excluded_pairs": dict(self.excluded)}


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass(frozen=True)
class ClearanceReport:
    """The closest approach of a dense (DOP853) motion: ``minimum`` distance [m] between
    ``bodies`` (a, b) at ``time`` [s], with the witness points ``p1``, ``p2`` (world, m);
    ``clearance`` the required one, ``within`` whether ``minimum >= clearance - 1e-4``;
    ``per_pair`` the minimum of every pair {label: distance}; ``pairs`` how many pairs
    were checked."""

    minimum: float
    bodies: tuple
    time: float
    p1: tuple
    p2: tuple
    clearance: float
    within: bool
    per_pair: dict
    pairs: int
    samples_per_interval: int = 20

    def to_dict(self) -> dict:
        return {"minimum": self.minimum, "bodies": list(self.bodies), "time": self.time,
                "p1": list(self.p1), "p2": list(self.p2), "clearance": self.clearance,
                "within": self.within, "per_pair": dict(self.per_pair), "pairs": self.pairs,
                "samples_per_interval": self.samples_per_interval}

    @classmethod
    def from_dict(cls, d: dict) -> "ClearanceReport":
        return cls(minimum=float(d["minimum"]), bodies=tuple(d["bodies"]), time=float(d["time"]),
                   p1=tuple(d["p1"]), p2=tuple(d["p2"]), clearance=float(d["clearance"]),
                   within=bool(d["within"]), per_pair=dict(d["per_pair"]), pairs=int(d["pairs"]),
                   samples_per_interval=int(d.get("samples_per_interval", 20)))

    def line(self) -> str:
        word = "within" if self.within else "VIOLATED"
        return (f"minimum clearance {self.minimum * 1000:.2f} mm (required {self.clearance * 1000:.2f} mm, "
                f"{word}) between {self.bodies[0]} and {self.bodies[1]} at t = {self.time:.4f} s "
                f"({self.pairs} pairs, DOP853 {self.samples_per_interval} samples per interval)")


def clearance_report(kind: Clearance, t_dense, X_dense, samples_per_interval: int = 20) -> ClearanceReport:
    """The :class:`ClearanceReport` of dense states ``X_dense`` (k, n) at ``t_dense`` (k,)."""
    vals = kind.values(X_dense, exact=True)
    dist = kind.clearance - vals
    i, r = np.unravel_index(int(np.argmin(dist)), dist.shape)
    _, gdata = kind._fk(np.asarray(X_dense[i, : kind.m], float))
    d, res = kind._distance(r, gdata)
    a, b = kind.pairs[r]
    per_pair = {kind.labels[k]: float(dist[:, k].min()) for k in range(kind.rows)}
    return ClearanceReport(
        minimum=float(d), bodies=(kind.body_names[a], kind.body_names[b]), time=float(t_dense[i]),
        p1=tuple(float(x) for x in res.getNearestPoint1()),
        p2=tuple(float(x) for x in res.getNearestPoint2()),
        clearance=kind.clearance, within=bool(d >= kind.clearance - kind.tolerance[r]),
        per_pair=per_pair, pairs=kind.rows, samples_per_interval=samples_per_interval)
