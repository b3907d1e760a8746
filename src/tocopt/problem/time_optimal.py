"""The time-optimal problem: boundary states, the control grid, bounds; its final-state
map and the map's Jacobian.

The discrete problem (the paper's Problem 2): N intervals of one common width dt, the
control held constant on each, ``t_f = N dt``; decision vector
``p = [u_0, ..., u_{N-1}, dt]`` (N m + 1 entries). The state is never a decision
variable: ``x_N`` comes from integrating the ODE over every interval.

A :class:`TimeOptimalProblem` is immutable. The scratch memory its methods need (a
Pinocchio ``Data`` and the like) lives in a per-thread :class:`Workspace`.
"""

from __future__ import annotations

import math
import os
import threading
import warnings
from dataclasses import dataclass, field, fields
from typing import Any, Callable

import numpy as np

from tocopt.checks import finite_array, finite_scalar, finite_vector, frozen, positive_int
from tocopt.options import JacobianMethod
from tocopt.model.dynamics import Dynamics, ODEDynamics
from tocopt.errors import InfeasibleProblemError, InputError
from tocopt.problem.torque_margin import check_margin, planned_bounds
from tocopt.model.integration import (
    HARD_MAX_SUBSTEPS,
    MAX_SUBSTEPS,
    Integrator,
    final_state_jacobian,
    perturbation_linearize,
    resimulate,
)
from tocopt.io.json_values import plain
from tocopt.machine_memory import available_memory
from tocopt.model.catalog import example_srdf
from tocopt.model.exponential import ExponentialRobotDynamics, residual_rate


# The interval widths accepted [s]: the torque scale divides by dt_min^2, which under-
# and overflows beyond these (--dt-bounds 1.3e154 1.3e154 raised OverflowError); a motor's
# control period is a millisecond or more, and an interval of 11 days is no motion.
_DT_RANGE = (1e-9, 1e6)


def qp_bytes(N: int, m: int, n: int) -> int:
    """Bytes of the Gauss-Newton step's QP: proxsuite's dense QP over the N m + 1
    variables and n equality multipliers keeps about four (d, d) float64 matrices, d =
    N m + 1 + n (measured at d = 1000, 2000, 4000: 3.7 to 4.0 times 8 d^2 bytes after its
    set-up). Its inequality rows (the working set of the path constraints near their
    bounds, a few per interval) are not counted."""
    d = N * m + 1 + n
    return 32 * d * d


def _stiffest_joint(robot, q0, qf) -> tuple[int, float]:
    """(joint index, time constant [s]) of the fastest friction mode ``M(q)^-1 K`` over
    the straight line from q0 to qf: the joint that mode moves most."""
    best = (0, math.inf)
    K = np.diag(robot.friction)
    for q in np.linspace(q0, qf, 5):
        M = robot.mass_matrix(q)
        L = np.linalg.cholesky(M)
        Li = np.linalg.inv(L)
        w, V = np.linalg.eigh(Li @ K @ Li.T)
        mode = Li.T @ V[:, -1]  # the generalised eigenvector in joint coordinates
        if w[-1] > 0 and 1.0 / w[-1] < best[1]:
            best = (int(np.argmax(np.abs(mode))), 1.0 / float(w[-1]))
    return best


__all__ = ["TimeOptimalProblem", "ODESystem", "Linearization", "Workspace", "JACOBIAN_METHODS"]

#: the names :class:`~tocopt.options.JacobianMethod` accepts
JACOBIAN_METHODS = JacobianMethod.names()

#: How far [rad] a start or goal may lie outside a joint's range and still count as on its
#: end: a pose on a range end written to 12 decimals (90 deg as 1.570796326795) lies
#: 2e-13 rad beyond it. Far below the 1e-4 rad the limits are enforced to.
RANGE_SLACK = 1e-9

# Field metadata for TimeOptimalProblem.describe(): "key" renames a field in the
# description, "as" converts its value; "skip" gives the reason a field is not recorded.
_KEY, _AS, _SKIP = "describe_key", "describe_as", "describe_skip"


