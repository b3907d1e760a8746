"""The ``tocopt`` command.

::

    tocopt solve ROBOT --q0 A B ... --qf A B ... [--deg] [-N 20] [--dt-bounds MIN MAX]
                 [--preset default|paper] [--friction K] [--out DIR] [--no-replay]
    tocopt solve --example mk2|2dof|mk2-narrow|2dof-narrow [-N ...] [--out DIR]
    tocopt replay RESULT.json [--html FILE]

``ROBOT`` is a URDF file or the name of an example-robot-data arm (ur3, ur5, ur10, panda).
``solve`` writes ``result.json``, ``result.csv``, ``controls.png``, ``positions.png``,
``velocities.png`` and ``replay.html`` into DIR (each file atomically), prints one progress
line per iteration on stderr and a summary on stdout.

Exit codes: 0 converged; 1 the solve ended without converging (files written, the status
recorded in them); 2 bad arguments or input (one line ``tocopt: error: ...`` on stderr);
130 interrupted by Ctrl-C (the best iterate so far is written with status
``interrupted``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import InputError

__all__ = ["main", "EXIT_OK", "EXIT_NOT_CONVERGED", "EXIT_USAGE", "EXIT_INTERRUPTED"]

EXIT_OK = 0
EXIT_NOT_CONVERGED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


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


def _build_parser() -> _Parser:
    parser = _Parser(
        prog="tocopt",
        description="Time-optimal point-to-point motions for robot arms with "
        "piecewise-constant torques.",
    )
    sub = parser.add_subparsers(dest="command", metavar="{solve,replay}", parser_class=_Parser)

    s = sub.add_parser("solve", help="solve a time-optimal rest-to-rest motion and write the results")
    s.add_argument("robot", nargs="?", metavar="ROBOT",
                   help="a URDF file, or an example-robot-data arm: ur3, ur5, ur10, panda")
    s.add_argument("--example", metavar="NAME",
                   help="a case of the paper: mk2, 2dof (also mk2-narrow, 2dof-narrow)")
    s.add_argument("--q0", nargs="+", metavar="ANGLE", help="start configuration, one angle per joint [rad]")
    s.add_argument("--qf", nargs="+", metavar="ANGLE", help="goal configuration, one angle per joint [rad]")
    s.add_argument("--deg", action="store_true", help="--q0 and --qf are in degrees")
    s.add_argument("-N", type=int, default=None, metavar="N", help="number of control intervals (default 20)")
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
    s.add_argument("--max-iterations", type=int, default=None, metavar="K",
                   help="iteration limit (default 500)")
    s.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default results/<example> or results/<robot name>)")
    s.add_argument("--no-replay", action="store_true", help="do not write replay.html")
    s.add_argument("--scene", metavar="FILE", default=None,
                   help="obstacles: a YAML or JSON scene file (see README, 'Obstacles')")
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
    return parser


# --------------------------------------------------------------------------- solve
def _with_speed_limits(robot, load, speeds):
    """``robot`` reloaded with --velocity-limits (one value for all joints, or one each)."""
    if speeds is None:
        return robot
    if len(speeds) == 1:
        speeds = speeds * robot.nq
    if len(speeds) != robot.nq:
        raise _UsageError(
            f"--velocity-limits has {len(speeds)} values; robot {robot.name!r} has "
            f"{robot.nq} joints ({', '.join(robot.joint_names)}): give one, or one per joint"
        )
    return load(velocity_limits=speeds)


def _load_robot(spec: str, friction, speeds=None):
    from .robot import EXAMPLE_ROBOTS, Robot

    path = Path(spec)
    if path.is_file():
        def load(**kw):
            return Robot.from_urdf(path, friction=friction, **kw)

        return _with_speed_limits(load(), load, speeds)
    if path.is_dir():
        raise InputError(f"ROBOT {spec!r} is a folder; give a .urdf file")
    if spec.lower() in EXAMPLE_ROBOTS:
        def load(**kw):
            return Robot.from_example_robot_data(spec.lower(), friction=friction, **kw)

        return _with_speed_limits(load(), load, speeds)
    if spec.lower().endswith(".urdf") or os.sep in spec:
        raise InputError(f"URDF file not found: {spec!r}")
    raise InputError(
        f"unknown robot {spec!r}: give a URDF file or one of {', '.join(sorted(EXAMPLE_ROBOTS))}"
    )


def _setup(args) -> tuple:
    """(problem, output folder) from the solve arguments."""
    problem, out = _setup_motion(args)
    scene, clearance = getattr(args, "scene", None), getattr(args, "clearance", None)
    self_collision, srdf = getattr(args, "self_collision", False), getattr(args, "srdf", None)
    if clearance is not None and scene is None and not self_collision:
        raise _UsageError("--clearance needs --scene FILE or --self-collision")
    if srdf is not None and not self_collision:
        raise _UsageError("--srdf is read with --self-collision only")
    if scene is not None or self_collision:
        problem = problem.replace(scene=scene, clearance=0.0 if clearance is None else clearance,
                                  self_collision=self_collision, srdf=srdf)
    return problem, out


def _setup_motion(args) -> tuple:
    """(problem without obstacles, output folder) from the solve arguments."""
    from .problem import TimeOptimalProblem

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
    state_limits = not args.no_limits

    if args.example is not None:
        from .examples import EXAMPLES, ROBOTS_DIR, example_problem
        from .robot import Robot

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
            return Robot.from_urdf(urdf, friction=friction, **kw)

        robot = _with_speed_limits(load(), load, speeds)
        problem = example_problem(args.example, N=args.N, dt_bounds=dt_bounds, robot=robot)
        if not state_limits:
            problem = problem.replace(state_limits=False)
        out = Path(args.out) if args.out else Path("results") / args.example
        return problem, out

    if args.robot is None:
        raise _UsageError("give a ROBOT (URDF file or ur3/ur5/ur10/panda) or --example NAME")
    robot = _load_robot(args.robot, friction, speeds)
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
    problem = TimeOptimalProblem(
        robot, q["q0"], q["qf"], N=20 if args.N is None else args.N,
        dt_bounds=(0.005, 0.25) if dt_bounds is None else tuple(dt_bounds),
        state_limits=state_limits,
    )
    out = Path(args.out) if args.out else Path("results") / robot.name
    return problem, out


def _progress(rec) -> None:
    print(
        f"iter {rec.iteration:4d}  {rec.method:2s}  J = {rec.J:.9e}  t_f = {rec.t_final:.6f} s  "
        f"residual = {rec.residual:.3e}",
        file=sys.stderr,
        flush=True,
    )


def _solve(args) -> int:
    from .io import write_outputs


    from . import solve
    from .settings import SolverSettings
    from .solution import Status

    problem, out = _setup(args)
    settings = SolverSettings.preset(args.preset)
    changes = {"callback": _progress}
    if args.max_iterations is not None:
        if args.max_iterations < 1:
            raise _UsageError(f"--max-iterations must be >= 1, got {args.max_iterations}")
        changes["max_iterations"] = args.max_iterations
    settings = settings.replace(**changes)
    robot = problem.robot
    print(
        f"tocopt: solving {robot.name} ({robot.nq} joints, from {robot.source}), N = {problem.N}, "
        f"dt in [{problem.dt_bounds[0]:g}, {problem.dt_bounds[1]:g}] s, preset {args.preset}",
        file=sys.stderr, flush=True,
    )
    try:
        solution = solve(problem, settings)
    except KeyboardInterrupt:
        # raised outside the iterations (set-up or the final re-simulation): no iterate
        print("tocopt: interrupted before a result was available; nothing written", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        written = write_outputs(solution, out, replay=not args.no_replay)
    except KeyboardInterrupt:
        print(f"tocopt: interrupted while writing into {out}; files already written are complete",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    print(solution.summary())
    print(f"written to {out}/: {', '.join(p.name for p in written)}")
    if solution.status is Status.CONVERGED:
        return EXIT_OK
    if solution.status is Status.INTERRUPTED:
        return EXIT_INTERRUPTED
    return EXIT_NOT_CONVERGED


# --------------------------------------------------------------------------- replay
def _replay(args) -> int:
    from .io import load
    from .viz.meshcat_replay import play, to_html

    solution = load(args.result)
    if args.html:
        path = to_html(solution, args.html, speed=args.speed)
        print(f"replay written to {path}")
        return EXIT_OK
    replay = play(solution, speed=args.speed, open_browser=args.open)
    try:
        print(f"meshcat viewer: {replay.url}  (t_f = {solution.t_final:.4f} s at speed "
              f"{args.speed:g}; Ctrl-C to stop)", flush=True)
        while replay.running:
            time.sleep(0.5)
        print("tocopt: the meshcat server stopped", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    except KeyboardInterrupt:
        return EXIT_OK
    finally:
        replay.close()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``tocopt`` command; returns the exit code (see the module docstring)."""
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help(sys.stderr)
            return EXIT_USAGE
        if args.command == "solve":
            return _solve(args)
        return _replay(args)
    except (_UsageError, InputError) as exc:
        message = " ".join(str(exc).split())  # one line, whatever the message holds
        print(f"tocopt: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"tocopt: error: cannot read or write{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("tocopt: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # pragma: no cover - `tocopt ... | head`
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
