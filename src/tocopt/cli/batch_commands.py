"""``tocopt batch`` and ``tocopt map``: the command-line side of :mod:`tocopt.batch`.

::

    tocopt batch TASKS --robot R --out DIR [--scheduler ADDR] [--workers K] [--deg]
                 [--warm-start] [--friction K] [--keep-results all|failed|none]
                 [--no-history] [--no-progress]
    tocopt map ROBOT --joints 1 2 [--grid 15] [--out DIR] [--q0 ...] [--qf ...] [--deg]
                 [--span S] [-N 20] [--dt-bounds MIN MAX] [--scheduler ADDR] [--workers K]
                 [--warm-start] [--friction K] [--keep-results ...] [--no-history]

Exit codes as for ``tocopt solve``: 0 every task converged; 1 some did not (or failed;
their rows say why); 2 bad arguments or a bad task table (nothing started); 130 / 143 /
129 interrupted by SIGINT (Ctrl-C) / SIGTERM / SIGHUP (every finished task is on disk
and in the table; run the same command again to resume).
"""

from __future__ import annotations

import math
import signal
from pathlib import Path

import numpy as np

from tocopt.cli.terminal import say

__all__ = ["add_parsers", "run"]


def add_parsers(sub) -> None:
    """Add the ``batch`` and ``map`` sub-commands to the ``tocopt`` parser."""
    b = sub.add_parser("batch", help="solve a table of moves (CSV or JSONL) on Dask, resumable")
    b.add_argument("tasks", metavar="TASKS",
                   help="a .csv or .jsonl table, one move per row: id, q0, qf, optional N, "
                   "dt_min, dt_max, u_max (or u_lower, u_upper), preset, max_iterations")
    b.add_argument("--robot", required=True, metavar="R",
                   help="a URDF file, mk2, two_link, or an example-robot-data arm (ur3, ur5, ur10, panda)")
    b.add_argument("--out", required=True, metavar="DIR",
                   help="output folder: results.parquet, parts/ (the log) and tasks/ID/result.json; "
                   "rerun to resume")
    _common(b)

    m = sub.add_parser("map", help="t_f over a grid of goals for two joints, as a heat map (PNG)")
    m.add_argument("robot", metavar="ROBOT", help="as for tocopt solve")
    m.add_argument("--joints", nargs=2, type=int, required=True, metavar=("J1", "J2"),
                   help="the two joints whose goals vary (numbered from 1)")
    m.add_argument("--grid", type=int, default=15, metavar="K", help="goals per joint (default 15)")
    m.add_argument("--q0", nargs="+", metavar="ANGLE", default=None,
                   help="start configuration [rad] (default: zeros)")
    m.add_argument("--qf", nargs="+", metavar="ANGLE", default=None,
                   help="goal of the other joints [rad] (default: q0)")
    m.add_argument("--span", type=float, default=None, metavar="S",
                   help="goals from q0 - S to q0 + S for both joints, within their ranges; S in "
                   "rad, or in deg with --deg (default pi/2 rad, i.e. 90 deg)")
    m.add_argument("-N", type=int, default=20, metavar="N", help="control intervals (default 20)")
    m.add_argument("--dt-bounds", nargs=2, metavar=("MIN", "MAX"), default=None,
                   help="bounds on dt [s] (default 0.005 0.25)")
    m.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default results/map-ROBOT): map.png, tasks.jsonl, "
                   "results.parquet, parts/, tasks/")
    _common(m)


def _common(p) -> None:
    p.add_argument("--scheduler", metavar="ADDR", default=None,
                   help="an existing Dask scheduler (tcp://host:8786) instead of the embedded cluster")
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="worker processes of the embedded cluster (default: one per core; "
                   "0: no Dask, one task after the other in this process)")
    p.add_argument("--deg", action="store_true", help="angles are in degrees")
    p.add_argument("--warm-start", action="store_true",
                   help="start each task from the nearest finished task's solution")
    p.add_argument("--friction", nargs="+", metavar="K", default=None,
                   help="viscous friction [N m s/rad], one value or one per joint")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")
    p.add_argument("--keep-results", choices=("all", "failed", "none"), default=None,
                   help="which tasks keep a tasks/ID/result.json: all, those that did not "
                   "converge, or none (default: all below 1000 tasks, failed from 1000 on)")
    p.add_argument("--no-history", action="store_true",
                   help="leave the iteration history out of the result files (about half "
                   "of their size)")