@dataclass(frozen=True, eq=False)
class ODESystem:
    """A controlled ODE ``x' = f(x, u)`` with box-bounded controls, for problems that are
    not robots.

    Parameters
    ----------
    f : callable (x (n,), u (m,)) -> (n,)
    jacobian : callable (x, u) -> (df/dx (n, n), df/du (n, m))
    state_dim, control_dim : int
    control_lower, control_upper : array_like, shape (m,)
    stiffness : float
        Fastest decay rate of the linearised system [1/s]; 0 if not stiff.
    name : str
    """

    f: Callable[[np.ndarray, np.ndarray], np.ndarray]
    jacobian: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    state_dim: int
    control_dim: int
    control_lower: Any
    control_upper: Any
    stiffness: float = 0.0
    name: str = "ode"

    def __post_init__(self) -> None:
        m = positive_int(self.control_dim, "control_dim")
        positive_int(self.state_dim, "state_dim")
        lo = finite_vector(self.control_lower, m, "control_lower")
        hi = finite_vector(self.control_upper, m, "control_upper")
        if np.any(lo >= hi):
            raise InputError(f"control bounds need lower < upper, got {lo.tolist()} and {hi.tolist()}")
        object.__setattr__(self, "control_lower", frozen(lo))
        object.__setattr__(self, "control_upper", frozen(hi))

    def dynamics(self) -> Dynamics:
        return ODEDynamics(self.f, self.jacobian, self.state_dim, self.control_dim, self.stiffness)

    def describe(self) -> dict:
        return {"name": self.name, "source": "ode", "state_dim": self.state_dim,
                "control_dim": self.control_dim}


@dataclass(frozen=True)
class Linearization:
    """Rollout and interval Jacobians at one decision point.

    Attributes
    ----------
    X : ndarray, shape (N + 1, n)
        States at the interval boundaries.
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, m)
    c : ndarray, shape (N, n)
        ``dx_{k+1}/dx_k``, ``dx_{k+1}/du_k`` and ``dx_{k+1}/d dt``.
    """

    X: np.ndarray
    A: np.ndarray
    B: np.ndarray
    c: np.ndarray

    @property
    def final_state(self) -> np.ndarray:
        """x_N, shape (n,)."""
        return self.X[-1]

    def final_state_jacobian(self) -> np.ndarray:
        """S = dx_N/dp, shape (n, N m + 1); columns [u_0 .. u_{N-1}, dt]."""
        return final_state_jacobian(self.A, self.B, self.c)


class Workspace:
    """Scratch memory for one thread: the dynamics evaluator (Pinocchio ``Data``)."""

    def __init__(self, problem: "TimeOptimalProblem") -> None:
        if problem.integrator.scheme == "etdrk4":
            self.dynamics: Dynamics = ExponentialRobotDynamics(problem.system, problem.friction_reference)
        else:
            self.dynamics = problem.system.dynamics()


