"""Robots: a URDF (or an example-robot-data arm) turned into a Pinocchio model with torque
bounds and viscous friction.

A :class:`Robot` is immutable and can be shared; the scratch space that Pinocchio's
algorithms write into (``pinocchio.Data``) lives in :class:`tocopt.model.dynamics.RobotDynamics`,
one per workspace.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pinocchio as pin

from tocopt.checks import finite_vector, frozen
from tocopt.errors import InputError
from tocopt.model.catalog import EXAMPLE_ROBOTS, example_robot_data_root
from tocopt.model.urdf_checks import (MAX_JOINTS, MAX_LINKS, MAX_MAGNITUDE, check_urdf,
                                      physical_inertia, principal_moments)

__all__ = ["Robot", "EXAMPLE_ROBOTS", "MAX_JOINTS", "MAX_LINKS", "MAX_MAGNITUDE"]

# Revolute joints with one degree of freedom and nq == nv: what the dynamics support.
_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}

def _check_joints(model: pin.Model, source: str) -> None:
    """Refuse what the dynamics do not support, naming the joint."""
    if model.njoints <= 1:
        raise InputError(f"{source}: the robot has no movable joint")
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = joint.shortname()
        name = model.names[jid]
        if kind == "JointModelFreeFlyer":
            raise InputError(
                f"{source}: joint '{name}' is a floating base; tocopt handles fixed-base "
                "arms (load the URDF without a root joint)"
            )
        if kind not in _REVOLUTE:
            what = {
                "JointModelPX": "prismatic",
                "JointModelPY": "prismatic",
                "JointModelPZ": "prismatic",
                "JointModelPrismaticUnaligned": "prismatic",
                "JointModelRUBX": "continuous",
                "JointModelRUBY": "continuous",
                "JointModelRUBZ": "continuous",
                "JointModelRevoluteUnboundedUnaligned": "continuous",
            }.get(kind, kind)
            raise InputError(
                f"{source}: joint '{name}' is {what}; tocopt supports revolute joints only "
                "(type=\"revolute\" with <limit lower upper effort>)"
            )


@dataclass(frozen=True, eq=False)
class Robot:
    """A fixed-base serial arm with revolute joints, torque bounds and viscous friction.

    Build one with :meth:`from_urdf` or :meth:`from_example_robot_data`. The equations of
    motion are ``M(q) a + C(q, v) v + g(q) = u - K v`` with ``K = diag(friction)``.

    Attributes
    ----------
    model : pinocchio.Model
        The kinematic and inertial model (treat as read-only).
    visual_model : pinocchio.GeometryModel or None
        Shapes for replay, if the URDF has any.
    collision_model : pinocchio.GeometryModel or None
        The URDF's ``<collision>`` shapes (for obstacle clearance and self-collision),
        if the URDF has any.
    name : str
        The robot's name.
    source : str
        Where it came from: a URDF path, or ``example-robot-data:NAME``.
    torque_lower, torque_upper : ndarray, shape (m,)
        Torque bounds per joint [N m]; ``torque_lower < torque_upper``.
    friction : ndarray, shape (m,)
        Viscous friction coefficients K [N m s/rad], >= 0.
    position_lower, position_upper : ndarray, shape (m,)
        Joint ranges [rad]: the URDF's ``<limit lower upper>`` or the
        ``position_limits`` override.
    velocity_limit : ndarray, shape (m,)
        Joint speed limits ``|v_i| <= velocity_limit[i]`` [rad/s]: the URDF's
        ``<limit velocity>`` or the ``velocity_limits`` override. ``inf`` where the URDF
        gives none (a missing or zero ``velocity`` attribute, which Pinocchio reads as 0).
    package_dirs : tuple of str
        Folders where ``package://`` meshes are found (for replay).
    """

    model: Any
    name: str
    source: str
    torque_lower: np.ndarray
    torque_upper: np.ndarray
    friction: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    visual_model: Any = None
    package_dirs: tuple[str, ...] = ()
    urdf_path: str | None = None
    overrides: dict = field(default_factory=dict)
    velocity_limit: Any = None
    collision_model: Any = None

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_urdf(
        cls,
        path: str | os.PathLike,
        *,
        torque_limits: Sequence[float] | None = None,
        torque_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
        friction: Sequence[float] | float | None = None,
        package_dirs: Sequence[str | os.PathLike] = (),
        locked_joints: Sequence[str] = (),
        name: str | None = None,
        velocity_limits: Sequence[float] | None = None,
        position_limits: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> "Robot":
        """Load a fixed-base arm from a URDF file.

        Parameters
        ----------
        path : str or PathLike
            The URDF file.
        torque_limits : sequence of float, shape (m,), optional
            Symmetric bounds ``|u_i| <= torque_limits[i]`` [N m]; default: each joint's
            ``<limit effort>``.
        torque_bounds : (lower, upper), each shape (m,), optional
            Asymmetric bounds [N m]; overrides ``torque_limits``.
        friction : float or sequence of float, shape (m,), optional
            Viscous friction K [N m s/rad]; default: each joint's ``<dynamics damping>``.
        package_dirs : sequence of paths
            Where ``package://`` meshes are looked up (for replay only).
        locked_joints : sequence of str
            Joints frozen at their neutral position (e.g. a gripper's fingers).
        name : str, optional
            Overrides the URDF's robot name.
        velocity_limits : sequence of float, shape (m,), optional
            Joint speed limits [rad/s], each > 0 (``inf`` for none); default: each
            joint's ``<limit velocity>``, where a missing or zero value means no limit.
        position_limits : (lower, upper), each shape (m,), optional
            Joint ranges [rad], lower <= upper; default: each joint's
            ``<limit lower upper>``.

        Raises
        ------
        InputError
            The file is missing or malformed, a joint is not revolute, a limit is
            missing, zero or negative, or an override has the wrong length.
        """
        p = Path(path)
        if not p.is_file():
            raise InputError(f"URDF file not found: {str(p)!r} (give the path to a .urdf file)")
        check_urdf(p, tuple(locked_joints))
        dirs = [str(d) for d in package_dirs] or [str(p.parent)]
        try:
            model, collision, visual = pin.buildModelsFromUrdf(str(p), package_dirs=dirs)
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError on bad URDFs
            try:
                model = pin.buildModelFromUrdf(str(p))
                visual = collision = None
            except Exception:
                raise InputError(f"{p}: Pinocchio cannot parse this URDF ({exc})") from None
        if locked_joints:
            model, visual, collision = cls._lock(model, visual, locked_joints, str(p), collision)
        robot = cls._from_model(
            model,
            visual,
            source=str(p),
            name=name,
            torque_limits=torque_limits,
            torque_bounds=torque_bounds,
            friction=friction,
            package_dirs=tuple(dirs),
            urdf_path=str(p.resolve()),
            locked_joints=tuple(locked_joints),
            velocity_limits=velocity_limits,
            position_limits=position_limits,
        )
        if collision is not None and collision.ngeoms:
            object.__setattr__(robot, "collision_model", collision)
        return robot

    @classmethod
    def from_example_robot_data(
        cls,
        name: str,
        *,
        torque_limits: Sequence[float] | None = None,
        torque_bounds: tuple[Sequence[float], Sequence[float]] | None = None,
        friction: Sequence[float] | float | None = None,
        velocity_limits: Sequence[float] | None = None,
        position_limits: tuple[Sequence[float], Sequence[float]] | None = None,
    ) -> "Robot":
        """Load a standard arm shipped by ``example-robot-data``.

        Parameters
        ----------
        name : {'ur3', 'ur5', 'ur10', 'panda'}
            ``panda`` is the 7-DoF arm: its two finger joints are locked.
        torque_limits, torque_bounds, friction, velocity_limits, position_limits
            As in :meth:`from_urdf`. These URDFs have zero damping, so friction defaults
            to 0 unless given; their ranges and speed limits are the manufacturers'.
        """
        key = str(name).lower()
        if key not in EXAMPLE_ROBOTS:
            raise InputError(
                f"unknown example robot {name!r}; choose one of {sorted(EXAMPLE_ROBOTS)}"
            )
        folder, rel, locked = EXAMPLE_ROBOTS[key]
        root = example_robot_data_root()
        urdf = root / folder / rel
        robot = cls.from_urdf(
            urdf,
            torque_limits=torque_limits,
            torque_bounds=torque_bounds,
            friction=friction,
            # package://example-robot-data/robots/... resolves against share/
            package_dirs=[str(root.parent.parent), str(root.parent), str(root)],
            locked_joints=locked,
            name=key,
            velocity_limits=velocity_limits,
            position_limits=position_limits,
        )
        object.__setattr__(robot, "source", f"example-robot-data:{key}")
        return robot

    @staticmethod
    def _lock(model, visual, locked_joints, source, collision=None):
        """The model with ``locked_joints`` frozen, and its visual and collision models
        (each None if not given)."""
        ids = []
        for jname in locked_joints:
            if not model.existJointName(jname):
                raise InputError(f"{source}: no joint named {jname!r} to lock")
            ids.append(model.getJointId(jname))
        q_ref = pin.neutral(model)
        geoms = [g for g in (visual, collision) if g is not None]
        if not geoms:
            return pin.buildReducedModel(model, ids, q_ref), None, None
        reduced, reduced_geoms = pin.buildReducedModel(model, geoms, ids, q_ref)
        reduced_geoms = list(reduced_geoms)
        red_visual = reduced_geoms.pop(0) if visual is not None else None
        red_collision = reduced_geoms.pop(0) if collision is not None else None
        return reduced, red_visual, red_collision

    @classmethod
    def _from_model(
        cls,
        model,
        visual,
        *,
        source: str,
        name: str | None,
        torque_limits,
        torque_bounds,
        friction,
        package_dirs=(),
        urdf_path=None,
        locked_joints=(),
        velocity_limits=None,
        position_limits=None,
    ) -> "Robot":
        _check_joints(model, source)
        m = model.nv
        if model.nq != m:  # pragma: no cover - excluded by _check_joints
            raise InputError(f"{source}: nq != nv; only revolute joints are supported")
        names = [model.names[j] for j in range(1, model.njoints)]

        if torque_bounds is not None:
            if not hasattr(torque_bounds, "__len__") or len(torque_bounds) != 2:
                raise InputError("torque_bounds must be a pair (lower, upper) of per-joint lists")
            lower = finite_vector(torque_bounds[0], m, "torque_bounds lower", " [N m]")
            upper = finite_vector(torque_bounds[1], m, "torque_bounds upper", " [N m]")
        else:
            if torque_limits is not None:
                limits = finite_vector(torque_limits, m, "torque_limits", " [N m]")
                what = "torque_limits"
            else:
                limits = np.array(model.effortLimit, dtype=float)
                what = "<limit effort>"
            bad = [i for i in range(m) if not (np.isfinite(limits[i]) and limits[i] > 0)]
            if bad:
                listing = ", ".join(f"'{names[i]}' = {limits[i]:g}" for i in bad)
                raise InputError(
                    f"{source}: {what} must be > 0 N m on every joint; {listing}. "
                    "Set effort in the URDF or pass torque_limits=[...] (one per joint)"
                )
            lower, upper = -limits, limits
        wrong = [i for i in range(m) if not lower[i] < upper[i]]
        if wrong:
            listing = ", ".join(f"'{names[i]}' [{lower[i]:g}, {upper[i]:g}]" for i in wrong)
            raise InputError(
                f"torque bounds need lower < upper on every joint; {listing}"
            )

        if friction is None:
            K = np.array(model.damping, dtype=float)
        elif np.ndim(friction) == 0:
            try:
                K = np.full(m, float(friction))
            except (TypeError, ValueError):
                raise InputError(
                    f"friction must be a number or a list of {m} numbers [N m s/rad], "
                    f"got {friction!r}"
                ) from None
        else:
            K = finite_vector(friction, m, "friction", " [N m s/rad]")
        if not np.all(np.isfinite(K)) or np.any(K < 0):
            raise InputError(
                f"friction must be finite and >= 0 N m s/rad on every joint, got {K.tolist()}"
            )

        # Joint ranges: lower <= upper, or no configuration is admissible.
        if position_limits is not None:
            if not hasattr(position_limits, "__len__") or len(position_limits) != 2:
                raise InputError(
                    "position_limits must be a pair (lower, upper) of per-joint lists [rad]"
                )
            lo = finite_vector(position_limits[0], m, "position_limits lower", " [rad]")
            hi = finite_vector(position_limits[1], m, "position_limits upper", " [rad]")
            what = "position_limits"
        else:
            lo, hi = np.array(model.lowerPositionLimit), np.array(model.upperPositionLimit)
            what = "<limit lower> <= <limit upper>"
        reversed_ = [i for i in range(m) if not lo[i] <= hi[i]]
        if reversed_:
            listing = ", ".join(f"'{names[i]}' [{lo[i]:g}, {hi[i]:g}]" for i in reversed_)
            raise InputError(
                f"{source}: joint ranges need lower <= upper ({what}, rad); {listing}"
            )

        # Speed limits. A URDF without <limit velocity> (or with velocity="0") gives 0 in
        # Pinocchio; that is read as "no limit" (inf), not as a joint that cannot move.
        if velocity_limits is not None:
            try:
                vmax = np.array(velocity_limits, dtype=float)
            except (TypeError, ValueError):
                raise InputError(
                    f"velocity_limits must be a list of {m} numbers [rad/s], got "
                    f"{velocity_limits!r}"
                ) from None
            if vmax.ndim == 0 and m == 1:
                vmax = vmax.reshape(1)
            if vmax.shape != (m,):
                raise InputError(
                    f"velocity_limits must have {m} entries (one per joint [rad/s]), got "
                    f"shape {vmax.shape}"
                )
            bad = [i for i in range(m) if not vmax[i] > 0]  # also catches NaN
            if bad:
                listing = ", ".join(f"'{names[i]}' = {vmax[i]:g}" for i in bad)
                raise InputError(
                    f"velocity_limits must be > 0 rad/s on every joint (inf for none); "
                    f"{listing}"
                )
        else:
            vmax = np.array(model.velocityLimit, dtype=float)
            vmax[~(vmax > 0)] = np.inf

        # Every body's inertia must be physical: mass >= 0 and principal moments that are
        # >= 0 and satisfy the triangle inequality (I1 + I2 >= I3). Pinocchio accepts any
        # numbers, and the dynamics of a non-physical body are not those of a real arm.
        for jid in range(1, model.njoints):
            inertia = model.inertias[jid]
            moments = principal_moments(np.array(inertia.inertia))
            if not physical_inertia(inertia.mass, moments):
                raise InputError(
                    f"{source}: the body moved by joint '{model.names[jid]}' has a "
                    f"non-physical inertia (mass {inertia.mass:g} kg, principal moments "
                    f"{', '.join(f'{x:.4g}' for x in moments)} kg m^2); a real body needs "
                    "mass >= 0 and moments >= 0 with each at most the sum of the other two"
                )

        # The joint-space inertia must be positive definite, or the ODE is not defined.
        data = model.createData()
        M = pin.crba(model, data, pin.neutral(model))
        M = np.triu(M) + np.triu(M, 1).T
        if np.linalg.eigvalsh(M).min() <= 0:
            raise InputError(
                f"{source}: the joint-space inertia matrix is singular; every joint must "
                "move a body with positive mass and inertia"
            )

        overrides = {
            "torque_lower": lower.tolist(),
            "torque_upper": upper.tolist(),
            "friction": K.tolist(),
            "locked_joints": list(locked_joints),
            "position_lower": lo.tolist(),
            "position_upper": hi.tolist(),
            # JSON has no inf: None stands for "no speed limit" on that joint
            "velocity_limit": [float(x) if np.isfinite(x) else None for x in vmax],
        }
        return cls(
            model=model,
            visual_model=visual,
            name=name or model.name or "robot",
            source=source,
            torque_lower=frozen(lower),
            torque_upper=frozen(upper),
            friction=frozen(K),
            position_lower=frozen(lo),
            position_upper=frozen(hi),
            velocity_limit=frozen(vmax),
            package_dirs=tuple(package_dirs),
            urdf_path=urdf_path,
            overrides=overrides,
        )

    # ------------------------------------------------------------------ properties
    @property
    def nq(self) -> int:
        """Number of joints m."""
        return int(self.model.nv)

    @property
    def state_dim(self) -> int:
        """n = 2 m: the state is [q, v]."""
        return 2 * self.nq

    @property
    def control_dim(self) -> int:
        """m: one torque per joint."""
        return self.nq

    @property
    def control_lower(self) -> np.ndarray:
        """Lower torque bounds, shape (m,) [N m]."""
        return self.torque_lower

    @property
    def control_upper(self) -> np.ndarray:
        """Upper torque bounds, shape (m,) [N m]."""
        return self.torque_upper

    @property
    def joint_names(self) -> list[str]:
        """Names of the m joints, base to tip."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def dynamics(self):
        """A fresh evaluator of ``x' = f(x, u)`` with its own Pinocchio ``Data``."""
        from tocopt.model.dynamics import RobotDynamics

        return RobotDynamics(self)

    def gravity_torque(self, q: Sequence[float]) -> np.ndarray:
        """g(q): the torque that holds configuration q at rest, shape (m,) [N m]."""
        qv = finite_vector(q, self.nq, "q", " [rad]")
        return np.array(pin.computeGeneralizedGravity(self.model, self.model.createData(), qv))

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """M(q), shape (m, m) [kg m^2], symmetric."""
        qv = finite_vector(q, self.nq, "q", " [rad]")
        M = pin.crba(self.model, self.model.createData(), qv)
        return np.triu(M) + np.triu(M, 1).T

    def fastest_rate(self, configurations: np.ndarray) -> float:
        """Largest eigenvalue of M(q)^{-1} K over the given configurations [1/s].

        This is the inverse of the fastest friction time constant: the stiffness that the
        fixed-step integrator has to resolve. ``configurations`` has shape (k, m).
        """
        rate = 0.0
        K = np.diag(self.friction)
        for q in np.atleast_2d(configurations):
            M = self.mass_matrix(q)
            # eigenvalues of M^{-1} K = generalised eigenvalues of (K, M)
            L = np.linalg.cholesky(M)
            Li = np.linalg.inv(L)
            rate = max(rate, float(np.linalg.eigvalsh(Li @ K @ Li.T).max()))
        return rate

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict:
        """The pickled state: the Pinocchio ``Model`` (kilobytes), bounds and source, but
        not the visual and collision models. Shapes matter only for replay and clearance,
        and with meshes they are large (the UR5's visual shapes pickle to 177 MB against
        19 kB for its ``Model``, its collision shapes to 10 MB); after unpickling
        ``visual_model`` and ``collision_model`` are None. A pickle is how a robot travels
        to a worker process (:func:`tocopt.solve_many`), and the workers never draw; a
        problem with obstacles refuses to pickle (see
        :meth:`tocopt.TimeOptimalProblem.__getstate__`)."""
        state = dict(self.__dict__)
        state["visual_model"] = None
        if "collision_model" in state:
            state["collision_model"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)  # frozen dataclass: no __setattr__

    def describe(self) -> dict:
        """What is needed to rebuild this robot: source and overrides (JSON-ready)."""
        return {
            "name": self.name,
            "source": self.source,
            "urdf_path": self.urdf_path,
            "joint_names": self.joint_names,
            **self.overrides,
        }

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, joints={self.nq}, source={self.source!r})"