class _Stop:
    """SIGTERM and SIGHUP end a batch as Ctrl-C does (a KeyboardInterrupt, once: a
    later signal is only recorded, so that the table is still written), and give the
    exit code 128 + the first signal."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self) -> None:
        self.first: int | None = None
        self.previous: dict = {}

    def handler(self, signum, frame) -> None:
        if self.first is None:
            self.first = signum
            raise KeyboardInterrupt

    def __enter__(self) -> "_Stop":
        for sig in self.SIGNALS:
            if sig == signal.SIGINT and signal.getsignal(sig) == signal.SIG_IGN:
                continue  # a background job: SIGINT stays ignored, as the shell meant
            self.previous[sig] = signal.signal(sig, self.handler)
        return self

    def __exit__(self, *exc) -> None:
        for sig, old in self.previous.items():
            signal.signal(sig, old)

    def exit_code(self) -> int:
        return 128 + int(self.first if self.first is not None else signal.SIGINT)


def _exit_code(report, stop: _Stop) -> int:
    from tocopt.cli.exit_codes import EXIT_NOT_CONVERGED, EXIT_OK

    if report.interrupted or stop.first is not None:
        say("tocopt: interrupted; every finished task is on disk and in the table; run the "
            "same command again to resume")
        return stop.exit_code()
    if set(report.counts()) <= {"converged"}:
        return EXIT_OK
    return EXIT_NOT_CONVERGED


def _settings(args, usage_error):
    from tocopt.batch.cluster import check_scheduler, check_workers

    if args.workers is not None and args.workers < 0:
        raise usage_error(f"--workers must be >= 0, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise usage_error("give either --workers (embedded cluster) or --scheduler, not both")
    check_workers(args.workers)
    if args.scheduler is not None:
        check_scheduler(args.scheduler)


def run(args, usage_error, *, load_robot, numbers) -> int:
    """Run ``tocopt batch`` or ``tocopt map``; returns the exit code.

    ``usage_error``, ``load_robot`` and ``numbers`` are the command line's own (the
    exception for a bad command line, ROBOT and angle-list parsing), handed in so that
    this module does not import the one that imports it.
    """
    from tocopt import batch

    _settings(args, usage_error)
    friction = numbers(args.friction, "--friction")
    if friction is not None and len(friction) == 1:
        friction = friction[0]
    robot = load_robot(args.robot, friction)
    common = dict(scheduler=args.scheduler, workers=args.workers, warm_start=args.warm_start,
                  progress=not args.no_progress, keep_results=args.keep_results,
                  history=not args.no_history)

    if args.command == "batch":
        tasks = batch.read_tasks(args.tasks, robot.nq, degrees=args.deg)
        say(f"tocopt: {len(tasks)} tasks for {robot.name} ({robot.nq} joints) into {args.out}")
        with _Stop() as stop:
            report = batch.run_batch(tasks, robot, args.out, **common)
        print(report.summary())
        return _exit_code(report, stop)

    # map
    scale = math.pi / 180.0 if args.deg else 1.0
    m = robot.nq
    q0 = np.zeros(m) if args.q0 is None else np.array(numbers(args.q0, "--q0")) * scale
    qf = None if args.qf is None else np.array(numbers(args.qf, "--qf")) * scale
    for name, q in (("--q0", q0), ("--qf", qf)):
        if q is not None and len(q) != m:
            raise usage_error(f"{name} has {len(q)} angles; robot {robot.name!r} has {m} joints "
                              f"({', '.join(robot.joint_names)})")
    joints = tuple(j - 1 for j in args.joints)
    if any(not 0 <= j < m for j in joints) or joints[0] == joints[1]:
        raise usage_error(f"--joints needs two different joint numbers in 1..{m}, got "
                          f"{args.joints[0]} {args.joints[1]}")
    span = math.pi / 2 if args.span is None else args.span * scale
    dt_bounds = (0.005, 0.25)
    if args.dt_bounds is not None:
        dt_bounds = tuple(numbers(args.dt_bounds, "--dt-bounds"))
        if not 0 < dt_bounds[0] <= dt_bounds[1]:
            raise usage_error("--dt-bounds must satisfy 0 < MIN <= MAX")
    if args.N < 1:
        raise usage_error(f"-N must be >= 1, got {args.N}")
    tasks = batch.map_tasks(robot, joints, args.grid, q0, qf, span=span, N=args.N,
                            dt_bounds=dt_bounds)
    out = Path(args.out) if args.out else Path("results") / f"map-{robot.name}"
    batch.write_tasks(tasks, out / "tasks.jsonl")
    say(f"tocopt: {len(tasks)} goals for joints {args.joints[0]} and {args.joints[1]} of "
        f"{robot.name} into {out}")
    with _Stop() as stop:
        report = batch.run_batch(tasks, robot, out, label="tocopt map", **common)
    from tocopt.viz.maps import save_map

    png = save_map(report.rows, joints, q0, out / "map.png", joint_names=robot.joint_names,
                   robot_name=robot.name)
    print(report.summary())
    print(f"map: {png}")
    return _exit_code(report, stop)