@dataclass(frozen=True, eq=False)
class TimeOptimalProblem:
    """Move a system from ``x0`` to ``xf`` in minimum time ``t_f = N dt`` with
    piecewise-constant bounded controls.

    Parameters
    ----------
    robot : tocopt.Robot or ODESystem
        The system. For a robot the state is ``[q, v]``.
    q0, qf : array_like, shape (m,)
        Start and goal configurations [rad]. For an :class:`ODESystem` use
        :meth:`from_states` instead.
    N : int
        Number of control intervals.
    dt_bounds : (float, float)
        ``0 < dt_min <= dt_max`` [s], bounds on the interval width.
    v0, vf : array_like, shape (m,), optional
        Start and goal velocities [rad/s]; rest (zeros) by default.
    control_bounds : (lower, upper), each shape (m,), optional
        Torque bounds [N m]; default: the robot's.
    integrator : Integrator
        How each interval is integrated.
    jacobians : {'analytic', 'perturbation', 'perturbation-central'}
        How :meth:`final_state_jacobian` and the solver linearise the dynamics.
    check_feasibility : bool
        For robots: refuse goals outside the joint ranges and poses the motors cannot hold
        against gravity (:class:`InfeasibleProblemError`).
    state_limits : bool or None
        For robots (default True): hold every joint inside its range
        ``robot.position_lower/upper`` and below its speed limit
        ``robot.velocity_limit`` over the whole motion (at the knots and between them;
        see :mod:`tocopt.problem.constraints`). ``False`` or ``None``: torque bounds only, the
        behaviour of tocopt before joint limits were enforced. Ignored (False) for an
        :class:`ODESystem`.
    scene : tocopt.Scene, str or PathLike, optional
        Fixed obstacles (a :class:`tocopt.Scene` or a scene file, see
        :mod:`tocopt.problem.scene`). Every moving collision body of the robot keeps at least
        ``clearance`` from every obstacle over the whole motion.
    clearance : float
        Smallest allowed distance [m] (>= 0) to the obstacles and, with
        ``self_collision``, between the robot's own bodies (no effect without either).
    self_collision : bool
        Also keep the robot's non-adjacent collision bodies apart (the URDF's
        ``<collision>`` shapes, or its ``<visual>`` ones if it has none; pairs on
        adjacent joints are left out).
    srdf : str or PathLike, optional
        An SRDF whose ``<disable_collisions>`` pairs are left out of the self-collision
        pairs. For ``Robot.from_example_robot_data`` arms the SRDF shipped with
        example-robot-data is used when none is given.
    torque_margin : float
        Share of the torque range kept back for a feedback controller, in [0, 1)
        (default 0): the motion is planned within bounds shrunk about their midpoint to
        ``1 - torque_margin`` of their width (for the symmetric bounds of a URDF, each
        bound times ``1 - torque_margin``). ``u_lower``, ``u_upper`` are the planned
        bounds; ``u_lower_physical``, ``u_upper_physical`` those given (the robot's, or
        ``control_bounds``).

    Raises
    ------
    InputError
        For every malformed input, before any work.
    InfeasibleProblemError
        The start or the goal is in collision (or closer than ``clearance``); the
        message names the pair and the depth.
    """

    robot: Any = field(metadata={_KEY: "system", _AS: lambda system: system.describe()})
    q0: Any = field(default=None, metadata={_SKIP: "recorded as x0"})
    qf: Any = field(default=None, metadata={_SKIP: "recorded as xf"})
    N: int = 20
    dt_bounds: tuple[float, float] = (0.005, 0.25)
    v0: Any = field(default=None, metadata={_SKIP: "recorded as x0"})
    vf: Any = field(default=None, metadata={_SKIP: "recorded as xf"})
    control_bounds: Any = field(default=None, metadata={_SKIP: "recorded as u_lower, u_upper"})
    integrator: Integrator = field(default_factory=Integrator)
    jacobians: str = JacobianMethod.ANALYTIC.value
    check_feasibility: bool = field(default=True, metadata={
        _SKIP: "a check made when the problem is built; a recorded problem was feasible"})
    state_limits: Any = True
    scene: Any = field(default=None, metadata={
        _AS: lambda scene: None if scene is None else scene.to_dict()})
    clearance: float = 0.0
    self_collision: bool = False
    srdf: Any = field(default=None, metadata={
        _AS: lambda srdf: None if srdf is None else os.fspath(srdf)})
    torque_margin: float = 0.0
    x0: np.ndarray = field(init=False, repr=False)
    xf: np.ndarray = field(init=False, repr=False)
    u_lower: np.ndarray = field(init=False, repr=False)
    u_upper: np.ndarray = field(init=False, repr=False)
    u_lower_physical: np.ndarray = field(init=False, repr=False)
    u_upper_physical: np.ndarray = field(init=False, repr=False)
    stiffness: float = field(init=False, repr=False, metadata={
        _SKIP: "computed from the system and the boundary states"})
    friction_reference: Any = field(init=False, repr=False, metadata={
        _SKIP: "the midpoint of q0 and qf (robots), where Integrator(scheme='etdrk4') freezes "
               "the friction operator"})
    integration_stiffness: float = field(init=False, repr=False, metadata={
        _SKIP: "the stiffness the substep resolves, computed from the system and the "
               "boundary states"})
    _local: threading.local = field(init=False, repr=False, compare=False, metadata={
        _SKIP: "per-thread scratch memory"})
    _clearance: Any = field(init=False, repr=False, compare=False, default=None, metadata={
        _SKIP: "built from scene, clearance, self_collision and srdf"})

    def __post_init__(self) -> None:
        system = self.robot
        if not (hasattr(system, "dynamics") and hasattr(system, "control_dim")):
            raise InputError(
                f"robot must be a tocopt.Robot or tocopt.ODESystem, got {type(system).__name__}"
            )
        is_robot = hasattr(system, "model")
        m = int(system.control_dim)
        n = int(system.state_dim)
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass

        set_("N", positive_int(self.N, "N (number of control intervals)"))
        dtb = self.dt_bounds
        if dtb is None or np.ndim(dtb) != 1 or len(dtb) != 2:
            raise InputError(f"dt_bounds must be a pair (dt_min, dt_max) in seconds, got {dtb!r}")
        lo = finite_scalar(dtb[0], "dt_min")
        hi = finite_scalar(dtb[1], "dt_max")
        if not (0 < lo <= hi):
            raise InputError(
                f"dt_bounds must satisfy 0 < dt_min <= dt_max, got ({lo:g}, {hi:g}) s"
            )
        if not (_DT_RANGE[0] <= lo and hi <= _DT_RANGE[1]):
            raise InputError(
                f"dt_bounds ({lo:g}, {hi:g}) s are outside [{_DT_RANGE[0]:g}, {_DT_RANGE[1]:g}] s, "
                "the interval widths tocopt's scales are computed for; give the bounds in seconds"
            )
        set_("dt_bounds", (lo, hi))
        set_("jacobians", JacobianMethod.parse(self.jacobians, "jacobians").value)
        if not isinstance(self.integrator, Integrator):
            raise InputError("integrator must be a tocopt.Integrator")
        if self.integrator.scheme == "etdrk4" and not is_robot:
            raise InputError("Integrator(scheme='etdrk4') integrates a robot's viscous friction "
                             "exactly and needs a tocopt.Robot; use scheme='rk4' for an ODESystem")

        if is_robot:
            names = system.joint_names
            if self.q0 is None or self.qf is None:
                raise InputError("q0 and qf (start and goal configurations, one angle per joint in rad) are required")
            q0 = finite_vector(self.q0, m, "q0", " [rad]")
            qf = finite_vector(self.qf, m, "qf", " [rad]")
            v0 = np.zeros(m) if self.v0 is None else finite_vector(self.v0, m, "v0", " [rad/s]")
            vf = np.zeros(m) if self.vf is None else finite_vector(self.vf, m, "vf", " [rad/s]")
            x0 = np.concatenate((q0, v0))
            xf = np.concatenate((qf, vf))
        else:
            if self.q0 is None or self.qf is None:
                raise InputError("use TimeOptimalProblem.from_states(system, x0, xf, ...) for an ODESystem")
            names = [f"u{i}" for i in range(m)]
            x0 = finite_vector(self.q0, n, "x0")
            xf = finite_vector(self.qf, n, "xf")

        if self.control_bounds is not None:
            cb = self.control_bounds
            if not hasattr(cb, "__len__") or len(cb) != 2:
                raise InputError("control_bounds must be a pair (lower, upper) of per-joint lists")
            ul = finite_vector(cb[0], m, "control_bounds lower", " [N m]")
            uu = finite_vector(cb[1], m, "control_bounds upper", " [N m]")
        else:
            ul = np.array(system.control_lower, dtype=float)
            uu = np.array(system.control_upper, dtype=float)
        bad = [i for i in range(m) if not ul[i] < uu[i]]
        if bad:
            listing = ", ".join(f"'{names[i]}' [{ul[i]:g}, {uu[i]:g}]" for i in bad)
            raise InputError(f"control bounds need lower < upper; {listing}")
        set_("u_lower_physical", frozen(ul))
        set_("u_upper_physical", frozen(uu))
        margin = check_margin(self.torque_margin)
        set_("torque_margin", margin)
        ul, uu = planned_bounds(ul, uu, margin)

        if self.state_limits is None:
            set_("state_limits", False)
        elif isinstance(self.state_limits, (bool, np.bool_)):
            set_("state_limits", bool(self.state_limits) and is_robot)
        else:
            raise InputError(
                f"state_limits must be True (enforce the joint ranges and speed limits) or "
                f"False/None (torque bounds only), got {self.state_limits!r}"
            )
        set_("x0", frozen(x0))
        set_("xf", frozen(xf))
        set_("u_lower", frozen(ul))
        set_("u_upper", frozen(uu))
        set_("_local", threading.local())

        if is_robot and self.check_feasibility:
            self._check_robot_feasibility(system, x0[:m], xf[:m], ul, uu, v0, vf)
        if is_robot:
            self._check_scales(system, x0[:m], xf[:m], ul, uu, v0, vf)
        if self.state_limits:
            self._check_state_limits(system, x0[:m], xf[:m], v0, vf)
            self._check_speed_reach(system, x0[:m], xf[:m])
        set_("_clearance", self._clearance_kind(system, is_robot, x0[:m], xf[:m]))

        # where Integrator(scheme="etdrk4") freezes the friction operator
        set_("friction_reference", frozen(0.5 * (x0[:m] + xf[:m])) if is_robot else None)
        # Stiffness: the fastest friction time constant over the start, the goal and the
        # straight line between them (for arms it barely depends on q: the distal links
        # set it).
        dyn = self.workspace().dynamics
        if is_robot:
            line = np.linspace(x0[:m], xf[:m], 5)
            states = np.concatenate((line, np.zeros_like(line)), axis=1)
            stiff = dyn.stiffness(states)
        else:
            stiff = dyn.stiffness(np.stack((x0, xf)))
        set_("stiffness", float(stiff))
        # what the substep resolves: all of the stiffness for RK4; for the exponential
        # scheme only the friction that its operator, frozen at the midpoint, leaves out
        integration_stiffness = float(stiff)
        if self.integrator.scheme == "etdrk4":
            integration_stiffness = residual_rate(system, line, self.friction_reference)
        set_("integration_stiffness", integration_stiffness)
        self._check_cost(names)

    # Bytes per (substep x nz^2) entry of the linearisation's arrays: the stage Jacobians
    # G (T, nz, nz) in float64 and the working copies of a block (measured peak: about 2x).
    _BYTES_PER_ENTRY = 16

    def _check_cost(self, names) -> None:
        """Refuse, before any work, a problem whose integration cannot finish or whose
        linearisation cannot fit in memory (and warn when it will need a lot)."""
        dt_max = self.dt_bounds[1]
        needed = int(math.ceil(dt_max * self.integration_stiffness / Integrator().step_rate))
        if needed > MAX_SUBSTEPS:
            raise InputError(self._stiff_message(needed, names))
        if needed > MAX_SUBSTEPS // 8:
            warnings.warn("slow solve ahead: " + self._stiff_message(needed, names, warn=True),
                          RuntimeWarning, stacklevel=3)
        S = self.substeps(dt_max)
        if S > HARD_MAX_SUBSTEPS:
            raise InputError(
                f"the integrator settings give {S} RK4 substeps per interval at dt_max = "
                f"{dt_max:g} s (at most {HARD_MAX_SUBSTEPS}): raise Integrator.max_substep or "
                "step_rate, or lower dt_max"
            )
        m, n = self.m, self.n
        nz = n + m + 1
        estimate = self._BYTES_PER_ENTRY * self.N * S * nz * nz
        available = available_memory()
        what = (f"{self.N} intervals x {S} RK4 substeps at dt_max = {dt_max:g} s x ({nz})^2 "
                f"Jacobian entries for {m} joints")
        if available is not None and estimate > available:
            raise InputError(
                f"this problem needs about {estimate / 2**30:.1f} GiB for its Jacobians ({what}); "
                f"{available / 2**30:.1f} GiB is available: lower N or dt_max, or lock joints"
            )
        qp = qp_bytes(self.N, m, n)
        qp_what = (f"{qp / 2**30:.1f} GiB for the Gauss-Newton QP (proxsuite's dense QP of "
                   f"N m + 1 + n = {self.num_variables + n} variables)")
        if available is not None and estimate + qp > available:
            raise InputError(
                f"this problem needs about {(estimate + qp) / 2**30:.1f} GiB: "
                f"{estimate / 2**30:.1f} GiB for its Jacobians ({what}) and {qp_what}; "
                f"{available / 2**30:.1f} GiB is available: lower N, or lock joints"
            )
        if estimate > 2**30:
            warnings.warn(f"this problem needs about {estimate / 2**30:.1f} GiB for its Jacobians "
                          f"({what})", RuntimeWarning, stacklevel=3)
        elif estimate + qp > 2**30:
            warnings.warn(f"this problem needs about {(estimate + qp) / 2**30:.1f} GiB, "
                          f"{qp_what}", RuntimeWarning, stacklevel=3)

    def _stiff_message(self, needed: int, names, warn: bool = False) -> str:
        dt_max = self.dt_bounds[1]
        tau = 1.0 / self.stiffness
        where = ""
        if self.is_robot:
            joint, tau = _stiffest_joint(self.robot, self.x0[: self.m], self.xf[: self.m])
            where = (f" joint '{names[joint]}' has a friction time constant I/K = {tau:.3g} s "
                     f"(friction K = {self.robot.friction[joint]:g} N m s/rad on a body of "
                     f"inertia I = {tau * self.robot.friction[joint]:.3g} kg m^2 about it):")
        limit = (f"more than the MK2's 358 by {needed / 358:.0f} times" if warn
                 else f"above the cap of {MAX_SUBSTEPS}")
        return (
            f"the dynamics are {'stiff' if warn else 'too stiff'} for fixed-step RK4:{where} "
            f"resolving a time constant of {tau:.3g} s needs {needed} substeps per interval at "
            f"dt_max = {dt_max:g} s, {limit}. Lower that joint's friction (friction=[...]), give "
            "its link a realistic mass and inertia, lock the joint (locked_joints=[...]) or lower dt_max"
        )

    # A bound or a velocity this many times beyond what one interval can use is refused:
    # the arm cannot feel the difference, and the solver's scaling (steps of a share of
    # the bound) then walks in steps the dynamics cannot resolve.
    _FEEL_FACTOR = 1e3

    def _check_scales(self, robot, q0, qf, ul, uu, v0, vf) -> None:
        """Refuse torque bounds and boundary velocities beyond what the arm can feel.

        The torque scale of joint i is the torque that turns it a full revolution, from
        rest, within one shortest interval dt_min (``M_ii 4 pi / dt_min^2``) plus the
        gravity torque at the start and goal. Beyond ``1e3`` times that, every admissible
        motion is done within one interval and the result is noise (torque limits of
        1e30 N m gave a false `converged` at 25 times the true time). A boundary velocity
        above a full revolution per dt_min cannot be resolved either (v0 = 1e6 rad/s gave
        NaN states).
        """
        dt_min = self.dt_bounds[0]
        names = robot.joint_names
        Mdiag = np.maximum(np.diag(robot.mass_matrix(q0)), np.diag(robot.mass_matrix(qf)))
        gravity = np.maximum(np.abs(robot.gravity_torque(q0)), np.abs(robot.gravity_torque(qf)))
        feel = Mdiag * 4.0 * math.pi / dt_min**2 + gravity
        cap = self._FEEL_FACTOR * feel
        big = [i for i in range(len(names)) if max(abs(ul[i]), abs(uu[i])) > cap[i]]
        if big:
            i = big[0]
            raise InputError(
                f"the torque bounds [{ul[i]:g}, {uu[i]:g}] N m of joint '{names[i]}' are beyond what "
                f"the arm can feel: the joint moves an inertia of {Mdiag[i]:.3g} kg m^2, which "
                f"{feel[i]:.3g} N m already turns a full revolution within one interval of "
                f"dt_min = {dt_min:g} s; give bounds of at most {cap[i]:.3g} N m (the motor's real "
                "torque limit), or give its links their real mass and inertia"
            )
        vcap = 2.0 * math.pi / dt_min  # a full revolution per shortest interval
        for label, v in (("v0", v0), ("vf", vf)):
            fast = [i for i in range(len(names)) if abs(v[i]) > vcap]
            if fast:
                i = fast[0]
                raise InputError(
                    f"{label}[{i}] = {v[i]:g} rad/s for joint '{names[i]}' is beyond what the "
                    f"intervals can resolve (a full revolution per dt_min = {dt_min:g} s is "
                    f"{vcap:.3g} rad/s); give a real joint velocity"
                )

    def _clearance_kind(self, robot, is_robot, q0, qf):
        """The clearance constraint (None without scene and self-collision), after checking
        the scene arguments and that the start and goal are clear."""
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        if not isinstance(self.self_collision, (bool, np.bool_)):
            raise InputError(f"self_collision must be True or False, got {self.self_collision!r}")
        set_("self_collision", bool(self.self_collision))
        c = finite_scalar(self.clearance, "clearance [m]")
        if c < 0:
            raise InputError(f"clearance must be >= 0 m, got {c:g}")
        set_("clearance", c)
        srdf = self.srdf
        if srdf is not None:
            if not isinstance(srdf, (str, os.PathLike)) or not os.path.isfile(srdf):
                raise InputError(f"srdf file not found: {srdf!r} (give the path to a .srdf file)")
            srdf = os.fspath(srdf)
        scene = self.scene
        if scene is None and not self.self_collision:
            return None  # clearance and srdf apply to a scene or self-collision only
        if not is_robot:
            raise InputError("scene and self_collision need a robot (collision shapes), not an ODESystem")
        from tocopt.problem.scene import Scene
        from tocopt.problem.constraints.clearance import Clearance

        if scene is not None and not isinstance(scene, Scene):
            if isinstance(scene, (str, os.PathLike)):
                scene = Scene.from_file(scene)
                set_("scene", scene)
            else:
                raise InputError(f"scene must be a tocopt.Scene or a scene file path, got {type(scene).__name__}")
        if srdf is None and self.self_collision:
            srdf = example_srdf(robot)
        kind = Clearance(robot, scene, c, self.self_collision, srdf)
        if kind.rows == 0:
            # no pair to keep apart: the solve would run, then its clearance report fail
            raise InputError(
                "the scene and self-collision give no pair of bodies to keep apart (an "
                f"empty scene, or every pair excluded: {kind.excluded}); leave them out"
            )
        kind.check_state(q0, "start q0")
        kind.check_state(qf, "goal qf")
        return kind

    # Below this many rad of travel within the whole horizon N dt_max, a speed limit is a
    # locked joint: its rows, scaled by the limit, then overflow (1e-300 rad/s gave numpy
    # overflow warnings and a `stalled` solve).
    _SMALLEST_REACH = 1e-6

    def _check_speed_reach(self, robot, q0, qf) -> None:
        """Refuse, before the solve, a speed limit that lets a joint move less than
        :attr:`_SMALLEST_REACH` rad within ``N dt_max``. (A limit that merely makes the
        goal too far is the solve's to answer: status ``unreachable``, naming the joint.)"""
        horizon = self.N * self.dt_bounds[1]
        names, vmax = robot.joint_names, robot.velocity_limit
        for i in range(len(names)):
            reach = vmax[i] * horizon
            if reach < self._SMALLEST_REACH:
                raise InputError(
                    f"joint '{names[i]}' has a speed limit of {vmax[i]:.4g} rad/s: it moves at "
                    f"most {reach:.3g} rad within N dt_max = {horizon:g} s; give its real "
                    "speed limit, or lock the joint (locked_joints=[...])"
                )

    @staticmethod
    def _check_state_limits(robot, q0, qf, v0, vf) -> None:
        """Start and goal inside the limits that the solve will enforce (InputError)."""
        names = robot.joint_names
        lo, hi, vmax = robot.position_lower, robot.position_upper, robot.velocity_limit
        for label, q in (("q0", q0), ("qf", qf)):
            for i in range(len(q)):
                if not (lo[i] - RANGE_SLACK <= q[i] <= hi[i] + RANGE_SLACK):
                    raise InputError(
                        f"{label}[{i}] = {q[i]:.6g} rad for joint '{names[i]}' is outside its "
                        f"range [{lo[i]:.6g}, {hi[i]:.6g}] rad; move it inside, widen the "
                        "range (position_limits=...) or pass state_limits=False"
                    )
        for label, v in (("v0", v0), ("vf", vf)):
            for i in range(len(v)):
                if abs(v[i]) > vmax[i]:
                    raise InputError(
                        f"{label}[{i}] = {v[i]:.6g} rad/s for joint '{names[i]}' is above its "
                        f"speed limit {vmax[i]:.6g} rad/s; lower it, raise the limit "
                        "(velocity_limits=...) or pass state_limits=False"
                    )

    @staticmethod
    def _check_robot_feasibility(robot, q0, qf, ul, uu, v0, vf) -> None:
        names = robot.joint_names
        for label, q in (("q0", q0), ("qf", qf)):
            for i in range(len(q)):
                lo, hi = robot.position_lower[i], robot.position_upper[i]
                if not (lo - RANGE_SLACK <= q[i] <= hi + RANGE_SLACK):
                    raise InputError(
                        f"{label}[{i}] = {q[i]:.6g} rad for joint '{names[i]}' is outside its "
                        f"URDF range [{lo:.6g}, {hi:.6g}] rad"
                    )
        for label, q, v in (("start q0", q0, v0), ("goal qf", qf, vf)):
            if np.any(v != 0):
                continue  # holding torque is only defined at rest
            g = robot.gravity_torque(q)
            for i in range(len(q)):
                if g[i] > uu[i] or g[i] < ul[i]:
                    margin = g[i] - uu[i] if g[i] > uu[i] else ul[i] - g[i]
                    raise InfeasibleProblemError(
                        f"the {label} cannot be held: joint '{names[i]}' needs "
                        f"{g[i]:.4g} N m against gravity, outside its torque bounds "
                        f"[{ul[i]:.4g}, {uu[i]:.4g}] N m by {margin:.4g} N m"
                    )

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_states(cls, system, x0, xf, N: int = 20, dt_bounds=(0.005, 0.25), **kwargs):
        """A problem on any :class:`ODESystem` (or a robot) given full states.

        Parameters
        ----------
        system : ODESystem or tocopt.Robot
        x0, xf : array_like, shape (n,)
            Start and goal states.
        """
        if hasattr(system, "model"):
            m = system.nq
            x0a = finite_vector(x0, 2 * m, "x0")
            xfa = finite_vector(xf, 2 * m, "xf")
            return cls(system, x0a[:m], xfa[:m], N, dt_bounds, v0=x0a[m:], vf=xfa[m:], **kwargs)
        return cls(system, x0, xf, N, dt_bounds, **kwargs)

    def replace(self, **changes) -> "TimeOptimalProblem":
        """A copy with some fields changed (e.g. ``N=40``); the copy is validated anew."""
        args = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        unknown = sorted(set(changes) - set(args))
        if unknown:
            raise InputError(f"replace() got unknown fields {unknown}; the fields are {sorted(args)}")
        args.update(changes)
        return TimeOptimalProblem(**args)

    # ------------------------------------------------------------------ properties
    @property
    def system(self):
        """The robot or ODE system."""
        return self.robot

    @property
    def is_robot(self) -> bool:
        return hasattr(self.robot, "model")

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.x0.shape[0])

    @property
    def m(self) -> int:
        """Control dimension."""
        return int(self.u_lower.shape[0])

    @property
    def num_variables(self) -> int:
        """N m + 1."""
        return self.N * self.m + 1

    # ------------------------------------------------------------------ pickling
    def __getstate__(self) -> dict:
        """Everything but the per-thread workspaces (Pinocchio ``Data``): they are rebuilt
        on first use where the problem is unpickled. The robot pickles without its visual
        model (see :meth:`tocopt.Robot.__getstate__`).

        A problem with a scene or self-collision does not pickle: its clearance constraint
        holds coal collision objects built from the robot's collision shapes, which the
        robot's pickle leaves behind."""
        if self.__dict__.get("_clearance") is not None:
            import pickle

            raise pickle.PicklingError(
                "a TimeOptimalProblem with a scene or self_collision cannot be pickled (its "
                "coal collision objects stay in this process): solve it here, or send the "
                "problem without obstacles"
            )
        state = dict(self.__dict__)
        del state["_local"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)  # frozen dataclass: no __setattr__
        self.__dict__["_local"] = threading.local()

    @property
    def clearance_constraint(self):
        """The clearance constraint built from ``scene``, ``clearance``, ``self_collision``
        and ``srdf`` (:class:`tocopt.problem.constraints.Clearance`), or None without a scene and
        without self-collision."""
        return self._clearance

    def constraints(self) -> tuple:
        """The path-constraint kinds this problem enforces (see :mod:`tocopt.problem.constraints`):
        joint ranges and speed limits when ``state_limits`` is on; clearance with a scene
        or self-collision."""
        kinds = []
        if self.state_limits:
            from tocopt.problem.constraints import JointRange, JointSpeed

            rng = JointRange.of(self.robot)
            if rng is not None:
                kinds.append(rng)
            spd = JointSpeed.of(self.robot)
            if spd is not None:
                kinds.append(spd)
        if self._clearance is not None:
            kinds.append(self._clearance)
        return tuple(kinds)

    def workspace(self) -> Workspace:
        """This thread's scratch workspace (created on first use)."""
        ws = getattr(self._local, "ws", None)
        if ws is None:
            ws = Workspace(self)
            self._local.ws = ws
        return ws

    def substeps(self, dt: float) -> int:
        """Substeps per interval at interval width dt (of RK4, or of the exponential
        scheme with ``Integrator(scheme="etdrk4")``)."""
        return self.integrator.substeps(dt, self.integration_stiffness)

    # ------------------------------------------------------------------ checks
    def check_controls(self, controls, dt) -> tuple[np.ndarray, float]:
        """Validate (controls (N, m), dt) and return them as (array, float)."""
        U = finite_array(controls, (self.N, self.m), "controls")
        t = finite_scalar(dt, "dt")
        if t <= 0:
            raise InputError(f"dt must be > 0 s, got {t}")
        return U, t

    # ------------------------------------------------------------------ maps
    def rollout(self, controls, dt) -> np.ndarray:
        """States at the interval boundaries, shape (N + 1, n), by fixed-step RK4."""
        U, t = self.check_controls(controls, dt)
        return self.workspace().dynamics.rollout(np.array(self.x0), U, t, self.substeps(t))

    def final_state(self, controls, dt) -> np.ndarray:
        """x_N, shape (n,), for controls (N, m) [N m] and interval width dt [s]."""
        return self.rollout(controls, dt)[-1]

    def linearize(self, controls, dt, method: str | None = None, keep: dict | None = None) -> Linearization:
        """Rollout and interval Jacobians A_k, B_k, c_k (see :class:`Linearization`).

        ``method`` overrides the problem's ``jacobians`` setting. ``keep``: for the
        analytic Jacobians of a robot, filled with the substep states and Jacobians
        (see :func:`tocopt.model.integration.linearize`).
        """
        U, t = self.check_controls(controls, dt)
        method = JacobianMethod.parse(method or self.jacobians, "method")
        dyn = self.workspace().dynamics
        S = self.substeps(t)
        x0 = np.array(self.x0)
        if method is JacobianMethod.ANALYTIC:
            X, A, B, c = dyn.linearize(x0, U, t, S, keep)
        elif method is JacobianMethod.PERTURBATION:
            X, A, B, c = perturbation_linearize(dyn, x0, U, t, S, "forward")
        else:
            X, A, B, c = perturbation_linearize(dyn, x0, U, t, S, "central")
        return Linearization(X, A, B, c)

    def final_state_jacobian(self, controls, dt, method: str | None = None):
        """x_N (n,) and S = dx_N/dp, shape (n, N m + 1), columns [u_0 .. u_{N-1}, dt]."""
        lin = self.linearize(controls, dt, method)
        return lin.final_state, lin.final_state_jacobian()

    def resimulate(self, controls, dt, dense_points: int = 0, rtol=1e-11, atol=1e-12):
        """Re-integrate with scipy's DOP853: (X (N+1, n), t_dense, X_dense).

        The default ``rtol`` 1e-11 is ten times tighter than the solver's own final-state
        check (``StoppingSettings.check_rtol``, 1e-10), so that it can serve as an
        independent reference for that check. See
        :func:`tocopt.model.integration.resimulate`.
        """
        U, t = self.check_controls(controls, dt)
        return resimulate(self.workspace().dynamics, np.array(self.x0), U, t,
                          rtol=rtol, atol=atol, dense_points=dense_points)

    def describe(self) -> dict:
        """Everything needed to rebuild this problem (JSON-ready).

        One entry per field, in field order, except the fields whose metadata says why
        they are not recorded (the inputs that ``x0``, ``xf``, ``u_lower`` and ``u_upper``
        record resolved, and derived or scratch values): a new field is recorded unless
        it says otherwise.
        """
        out = {}
        for f in fields(self):
            if _SKIP in f.metadata:
                continue
            value = getattr(self, f.name)
            convert = f.metadata.get(_AS, plain)
            out[f.metadata.get(_KEY, f.name)] = convert(value)
        return out
