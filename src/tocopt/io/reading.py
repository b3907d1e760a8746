"""Reading result files back: :func:`load` gives the saved :class:`tocopt.Solution`, array
for array (float64 values are read back bit for bit).

Loading rebuilds the robot from its recorded source (a URDF path, or
``example-robot-data:NAME``) with the recorded torque bounds, friction and locked joints,
then the problem. A file that is not a tocopt result, is truncated or corrupt, or whose
robot no longer matches (other joints, or dynamics that do not reproduce the recorded
states) raises :class:`tocopt.InputError`. The layout is the one :mod:`tocopt.io.writing`
writes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from tocopt.errors import InputError
from tocopt.io.writing import FORMAT, FORMAT_VERSION
from tocopt.model.catalog import ROBOTS, robot_file

__all__ = ["load", "solution_from_dict"]

# Relative deviation of re-computed states from the recorded ones above which the robot on
# disk is taken to be a different robot. Same model, same library: ~1e-15.
_REPRODUCE_RTOL = 1e-8


def _scene_arguments(pd: dict) -> dict:
    """The obstacle arguments of a recorded problem ({} for files without them)."""
    if pd.get("scene") is None and not pd.get("self_collision"):
        return {}
    from tocopt.problem.scene import Scene

    scene = None if pd.get("scene") is None else Scene.from_dict(pd["scene"], "result file scene")
    return {"scene": scene, "clearance": float(pd.get("clearance", 0.0)),
            "self_collision": bool(pd.get("self_collision", False)), "srdf": pd.get("srdf")}


def _get(data: dict, dotted: str, where: str) -> Any:
    node: Any = data
    for key in dotted.split("."):
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"{where}: not a complete tocopt result: '{dotted}' is missing")
        node = node[key]
    return node


def _array(data: dict, dotted: str, shape: tuple[int, ...], where: str) -> np.ndarray:
    value = _get(data, dotted, where)
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: '{dotted}' must be numbers of shape {shape}") from None
    if arr.shape != shape:
        raise InputError(f"{where}: '{dotted}' has shape {arr.shape}, expected {shape}")
    return arr


def _find_urdf(system: dict, base_dir: Path | None, where: str) -> Path:
    """The URDF a result refers to: the absolute path recorded at save time, then the
    recorded source relative to the working folder, then relative to the result file's
    folder. The recorded source string is kept when it names the same file, so that the
    rebuilt robot describes itself as the saved one did."""
    source = system.get("source")
    absolute = system.get("urdf_path")
    candidates: list[Path] = []
    if absolute:
        candidates.append(Path(absolute))
    if source:
        candidates.append(Path(source))
        if base_dir is not None and not Path(source).is_absolute():
            candidates.append(base_dir / source)
    # a robot tocopt ships, recorded where an older layout or another install kept it
    shipped = [Path(c).name for c in candidates
               if Path(c).parent.name == "robots" and Path(c).name in ROBOTS.values()]
    candidates += [robot_file(name) for name in dict.fromkeys(shipped)]
    for cand in candidates:
        if cand.is_file():
            if source and Path(source).is_file() and Path(source).resolve() == cand.resolve():
                return Path(source)
            return cand
    listing = ", ".join(f"'{t}'" for t in dict.fromkeys(str(t) for t in candidates)) or "none recorded"
    raise InputError(f"{where}: the robot's URDF is not found (tried {listing})")


def _rebuild_robot(system: dict, base_dir: Path | None, where: str):
    from tocopt.model.robot import Robot

    source = system.get("source")
    if not isinstance(source, str):
        raise InputError(f"{where}: not a complete tocopt result: 'problem.system.source' is missing")
    if source == "ode":
        raise InputError(f"{where}: the problem is an ODESystem, which cannot be rebuilt from a file")
    try:
        bounds = (system["torque_lower"], system["torque_upper"])
        friction = system["friction"]
        locked = system.get("locked_joints", [])
        names = system["joint_names"]
        # recorded since the joint-limits format; older files use the URDF's own
        vlim = system.get("velocity_limit")
        if vlim is not None:
            vlim = [np.inf if v is None else v for v in vlim]
        plim = None
        if system.get("position_lower") is not None and system.get("position_upper") is not None:
            plim = (system["position_lower"], system["position_upper"])
    except KeyError as exc:
        raise InputError(f"{where}: not a complete tocopt result: 'problem.system.{exc.args[0]}' is missing") from None
    for label, value in (("joint_names", names), ("locked_joints", locked)):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise InputError(f"{where}: 'problem.system.{label}' must be a list of joint names, got {value!r:.80}")
    name = system.get("name")
    if name is not None and not isinstance(name, str):
        raise InputError(f"{where}: 'problem.system.name' must be a string, got {name!r:.80}")
    for label in ("urdf_path",):
        if system.get(label) is not None and not isinstance(system.get(label), str):
            raise InputError(f"{where}: 'problem.system.{label}' must be a path string")
    try:
        if source.startswith("example-robot-data:"):
            robot = Robot.from_example_robot_data(
                source.split(":", 1)[1], torque_bounds=bounds, friction=friction,
                velocity_limits=vlim, position_limits=plim,
            )
            origin = source
        else:
            urdf = _find_urdf(system, base_dir, where)
            robot = Robot.from_urdf(
                urdf, torque_bounds=bounds, friction=friction, locked_joints=locked,
                name=system.get("name"), velocity_limits=vlim, position_limits=plim,
            )
            origin = str(urdf)
    except InputError as exc:
        # wrong joint count in the recorded overrides comes out here too
        raise InputError(f"{where}: the recorded robot cannot be rebuilt: {exc}") from None
    if list(robot.joint_names) != list(names):
        raise InputError(
            f"{where}: the robot at {origin} does not match the result: it has "
            f"{robot.nq} joints {robot.joint_names}, the result was computed for "
            f"{len(names)} joints {list(names)}"
        )
    return robot


def solution_from_dict(data: Any, *, where: str = "result", base_dir: str | os.PathLike | None = None,
                       check: bool = True):
    """Rebuild a :class:`tocopt.Solution` from :func:`solution_to_dict`'s output.

    Parameters
    ----------
    data : dict
        The parsed JSON.
    where : str
        Names the origin in error messages (the file path).
    base_dir : path, optional
        Folder against which a relative URDF path is also tried.
    check : bool
        Re-run the fixed-step rollout of the recorded controls on the rebuilt robot and
        refuse the file if it does not reproduce the recorded states (relative deviation
        above 1e-8): the robot's dynamics changed since the result was saved. Also
        re-simulate the controls with DOP853 when the file claims ``converged``, and refuse
        it if they do not reach the goal within the recorded tolerances.

    Returns
    -------
    tocopt.Solution

    Raises
    ------
    InputError
        Not a tocopt result, a newer format, missing or malformed entries (wrong types,
        non-finite numbers), a robot that does not match, or a status its states belie.
        Whatever the content, nothing else is raised.
    """
    try:
        return _solution_from_dict(data, where=where, base_dir=base_dir, check=check)
    except InputError:
        raise
    except (TypeError, ValueError, OverflowError, AttributeError, KeyError, IndexError,
            ZeroDivisionError, RecursionError, MemoryError) as exc:
        # every entry is checked where it is read; this is the net for a shape of file
        # nobody foresaw: still a one-line refusal, never a traceback
        raise InputError(f"{where}: malformed tocopt result ({type(exc).__name__}: {exc})") from None


def _solution_from_dict(data: Any, *, where: str, base_dir, check: bool):
    """:func:`solution_from_dict` without its net for unforeseen exceptions (the same
    parameters, result and InputError)."""
    from tocopt.model.integration import Integrator
    from tocopt.problem.time_optimal import TimeOptimalProblem
    from tocopt.problem.constraints.report import LimitsReport
    from tocopt.solver.solution import FinalStateError, IterationRecord, Solution, StartRecord, Status
    from tocopt.execution.feedback import Gains

    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InputError(
            f"{where}: not a tocopt result file (expected a JSON object with "
            f"\"format\": \"{FORMAT}\", as written by Solution.save)"
        )
    version = data.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise InputError(f"{where}: 'format_version' must be a positive integer, got {version!r}")
    if version > FORMAT_VERSION:
        raise InputError(
            f"{where}: written in result format {version} by tocopt "
            f"{data.get('tocopt_version', '?')}; this tocopt reads format {FORMAT_VERSION} "
            "(upgrade tocopt)"
        )
    base = Path(base_dir) if base_dir is not None else None
    pd = _get(data, "problem", where)
    system = _get(data, "problem.system", where)
    if not isinstance(system, dict):
        raise InputError(f"{where}: 'problem.system' must be an object")
    robot = _rebuild_robot(system, base, where)
    m = robot.nq
    N_value = _get(data, "problem.N", where)
    if isinstance(N_value, bool) or not isinstance(N_value, int) or N_value < 1:
        raise InputError(f"{where}: 'problem.N' must be a positive whole number, got {N_value!r}")
    integ_value = _get(data, "problem.integrator", where)
    if not isinstance(integ_value, dict) or not all(isinstance(k, str) for k in integ_value):
        raise InputError(f"{where}: 'problem.integrator' must be an object of Integrator fields")
    try:
        N = int(N_value)
        x0 = _array(data, "problem.x0", (2 * m,), where)
        xf = _array(data, "problem.xf", (2 * m,), where)
        ul = _array(data, "problem.u_lower", (m,), where)
        uu = _array(data, "problem.u_upper", (m,), where)
        dtb = _array(data, "problem.dt_bounds", (2,), where)
        integ = integ_value
        # files written before the torque margin: planned bounds = the given ones
        margin = pd.get("torque_margin", 0.0)
        if margin:
            ul = _array(data, "problem.u_lower_physical", (m,), where)
            uu = _array(data, "problem.u_upper_physical", (m,), where)
        problem = TimeOptimalProblem.from_states(
            robot, x0, xf, N, (float(dtb[0]), float(dtb[1])),
            control_bounds=(ul, uu), torque_margin=margin,
            integrator=Integrator(**integ),
            jacobians=pd.get("jacobians", "analytic"),
            check_feasibility=False,
            # files written before joint limits were enforced: the old problem
            state_limits=bool(pd.get("state_limits", False)),
            **_scene_arguments(pd),
        )
    except InputError as exc:
        raise InputError(f"{where}: the recorded problem cannot be rebuilt: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: malformed problem description ({exc})") from None

    res = _get(data, "result", where)
    n = 2 * m
    controls = _array(data, "result.controls", (N, m), where)
    states = _array(data, "result.states", (N + 1, n), where)
    weights = _array(data, "result.weights", (n,), where)
    fse = _get(data, "result.final_state_error", where)
    try:
        status = Status(res["status"])
        error = FinalStateError(
            residual=_array(data, "result.final_state_error.residual", (n,), where),
            residual_resimulated=_array(data, "result.final_state_error.residual_resimulated", (n,), where),
            position=float(fse["position"]),
            velocity=float(fse["velocity"]),
            integration=float(fse["integration"]),
        )
        history = tuple(IterationRecord(**rec) for rec in res["history"])
        dt = float(res["dt"])
        solution = Solution(
            problem=problem,
            controls=controls,
            dt=dt,
            states=states,
            status=status,
            message=str(res["message"]),
            final_state_error=error,
            iterations=int(res["iterations"]),
            history=history,
            rollouts=int(res["rollouts"]),
            linearizations=int(res["linearizations"]),
            qp_counts={str(k): int(v) for k, v in dict(res.get("qp_counts", {})).items()},
            wall_time=float(res["wall_time"]),
            weights=weights,
            settings=dict(_get(data, "settings", where)),
            initial_guess=dict(_get(data, "initial_guess", where)),
            limits=None if res.get("limits") is None else LimitsReport.from_dict(res["limits"]),
            starts=tuple(StartRecord.from_dict(r) for r in res.get("starts", ())),
            # files written before gains were saved hold none
            gains=None if res.get("gains") is None else Gains.from_dict(
                res["gains"], N, m, n, f"{where}: 'result.gains'"),
        )
    except KeyError as exc:
        raise InputError(f"{where}: not a complete tocopt result: 'result.{exc.args[0]}' is missing") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: malformed result entry ({exc})") from None
    if not (dt > 0 and np.isfinite(dt)):
        raise InputError(f"{where}: 'result.dt' must be a positive number of seconds, got {dt!r}")
    for label, arr in (("result.controls", controls), ("result.states", states), ("result.weights", weights),
                       ("result.final_state_error.residual", error.residual),
                       ("result.final_state_error.residual_resimulated", error.residual_resimulated)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{where}: '{label}' holds non-finite numbers (NaN or infinity)")
    for label in ("position", "velocity", "integration"):
        value = getattr(error, label)
        if not (np.isfinite(value) and value >= 0):
            raise InputError(f"{where}: 'result.final_state_error.{label}' must be a finite number >= 0, got {value!r}")

    if check:
        X = problem.rollout(controls, dt)
        dev = float(np.max(np.abs(X - states)))
        scale = 1.0 + float(np.max(np.abs(states)))
        if not dev <= _REPRODUCE_RTOL * scale:
            raise InputError(
                f"{where}: the robot from {robot.source} does not reproduce the recorded motion "
                f"(states differ by up to {dev:.3g}): its inertias or geometry changed since the "
                "result was saved (load(..., check=False) to read the file anyway)"
            )
        _check_status_claim(solution, where)
    return solution


def _check_status_claim(solution, where: str) -> None:
    """A file that says ``converged`` must hold controls that reach the goal: re-simulate
    them with DOP853 (as the solver's own final check does) and compare with the recorded
    tolerances, as the states were compared with the controls."""
    from tocopt.solver.solution import Status

    if solution.status is not Status.CONVERGED:
        return
    penalty = solution.settings.get("penalty", {}) if isinstance(solution.settings, dict) else {}
    try:
        tol_p = float(penalty.get("tol_position", 1e-4))
        tol_v = float(penalty.get("tol_velocity", 1e-4))
    except (TypeError, ValueError, AttributeError):
        raise InputError(f"{where}: 'settings.penalty' tolerances must be numbers") from None
    if not (np.isfinite(tol_p) and np.isfinite(tol_v) and tol_p > 0 and tol_v > 0):
        raise InputError(f"{where}: 'settings.penalty' tolerances must be finite numbers > 0")
    problem = solution.problem
    X, _, _ = problem.resimulate(solution.controls, solution.dt)
    r = X[-1] - np.asarray(problem.xf)
    m = problem.m
    pos, vel = float(np.max(np.abs(r[:m]))), float(np.max(np.abs(r[m:])))
    # 10x: the recorded check ran at rtol 1e-10, this one at the default tolerances
    if not (pos <= 10 * tol_p and vel <= 10 * tol_v):
        raise InputError(
            f"{where}: records status 'converged', but its controls end {pos:.3g} rad and "
            f"{vel:.3g} rad/s from the goal (tolerances {tol_p:g} rad, {tol_v:g} rad/s): the file "
            "was edited or corrupted"
        )


def load(path: str | os.PathLike, *, check: bool = True):
    """Read a result file written by :meth:`Solution.save` back into a Solution.

    The robot is rebuilt from its recorded source: the URDF (tried at its absolute path
    at save time, then at the recorded path relative to the working folder, then relative
    to the result file's folder) or the example-robot-data name, with the recorded torque
    bounds, friction and locked joints.

    Parameters
    ----------
    path : str or PathLike
    check : bool
        Refuse the file if the rebuilt robot does not reproduce the recorded states (see
        :func:`solution_from_dict`).

    Returns
    -------
    tocopt.Solution
        Equal to the saved one: ``np.array_equal`` on controls, states, weights and the
        final-state residuals, identical dt, status, history and counters.

    Raises
    ------
    InputError
        The file is missing, not JSON (truncated, corrupt), not a tocopt result, of a newer
        format, or its robot does not match.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"result file not found: '{p}'")
    try:
        with open(p, encoding="utf-8") as f:
            data = json.load(f, parse_constant=_no_constant, parse_float=_finite_float, parse_int=_short_int)
    except _BadNumber as exc:
        raise InputError(f"{p}: {exc}") from None
    except RecursionError:
        raise InputError(f"{p}: not a tocopt result file (nested too deeply)") from None
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a tocopt result file (not UTF-8 text)") from None
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{p}: not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}); "
            "the file is truncated or corrupt"
        ) from None
    return solution_from_dict(data, where=str(p), base_dir=p.parent, check=check)


class _BadNumber(ValueError):
    pass


def _no_constant(name: str):
    raise _BadNumber(f"holds {name}, which a result file never does (non-finite numbers are refused)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not np.isfinite(value):
        raise _BadNumber(f"holds the number {text[:40]}, beyond the float range")
    return value


def _short_int(text: str) -> int:
    # a result's integers are counts and indices; Python refuses > 4300 digits slowly
    if len(text) > 30:
        raise _BadNumber(f"holds a {len(text)}-digit integer; a result's integers are counts")
    return int(text)
