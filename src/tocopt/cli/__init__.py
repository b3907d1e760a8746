"""The ``tocopt`` command.

::

    tocopt solve ROBOT --q0 A B ... --qf A B ... [--deg] [-N 20] [--dt-bounds MIN MAX]
                 [--preset default|paper] [--friction K] [--torque-limit U ...] [--starts K|NAME ...]
                 [--restarts NAME ...|none] [--workers K] [--abandon-after K]
                 [--torque-margin S] [--out DIR] [--no-replay]
    tocopt solve --example mk2|2dof|mk2-narrow|2dof-narrow [-N ...] [--out DIR]
    tocopt replay RESULT.json [--html FILE]
    tocopt batch TASKS --robot R --out DIR [--scheduler ADDR] [--workers K]
    tocopt map ROBOT --joints 1 2 [--grid 15] [--out DIR]
    tocopt export RESULT --rate HZ --format csv|parquet|ros [--with-gains] [--force] --out PATH
    tocopt robustness RESULT [--samples 100] [--mass-error 0.05] [--friction-error 0.2] [--out DIR]

``batch`` and ``map`` are described in :mod:`tocopt.cli.batch_commands`.

``ROBOT`` is the name of a robot shipped with tocopt (mk2, two_link) or of an
example-robot-data arm (ur3, ur5, ur10, panda), or the path of a URDF file: an argument
is a path when it contains ``/`` or ends in ``.urdf`` (``./ur5`` is a file or folder,
``ur5`` the arm).
``solve`` writes ``result.json``, ``result.csv``, ``controls.png``, ``positions.png``,
``velocities.png`` and ``replay.html`` into DIR (each file atomically), prints one progress
line per iteration on stderr and a summary on stdout.

Exit codes: 0 converged; 1 the solve ended without converging (files written, the status
recorded in them); 2 bad arguments or input (one line ``tocopt: error: ...`` on stderr);
130 / 143 / 129 interrupted by SIGINT (Ctrl-C) / SIGTERM / SIGHUP, i.e. 128 + the signal
number: the three are handled alike, the best iterate so far is written with status
``interrupted`` (result.json first; a second signal while it is written is held until it
is complete, then stops the remaining files).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Sequence

import numpy as np

from tocopt.errors import InputError
from tocopt.cli.terminal import say
from tocopt.cli.exit_codes import (EXIT_HANGUP, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_OK,
                         EXIT_TERMINATED, EXIT_USAGE)

__all__ = ["main", "EXIT_OK", "EXIT_NOT_CONVERGED", "EXIT_USAGE", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED", "EXIT_HANGUP"]


# The signals a solve treats as "stop and keep the best iterate".
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class _StopSignals:
    """SIGINT, SIGTERM and SIGHUP all become a KeyboardInterrupt, at most once at a time.

    ``raising`` (the solve): the first signal raises KeyboardInterrupt and switches to
    holding, so that a second signal cannot break the solver's wrap-up of the best
    iterate. ``holding`` (the files being written): signals are only recorded, and
    :meth:`checkpoint`, called between files, raises for one. A KeyboardInterrupt raised
    inside a file's writing would land wherever Python code runs next, possibly inside a
    C extension's argument conversion (matplotlib's pybind11 transforms), which turns it
    into an unrelated TypeError.
    """

    def __init__(self):
        self.first: int | None = None   # the first signal received (the exit code)
        self.pending = False            # a signal arrived while holding
        self.holding = False
        self._previous: dict = {}

    def _handler(self, signum, frame):
        if self.first is None:
            self.first = signum
        if self.holding:
            self.pending = True
            return
        self.holding = True
        raise KeyboardInterrupt

    def install(self):
        for sig in _STOP_SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._handler)
            except (ValueError, OSError):  # pragma: no cover - not the main thread
                pass
        return self

    def restore(self):
        for sig, old in self._previous.items():
            signal.signal(sig, old)
        self._previous.clear()

    def hold(self):
        self.holding = True

    def checkpoint(self):
        """Raise KeyboardInterrupt for a signal held so far; keep holding."""
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt

    @property
    def exit_code(self) -> int:
        return 128 + int(self.first if self.first is not None else signal.SIGINT)


class _UsageError(Exception):
    """A bad command line: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, with errors as one line ``tocopt: error: ...`` instead of usage + error."""

    def error(self, message: str):  # noqa: D401 - argparse's API
        raise _UsageError(message)


def _numbers(values: Sequence[str] | None, option: str) -> list[float] | None:
    """``--q0 0 0.5 1`` or ``--q0 0,0.5,1`` as floats."""
    if values is None:
        return None
    out = []
    for item in values:
        for part in str(item).replace(",", " ").split():
            try:
                x = float(part)
            except ValueError:
                raise _UsageError(f"{option}: {part!r} is not a number") from None
            if not math.isfinite(x):
                raise _UsageError(f"{option}: {part!r} is not a finite number")
            out.append(x)
    if not out:
        raise _UsageError(f"{option} needs one angle per joint")
    return out


def _whole(text: str) -> int:
    """A whole-number option: ASCII digits only (``int`` also reads ``'٣'``, and fails on
    ``'²'`` or 5000 digits outside argparse's message), at most 18 of them."""
    if not re.fullmatch(r"[+-]?[0-9]{1,18}", text):
        raise argparse.ArgumentTypeError(f"{text!r:.40} is not a whole number (digits 0-9)")
    return int(text)


def _build_parser() -> _Parser:
    from tocopt._version import __version__

    parser = _Parser(
        prog="tocopt",
        description="Time-optimal point-to-point motions for robot arms with "
        "piecewise-constant torques.",
    )
    parser.add_argument("--version", action="version", version=f"tocopt {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="{solve,replay,batch,map,export,robustness}", parser_class=_Parser)

    s = sub.add_parser("solve", help="solve a time-optimal rest-to-rest motion and write the results")
    s.add_argument("robot", nargs="?", metavar="ROBOT",
                   help="a robot shipped with tocopt (mk2, two_link), an example-robot-data "
                   "arm (ur3, ur5, ur10, panda), or a URDF file: a path ending in .urdf or "
                   "containing / (./ur5 is a file, ur5 the arm)")
    s.add_argument("--example", metavar="NAME",
                   help="a case of the paper: mk2, 2dof (also mk2-narrow, 2dof-narrow)")
    s.add_argument("--q0", nargs="+", metavar="ANGLE", help="start configuration, one angle per joint [rad]")
    s.add_argument("--qf", nargs="+", metavar="ANGLE", help="goal configuration, one angle per joint [rad]")
    s.add_argument("--deg", action="store_true", help="--q0 and --qf are in degrees")
    s.add_argument("-N", type=_whole, default=None, metavar="N", help="number of control intervals (default 20)")
    s.add_argument("--dt-bounds", nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="bounds on the interval width dt [s] (default 0.005 0.25)")
    s.add_argument("--preset", choices=("default", "paper"), default="default",
                   help="solver settings: 'paper' is section 3 of the paper exactly")
    s.add_argument("--friction", nargs="+", metavar="K", default=None,
                   help="viscous friction [N m s/rad], one value for all joints or one per joint "
                   "(default: the URDF's <dynamics damping>)")
    s.add_argument("--no-limits", action="store_true",
                   help="do not enforce the joint ranges and speed limits (torque bounds only: "
                   "the behaviour before joint limits were enforced)")
    s.add_argument("--velocity-limits", nargs="+", metavar="V", default=None,
                   help="joint speed limits [rad/s], one value for all joints or one per joint "
                   "(default: the URDF's <limit velocity>)")
    s.add_argument("--torque-limit", nargs="+", metavar="U", default=None,
                   help="torque limits [N m], bounds -U..U, one value for all joints or one per "
                   "joint (default: the URDF's <limit effort>; as u_max in batch tables)")
    s.add_argument("--max-iterations", type=_whole, default=None, metavar="K",
                   help="iteration limit (default 500)")
    s.add_argument("--starts", nargs="+", metavar="K|NAME", default=None,
                   help="solve from several initial guesses and keep the best: a count, or "
                   "names among paper, interpolated, projected, bang-bang, random:SEED (default 1: the "
                   "paper's start only; each extra start is one more whole solve)")
    s.add_argument("--restarts", nargs="+", metavar="NAME", default=None,
                   help="starts to go on from when a start is abandoned far from the goal, "
                   "in order (default bang-bang projected; 'none': never restart; not made on problems "
                   "with joint limits or obstacles)")
    s.add_argument("--workers", type=_whole, default=None, metavar="K",
                   help="run up to K of the starts at once, each in a process of its own "
                   "(default 1: one after another; the same runs, decided alike, in less "
                   "wall time where cores are free)")
    s.add_argument("--abandon-after", type=_whole, default=None, metavar="K",
                   help="abandon a start still far from the goal after K iterations "
                   "(default 100; 0: never)")
    # options that are no longer settings: refused with what replaced them
    s.add_argument("--second-opinion", default=None, help=argparse.SUPPRESS)
    s.add_argument("--resume-below", default=None, help=argparse.SUPPRESS)
    s.add_argument("--torque-margin", type=float, default=None, metavar="S",
                   help="share of each joint's torque range kept for feedback, in [0, 1): "
                   "plan within the bounds shrunk to 1 - S of their width (default 0)")
    s.add_argument("--with-gains", action="store_true",
                   help="also save feedback LQR gains (default weights) in result.json, for "
                   "tocopt export --with-gains and tocopt robustness")
    s.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default results/<example> or results/<robot name>)")
    s.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    s.add_argument("--package-dir", action="append", default=None, metavar="DIR",
                   help="a folder where the URDF's package:// meshes are found (repeatable; "
                   "default: the URDF's folder)")
    s.add_argument("--scene", metavar="FILE", default=None,
                   help="obstacles: a YAML or JSON scene file (format: docs/guide/obstacles.md)")
    s.add_argument("--clearance", type=float, default=None, metavar="M",
                   help="smallest distance kept to the obstacles (and, with --self-collision, "
                   "between the robot's own bodies) [m] (default 0)")
    s.add_argument("--self-collision", action="store_true",
                   help="keep the robot's non-adjacent collision bodies apart")
    s.add_argument("--srdf", metavar="FILE", default=None,
                   help="an SRDF whose disabled collision pairs are left out (with --self-collision)")

    r = sub.add_parser("replay", help="replay a result in 3D (live meshcat viewer or an HTML page)")
    r.add_argument("result", metavar="RESULT.json", help="a result file written by tocopt solve")
    r.add_argument("--html", metavar="FILE", default=None,
                   help="write a standalone HTML page instead of starting a viewer")
    r.add_argument("--speed", type=float, default=0.25,
                   help="playback speed relative to real time (default 0.25)")
    r.add_argument("--open", action="store_true", help="also open the viewer in the web browser")
    r.add_argument("--host", default=None, metavar="ADDRESS",
                   help="the loopback address of the live viewer (default 127.0.0.1; also ::1 "
                   "or localhost). It is never served to the network (it has no "
                   "authentication): to watch from another machine, forward the port with "
                   "ssh -L")

    from tocopt.cli.batch_commands import add_parsers
    from tocopt.cli import export, robustness

    add_parsers(sub)
    export.add_parsers(sub)
    robustness.add_parsers(sub)
    return parser


# --------------------------------------------------------------------------- solve
def _per_joint(values: list[float], robot, option: str) -> list[float]:
    """``values`` given for all joints at once (one value) or one per joint, as one per joint."""
    if len(values) == 1:
        values = values * robot.nq
    if len(values) != robot.nq:
        raise _UsageError(
            f"{option} has {len(values)} values; robot {robot.name!r} has "
            f"{robot.nq} joints ({', '.join(robot.joint_names)}): give one, or one per joint"
        )
    return values


def _with_speed_limits(robot, load, speeds):
    """``robot`` reloaded with --velocity-limits (one value for all joints, or one each)."""
    if speeds is None:
        return robot
    return load(velocity_limits=_per_joint(speeds, robot, "--velocity-limits"))


def _torque_bounds(torques, robot):
    """The problem's control_bounds from --torque-limit [N m], or None for the URDF's:
    symmetric, as a batch table's u_max."""
    if torques is None:
        return None
    upper = _per_joint(torques, robot, "--torque-limit")
    return (tuple(-u for u in upper), tuple(upper))


def _load_robot(spec: str, friction, package_dirs=(), speeds=None):
    """A robot shipped with tocopt (mk2, two_link), an example-robot-data arm (ur3, ur5,
    ur10, panda) or a URDF file; ``speeds``: --velocity-limits. The argument is a path
    only if it looks like one (:func:`looks_like_path`): a folder ``ur5`` in the working
    directory does not hide the arm."""
    from tocopt.problem.paper_cases import ROBOTS, robot_file
    from tocopt.model.robot import EXAMPLE_ROBOTS, Robot
    from tocopt.cli.robot_argument import looks_like_path, not_found_message

    path, as_path = Path(spec), looks_like_path(spec)
    if as_path and path.is_file():
        def load(**kw):
            return Robot.from_urdf(path, friction=friction, package_dirs=package_dirs, **kw)

        return _with_speed_limits(load(), load, speeds)
    if not as_path and spec.lower() in ROBOTS:
        if package_dirs:
            raise _UsageError("--package-dir is for URDF files; the robots tocopt ships need none")
        def load(**kw):
            return Robot.from_urdf(robot_file(spec.lower()), friction=friction, **kw)

        return _with_speed_limits(load(), load, speeds)
    if not as_path and spec.lower() in EXAMPLE_ROBOTS:
        if package_dirs:
            raise _UsageError("--package-dir is for URDF files; the example-robot-data arms find their meshes")

        def load(**kw):
            return Robot.from_example_robot_data(spec.lower(), friction=friction, **kw)

        return _with_speed_limits(load(), load, speeds)
    raise InputError(not_found_message(spec, sorted(ROBOTS) + sorted(EXAMPLE_ROBOTS)))


def safe_folder_name(name: str, default: str = "robot") -> str:
    """One safe path component from a robot's name (which comes from the URDF, i.e. from
    the file's content): letters, digits, ``.``, ``_`` and ``-`` kept, every other run of
    characters (``/``, ``\\``, spaces, control characters) replaced by ``_``, no leading
    dot and no ``..`` (so never a step up), at most 64 characters; ``default`` if nothing is left."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]+|\.{2,}", "_", str(name))
    cleaned = re.sub(r"_{2,}", "_", cleaned).strip("._")
    return cleaned[:64].rstrip("._") or default


def _degrees_hint(args, exc: InputError) -> InputError:
    """The range error, with a hint when the angles look like degrees given without --deg."""
    if args.deg or "URDF range" not in str(exc):
        return exc
    values = (_numbers(args.q0, "--q0") or []) + (_numbers(args.qf, "--qf") or [])
    if any(abs(v) > 2 * math.pi for v in values):
        return InputError(f"{exc}; the angles look like degrees: add --deg")
    return exc


def _setup(args) -> tuple:
    """(problem, output folder) from the solve arguments."""
    problem, out = _setup_motion(args)
    scene, clearance = getattr(args, "scene", None), getattr(args, "clearance", None)
    self_collision, srdf = getattr(args, "self_collision", False), getattr(args, "srdf", None)
    if clearance is not None and scene is None and not self_collision:
        raise _UsageError("--clearance needs --scene FILE or --self-collision")
    if srdf is not None and not self_collision:
        raise _UsageError("--srdf is read with --self-collision only")
    if getattr(args, "torque_margin", None):
        problem = problem.replace(torque_margin=args.torque_margin)
    if scene is not None or self_collision:
        problem = problem.replace(scene=scene, clearance=0.0 if clearance is None else clearance,
                                  self_collision=self_collision, srdf=srdf)
    return problem, out


def _setup_motion(args) -> tuple:
    """(problem without obstacles, output folder) from the solve arguments."""
    from tocopt.problem.time_optimal import TimeOptimalProblem

    friction = _numbers(args.friction, "--friction")
    if friction is not None and len(friction) == 1:
        friction = friction[0]
    dt_bounds = None
    if args.dt_bounds is not None:
        dt_bounds = _numbers(args.dt_bounds, "--dt-bounds")
        if len(dt_bounds) != 2:
            raise _UsageError("--dt-bounds needs two numbers MIN MAX [s]")
        if not (0 < dt_bounds[0] <= dt_bounds[1]):
            raise _UsageError(f"--dt-bounds must satisfy 0 < MIN <= MAX, got {dt_bounds[0]:g} {dt_bounds[1]:g}")
    if args.N is not None and args.N < 1:
        raise _UsageError(f"-N must be a positive number of control intervals, got {args.N}")
    speeds = _numbers(args.velocity_limits, "--velocity-limits")
    if speeds is not None and min(speeds) <= 0:
        raise _UsageError(f"--velocity-limits must be > 0 rad/s, got {min(speeds):g}")
    if speeds is not None and args.no_limits:
        raise _UsageError("--velocity-limits has no effect with --no-limits; give one of them")
    torques = _numbers(args.torque_limit, "--torque-limit")
    if torques is not None and min(torques) <= 0:
        raise _UsageError(f"--torque-limit must be > 0 N m on every joint (the bounds are "
                          f"-U..U), got {min(torques):g}")
    state_limits = not args.no_limits

    if args.example is not None:
        from tocopt.problem.paper_cases import EXAMPLES, ROBOTS_DIR, example_problem
        from tocopt.model.robot import Robot

        if args.robot is not None:
            raise _UsageError("give either ROBOT or --example, not both")
        if args.q0 is not None or args.qf is not None:
            raise _UsageError(f"--example {args.example} sets q0 and qf; leave out --q0/--qf")
        if args.example not in EXAMPLES:
            raise _UsageError(f"unknown example {args.example!r}; choose one of {', '.join(EXAMPLES)}")
        urdf = ROBOTS_DIR / EXAMPLES[args.example]["urdf"]
        if not urdf.is_file():
            raise InputError(f"example {args.example!r} needs {urdf}, which does not exist")
        def load(**kw):
            return Robot.from_urdf(urdf, friction=friction, package_dirs=args.package_dir or (), **kw)

        robot = _with_speed_limits(load(), load, speeds)
        bounds = _torque_bounds(torques, robot)
        problem = example_problem(args.example, N=args.N, dt_bounds=dt_bounds, robot=robot)
        if not state_limits or bounds is not None:
            problem = problem.replace(state_limits=state_limits, control_bounds=bounds)
        out = Path(args.out) if args.out else Path("results") / args.example
        return problem, out

    if args.robot is None:
        raise _UsageError("give a ROBOT (URDF file or ur3/ur5/ur10/panda) or --example NAME")
    robot = _load_robot(args.robot, friction, args.package_dir or (), speeds)
    bounds = _torque_bounds(torques, robot)
    m = robot.nq
    q = {}
    for name in ("q0", "qf"):
        values = _numbers(getattr(args, name), f"--{name}")
        if values is None:
            raise _UsageError(f"--{name} is required: {m} angles, one per joint ({', '.join(robot.joint_names)})")
        if len(values) != m:
            raise _UsageError(
                f"--{name} has {len(values)} angle{'s' if len(values) != 1 else ''}; robot "
                f"{robot.name!r} has {m} joints ({', '.join(robot.joint_names)})"
            )
        q[name] = np.radians(values) if args.deg else np.array(values)
    try:
        problem = TimeOptimalProblem(
            robot, q["q0"], q["qf"], N=20 if args.N is None else args.N,
            dt_bounds=(0.005, 0.25) if dt_bounds is None else tuple(dt_bounds),
            state_limits=state_limits, control_bounds=bounds,
        )
    except InputError as exc:
        hinted = _degrees_hint(args, exc)
        if hinted is exc:
            raise
        raise hinted from None
    # the robot's name is the file's content: never let it choose where files go
    out = Path(args.out) if args.out else Path("results") / safe_folder_name(robot.name)
    return problem, out


def _check_replay_possible(robot) -> None:
    """replay.html needs the robot's shapes: refuse before the solve, not after it."""
    if getattr(robot, "visual_model", None) is None:
        raise InputError(
            f"the meshes of {robot.source} were not found, so replay.html cannot be drawn: "
            "give the folder that holds its package:// meshes with --package-dir DIR, or "
            "leave out the replay with --no-replay"
        )


def _progress(rec) -> None:
    # the starts of a multi-start solve may run at once: each line names its start
    tag = f"[{rec.start}] " if rec.start else ""
    say(
        f"{tag}iter {rec.iteration:4d}  {rec.method:2s}  J = {rec.J:.9e}  t_f = {rec.t_final:.6f} s  "
        f"residual = {rec.residual:.3e}"
    )


def _solve(args) -> int:
    from tocopt import solve
    from tocopt.io.folder_lock import lock_folder
    from tocopt.solver.settings import SolverSettings
    from tocopt.solver.solution import Status

    problem, out = _setup(args)
    settings = SolverSettings.preset(args.preset)
    changes = {"callback": _progress}
    if args.max_iterations is not None:
        if args.max_iterations < 1:
            raise _UsageError(f"--max-iterations must be >= 1, got {args.max_iterations}")
        changes["max_iterations"] = args.max_iterations
    if args.starts is not None:
        from tocopt.multistart.starts import MAX_STARTS, check_spec

        spec = args.starts
        if len(spec) == 1 and spec[0].isascii() and spec[0].isdigit():
            if len(spec[0]) > 19:
                raise _UsageError(f"--starts {spec[0][:19]}...: at most {MAX_STARTS} starts "
                                  "(each start is one more whole solve)")
            spec = int(spec[0])
        check_spec(spec)
        changes["starts"] = spec if isinstance(spec, int) else tuple(spec)
    if args.workers is not None:
        if args.workers < 1:
            raise _UsageError(f"--workers must be >= 1 (1: one start after another), got "
                              f"{args.workers}")
        changes["workers"] = args.workers
    if args.abandon_after is not None:
        if args.abandon_after < 0:
            raise _UsageError(f"--abandon-after must be >= 0 (0: never), got {args.abandon_after}")
        changes["abandon_after"] = args.abandon_after
    for option, field_name in (("--second-opinion", "second_opinion"),
                               ("--resume-below", "resume_below")):
        if getattr(args, field_name) is not None:
            from tocopt.solver.retired_settings import RETIRED

            raise _UsageError(f"{option} is no longer an option: "
                              f"{RETIRED['SolverSettings'][field_name]}")
    if args.restarts is not None:
        from tocopt.multistart.starts import check_spec

        names = () if args.restarts == ["none"] else tuple(args.restarts)
        if names:
            check_spec(names)
        changes["restarts"] = names
    settings = settings.replace(**changes)
    robot = problem.robot
    if not args.no_replay:
        _check_replay_possible(robot)
        from tocopt.viz.meshcat_replay import external_meshes

        for path in external_meshes(robot):
            say(f"tocopt: warning: replay.html embeds {path}, which is outside the URDF's "
                "folder and the package folders")
    signals = _StopSignals().install()
    try:
        # the output folder is checked and locked before the solve: a file, a read-only
        # folder or another solve writing there is reported now, not after the work
        with lock_folder(out, wait=False):
            return _solve_locked(args, problem, settings, out, signals, solve, Status)
    finally:
        signals.restore()


def _solve_locked(args, problem, settings, out, signals, solve, Status) -> int:
    from tocopt.viz.outputs import write_outputs

    robot = problem.robot
    say(
        f"tocopt: solving {robot.name} ({robot.nq} joints, from {robot.source}), N = {problem.N}, "
        f"dt in [{problem.dt_bounds[0]:g}, {problem.dt_bounds[1]:g}] s, preset {args.preset}"
        + (f", torque margin {problem.torque_margin:g}" if problem.torque_margin else "")
    )
    try:
        solution = solve(problem, settings)
        if args.with_gains:  # one linearisation, before anything is written
            solution = solution.with_gains()
    except KeyboardInterrupt:
        # raised outside the iterations (set-up or the final re-simulation): no iterate
        say("tocopt: interrupted before a result was available; nothing written")
        return signals.exit_code
    # result.json first, with every stop signal held until it is complete. The plotting
    # and replay stacks are imported with the signals still held: a KeyboardInterrupt in
    # the middle of importing their C extensions (matplotlib, zmq under meshcat) can leave
    # one half set up. That is the likely cause of an abort at interpreter exit (SIGABRT
    # instead of exit code 130) seen once, with a second Ctrl-C 0.1 s after the first.
    # The signals stay held while the files are written and are honoured between files:
    # every file on disk is whole, and no KeyboardInterrupt is raised inside matplotlib's
    # or meshcat's code.
    signals.hold()
    written: list = []

    def checkpoint(done: list) -> None:
        written[:] = done
        signals.checkpoint()

    try:
        with warnings.catch_warnings():  # the external meshes were named before the solve
            warnings.filterwarnings("ignore", message="replay page embeds")
            written = write_outputs(solution, out, replay=not args.no_replay,
                                    checkpoint=checkpoint)
    except KeyboardInterrupt:
        say(f"tocopt: interrupted while writing into {out}; written completely: "
            f"{', '.join(p.name for p in written)}")
        return signals.exit_code
    print(solution.summary())
    print(f"written to {out}/: {', '.join(p.name for p in written)}")
    if signals.first is not None or solution.status is Status.INTERRUPTED:
        return signals.exit_code
    if solution.status is Status.CONVERGED:
        return EXIT_OK
    return EXIT_NOT_CONVERGED


# --------------------------------------------------------------------------- replay
def _headless() -> bool:
    """No display to open a browser on (Linux/BSD without X11 or Wayland)."""
    return (sys.platform.startswith(("linux", "freebsd", "openbsd"))
            and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"))


def _replay(args) -> int:
    from tocopt.io.reading import load
    from tocopt.viz.meshcat_replay import LOOPBACK, loopback_host, play, to_html

    if args.html and args.host is not None:
        raise _UsageError("--host is for the live viewer; --html writes a file and serves nothing")
    host = loopback_host(LOOPBACK if args.host is None else args.host)  # before any work
    solution = load(args.result)
    if args.html:
        path = to_html(solution, args.html, speed=args.speed)
        print(f"replay written to {path}")
        return EXIT_OK
    open_browser = args.open
    if open_browser and _headless():
        say("tocopt: --open: no display on this machine (DISPLAY and WAYLAND_DISPLAY are "
            "unset), so no browser is opened; open the URL below from a machine with one")
        open_browser = False
    signals = _StopSignals().install()
    replay = None
    try:
        replay = play(solution, speed=args.speed, open_browser=False, host=host)
        print(f"meshcat viewer: {replay.url}  (t_f = {solution.t_final:.4f} s at speed "
              f"{args.speed:g}; Ctrl-C to stop)", flush=True)
        if open_browser:
            import webbrowser

            if not webbrowser.open(replay.url, new=2):
                say("tocopt: --open: no web browser found; open the URL yourself")
        while replay.running:
            time.sleep(0.2)
        say("tocopt: the meshcat server stopped")
        return EXIT_NOT_CONVERGED
    except KeyboardInterrupt:
        return EXIT_OK if signals.first in (None, signal.SIGINT) else signals.exit_code
    finally:
        if replay is not None:
            replay.close()
        signals.restore()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tocopt`` command; returns the exit code (see the module docstring)."""
    from tocopt import startup

    previous_showwarning = warnings.showwarning
    warnings.showwarning = _one_line_warning
    try:
        startup.release()  # from here on a stop signal is this function's to answer
        parser = _build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_USAGE
        if args.command == "solve":
            return _solve(args)
        if args.command in ("batch", "map"):
            from tocopt.cli.batch_commands import run

            return run(args, _UsageError, load_robot=_load_robot, numbers=_numbers)
        if args.command in ("export", "robustness"):
            from importlib import import_module

            return import_module(f".{args.command}", __name__).run(args)
        return _replay(args)
    except (_UsageError, InputError) as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        say(f"tocopt: error: {message}")
        return EXIT_USAGE
    except OSError as exc:
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        say(f"tocopt: error: cannot read or write{where}: {exc.strerror or exc}")
        return EXIT_USAGE
    except KeyboardInterrupt:
        say("tocopt: interrupted")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # pragma: no cover - `tocopt ... | head`
        return EXIT_OK
    finally:
        warnings.showwarning = previous_showwarning


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Python warnings (slow solve ahead, large memory, a viewer exposed to the network,
    meshes outside the package folders) as one line ``tocopt: warning: ...`` on stderr."""
    text = " ".join(str(message).split())
    say(f"tocopt: warning: {text}", file)
