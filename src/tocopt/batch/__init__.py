"""Many motions at once: a table of moves solved on Dask, with nothing lost.

Two entry points:

- :func:`solve_many` -- a list of :class:`tocopt.TimeOptimalProblem` in, the list of
  :class:`tocopt.Solution` out (input order), solved on a ``dask.distributed`` client:
  an embedded ``LocalCluster`` (one single-threaded worker process per core, bound to
  127.0.0.1, no dashboard) unless one is given.
- :func:`run_batch` -- the runner behind ``tocopt batch`` and ``tocopt map``: a task
  table (:func:`read_tasks`, CSV or JSONL, one move per row) for one robot, solved into an
  output folder::

      DIR/results.parquet          one row per task (ROW_COLUMNS), input order
      DIR/tasks/ID/result.json     the task's full result (tocopt.load reads it)
      DIR/tasks/ID/row.json        its table row; written last, it marks the task done

The client writes every file (workers need no shared file system), each atomically
(:func:`tocopt.atomic.atomic_write`), the moment the task's result arrives. So an
interruption (Ctrl-C, a crash) leaves every finished task on disk; running the same
command again skips the tasks that have a ``row.json`` (except rows with status
``error``, which are retried) and rebuilds ``results.parquet`` from the ``row.json``
files: one row per task, never a duplicate. A task whose problem is refused
(:class:`tocopt.InputError`, e.g. a goal outside the joint ranges or one the motors cannot
hold) is recorded as ``failed`` with its message and the others go on. A worker that dies
mid-task has its task rerun elsewhere by Dask (the scheduler's ``allowed-failures``, 3 by
default); a task that kills three workers is recorded as ``error``.

Warm starts (``warm_start=True``): each task starts from the converged solution of the
nearest finished task (distance between the (q0, qf) pairs, in rad), resampled onto its
grid, instead of the paper's ``u = 0, dt = dt_min``. The result then depends on the order
in which tasks finish; ``benchmarks/batch.py`` measures what it saves (see the README).

Only this module (and ``tocopt map``'s plot) imports Dask and pyarrow; the core does not.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import logging
import math
import os
import pickle
import re
import sys
import time
import uuid
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from ..errors import InputError

__all__ = [
    "Task",
    "BatchReport",
    "ROW_COLUMNS",
    "TABLE_NAME",
    "read_tasks",
    "tasks_from_records",
    "run_batch",
    "solve_many",
    "embedded_cluster",
    "read_rows",
    "write_table",
    "resample_guess",
    "map_tasks",
    "write_tasks",
]

TABLE_NAME = "results.parquet"

#: Columns of ``results.parquet``, in order: the task's id and row number, its status
#: (a :class:`tocopt.Status` value, ``failed`` for a refused problem, ``error`` for an
#: unexpected exception), ``t_f`` and ``dt`` [s], ``N``, the final-state error of the
#: DOP853 re-simulation (``final_state_error`` = max of ``position_error`` [rad] and
#: ``velocity_error`` [rad/s]), ``iterations``, ``wall_time`` [s] (on the worker),
#: ``worker`` (its address, ``local`` in-process) and ``worker_pid``, ``error`` (the
#: message of a failed task), ``warm_start_from`` (the id of the task it started from),
#: ``result`` (the result file, relative to the output folder), ``q0`` and ``qf`` [rad].
ROW_COLUMNS = (
    "id", "row", "status", "t_f", "dt", "N", "final_state_error", "position_error",
    "velocity_error", "iterations", "wall_time", "worker", "worker_pid", "error",
    "warm_start_from", "result", "q0", "qf",
)

# The one status a rerun retries: an unexpected exception, or a task that killed its
# workers. Every other row marks its task finished for good.
_RETRIED = "error"

_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")

_COLUMNS = {
    "id": "task id: letters, digits, '_', '.', '-' (a folder name); default the row number",
    "q0": "start configuration, one angle per joint",
    "qf": "goal configuration, one angle per joint",
    "N": "number of control intervals (default 20)",
    "dt_min": "lower bound on dt [s] (default 0.005)",
    "dt_max": "upper bound on dt [s] (default 0.25)",
    "u_max": "symmetric torque limits, one per joint [N m] (default the robot's)",
    "u_lower": "lower torque bounds, one per joint [N m]",
    "u_upper": "upper torque bounds, one per joint [N m]",
    "preset": "solver settings: default or paper",
    "max_iterations": "iteration limit (default 500)",
}


# --------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    """One move of a batch.

    Attributes
    ----------
    id : str
        Unique in its table; names the task's folder.
    q0, qf : tuple of float, length m
        Start and goal configurations [rad] (rest to rest).
    N : int
    dt_bounds : (float, float)
        [s].
    control_bounds : ((m floats), (m floats)) or None
        Torque bounds [N m]; None: the robot's.
    preset : {'default', 'paper'}
    max_iterations : int or None
    row : int
        1-based row number in its table (0 for tasks made in Python).
    """

    id: str
    q0: tuple
    qf: tuple
    N: int = 20
    dt_bounds: tuple = (0.005, 0.25)
    control_bounds: tuple | None = None
    preset: str = "default"
    max_iterations: int | None = None
    row: int = field(default=0, compare=False)

    def spec(self) -> dict:
        """The task as JSON-ready values (recorded with its row, compared on reruns)."""
        return {
            "id": self.id, "q0": list(self.q0), "qf": list(self.qf), "N": self.N,
            "dt_bounds": list(self.dt_bounds),
            "control_bounds": None if self.control_bounds is None
            else [list(b) for b in self.control_bounds],
            "preset": self.preset, "max_iterations": self.max_iterations,
        }

    def problem(self, robot):
        """The :class:`tocopt.TimeOptimalProblem` (raises InputError if it is refused)."""
        from ..problem import TimeOptimalProblem

        return TimeOptimalProblem(robot, np.array(self.q0), np.array(self.qf), N=self.N,
                                  dt_bounds=self.dt_bounds, control_bounds=self.control_bounds)

    def settings(self):
        from ..settings import SolverSettings

        settings = SolverSettings.preset(self.preset)
        if self.max_iterations is not None:
            settings = settings.replace(max_iterations=self.max_iterations)
        return settings


def _vector(value: Any, m: int, name: str, scale: float) -> tuple:
    """A cell holding m numbers: a JSON list, or numbers separated by spaces, commas or
    semicolons."""
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("[") and text.endswith("]"):
            text = text[1:-1]
        parts = [p for p in re.split(r"[\s,;]+", text) if p]
    elif isinstance(value, (list, tuple)):
        parts = list(value)
    else:
        parts = [value]
    try:
        numbers = [float(p) for p in parts]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {m} numbers, got {value!r}") from None
    if len(numbers) != m:
        raise ValueError(f"{name} has {len(numbers)} numbers, the robot has {m} joints")
    if not all(math.isfinite(x) for x in numbers):
        raise ValueError(f"{name} must be finite numbers, got {value!r}")
    return tuple(x * scale for x in numbers)


def _number(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return x


def _whole(value: Any, name: str) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}") from None
    if not (math.isfinite(x) and x == int(x) and x >= 1):
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    return int(x)


def _task_from_record(record: dict, row: int, m: int, degrees: bool) -> Task:
    """One table row as a Task; ValueError with a message naming the column."""
    rec = {k: v for k, v in record.items() if v is not None and not (isinstance(v, str) and not v.strip())}
    settings = rec.pop("settings", None)
    if settings is not None:
        if not isinstance(settings, dict):
            raise ValueError(f"settings must be an object with preset / max_iterations, got {settings!r}")
        for key, value in settings.items():
            rec.setdefault(key, value)
    if "dt_bounds" in rec:
        bounds = _vector(rec.pop("dt_bounds"), 2, "dt_bounds", 1.0)
        rec.setdefault("dt_min", bounds[0])
        rec.setdefault("dt_max", bounds[1])
    unknown = sorted(set(rec) - set(_COLUMNS))
    if unknown:
        raise ValueError(f"unknown column{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown))}; the columns are {', '.join(_COLUMNS)}")
    task_id = str(rec.get("id", row)).strip()
    if not _ID.match(task_id):
        raise ValueError(f"id {task_id!r} is not a usable name: letters, digits, '_', '.', '-' "
                         "(not first), at most 100 characters")
    scale = math.pi / 180.0 if degrees else 1.0
    for key in ("q0", "qf"):
        if key not in rec:
            raise ValueError(f"{key} is missing ({_COLUMNS[key]})")
    q0 = _vector(rec["q0"], m, "q0", scale)
    qf = _vector(rec["qf"], m, "qf", scale)
    N = _whole(rec.get("N", 20), "N")
    lo = _number(rec.get("dt_min", 0.005), "dt_min")
    hi = _number(rec.get("dt_max", 0.25), "dt_max")
    if not 0 < lo <= hi:
        raise ValueError(f"dt bounds must satisfy 0 < dt_min <= dt_max, got {lo:g}, {hi:g} s")
    bounds = None
    if "u_max" in rec:
        if "u_lower" in rec or "u_upper" in rec:
            raise ValueError("give u_max or u_lower/u_upper, not both")
        umax = _vector(rec["u_max"], m, "u_max", 1.0)
        if any(u <= 0 for u in umax):
            raise ValueError(f"u_max must be > 0 N m on every joint, got {list(umax)}")
        bounds = (tuple(-u for u in umax), umax)
    elif "u_lower" in rec or "u_upper" in rec:
        if not ("u_lower" in rec and "u_upper" in rec):
            raise ValueError("u_lower and u_upper go together")
        ul = _vector(rec["u_lower"], m, "u_lower", 1.0)
        uu = _vector(rec["u_upper"], m, "u_upper", 1.0)
        if any(a >= b for a, b in zip(ul, uu)):
            raise ValueError("torque bounds need u_lower < u_upper on every joint")
        bounds = (ul, uu)
    preset = str(rec.get("preset", "default"))
    if preset not in ("default", "paper"):
        raise ValueError(f"preset must be default or paper, got {preset!r}")
    max_it = None if "max_iterations" not in rec else _whole(rec["max_iterations"], "max_iterations")
    return Task(task_id, q0, qf, N, (lo, hi), bounds, preset, max_it, row)


def tasks_from_records(records: Iterable[tuple[int, int, Any]], m: int, *, degrees: bool = False,
                       where: str = "tasks") -> list[Task]:
    """Tasks from ``(row, line, record)`` triples; every bad row reported at once.

    Raises
    ------
    InputError
        Listing each bad row as ``row R (line L): what is wrong``, and duplicate ids.
    """
    tasks, problems, seen = [], [], {}
    for row, line, record in records:
        try:
            if isinstance(record, ValueError):  # found unreadable by the file reader
                raise record
            if not isinstance(record, dict):
                raise ValueError(f"a task must be an object with q0, qf, ..., got {record!r}")
            task = _task_from_record(record, row, m, degrees)
        except ValueError as exc:
            problems.append(f"row {row} (line {line}): {exc}")
            continue
        if task.id in seen:
            problems.append(f"row {row} (line {line}): id {task.id!r} already used by row {seen[task.id]}")
            continue
        seen[task.id] = row
        tasks.append(task)
    if not tasks and not problems:
        problems.append("no tasks (the table is empty)")
    if problems:
        shown = problems[:20]
        more = f"; and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise InputError(f"{where}: {len(problems)} bad row{'s' if len(problems) > 1 else ''}, "
                         f"nothing was started: {'; '.join(shown)}{more}")
    return tasks


def read_tasks(path: str | os.PathLike, m: int, *, degrees: bool = False) -> list[Task]:
    """Read a task table: CSV (a header row naming the columns) or JSONL (one JSON object
    per line), chosen by the extension (``.csv``, ``.jsonl`` / ``.ndjson``).

    Columns (see ``_COLUMNS``): ``id`` (optional), ``q0``, ``qf`` (m numbers each: in a CSV
    cell separated by spaces or semicolons, or a quoted JSON list), ``N``, ``dt_min``,
    ``dt_max``, ``u_max`` or ``u_lower`` + ``u_upper``, ``preset``, ``max_iterations``;
    JSONL rows may also give ``dt_bounds`` and a ``settings`` object.

    Parameters
    ----------
    path : path
    m : int
        The robot's number of joints.
    degrees : bool
        q0 and qf are in degrees.

    Raises
    ------
    InputError
        The file is missing or of an unknown kind, or rows are bad (all listed, with row
        and line numbers), before anything runs.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"task table not found: {str(p)!r} (a .csv or .jsonl file)")
    suffix = p.suffix.lower()
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a UTF-8 text file") from None
    if suffix == ".csv":
        reader = csv.DictReader(text.splitlines())
        if not reader.fieldnames:
            raise InputError(f"{p}: empty CSV; the first line names the columns ({', '.join(_COLUMNS)})")
        fields = [f.strip() for f in reader.fieldnames]
        reader.fieldnames = fields

        def rows() -> Iterator[tuple[int, int, Any]]:
            for i, rec in enumerate(reader, start=1):
                extra = rec.pop(None, None)
                if extra:
                    rec = ValueError(f"{len(extra)} cell{'s' if len(extra) > 1 else ''} more "
                                     f"than the header's {len(fields)} columns")
                yield i, reader.line_num, rec

        records = list(rows())
    elif suffix in (".jsonl", ".ndjson"):
        records, row = [], 0
        for line_no, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            row += 1
            try:
                records.append((row, line_no, json.loads(line)))
            except json.JSONDecodeError as exc:
                records.append((row, line_no, ValueError(f"not JSON ({exc.msg})")))
    else:
        raise InputError(f"{p}: unknown table type {suffix!r}; give a .csv or .jsonl file")
    return tasks_from_records(records, m, degrees=degrees, where=str(p))


def map_tasks(robot, joints: tuple[int, int], grid: int, q0: Sequence[float],
              qf: Sequence[float] | None = None, *, span: float = math.pi / 2, N: int = 20,
              dt_bounds: tuple[float, float] = (0.005, 0.25)) -> list[Task]:
    """The tasks of a cycle-time map: goals on a ``grid`` x ``grid`` lattice for two joints.

    Parameters
    ----------
    robot : tocopt.Robot
    joints : (int, int)
        0-based indices of the two joints whose goals vary.
    grid : int
        Goals per joint (>= 2).
    q0 : sequence of float, shape (m,)
        The start [rad], the same for every task.
    qf : sequence of float, shape (m,), optional
        The goal of the other joints [rad]; default q0.
    span : float
        Goals of each of the two joints from ``q0 - span`` to ``q0 + span`` [rad], within
        the joint's URDF range.

    Returns
    -------
    list of Task
        Ids ``a{i}_b{k}`` (i along the first joint, k along the second), in serpentine
        order: each task follows a neighbour, which is what warm starts use.
    """
    m = robot.nq
    q0 = tuple(float(x) for x in q0)
    base = q0 if qf is None else tuple(float(x) for x in qf)
    ja, jb = joints
    if ja == jb or not (0 <= ja < m and 0 <= jb < m):
        raise InputError(f"the map needs two different joints among 1..{m}, got {ja + 1} and {jb + 1}")
    if int(grid) != grid or grid < 2:
        raise InputError(f"the grid needs at least 2 goals per joint, got {grid}")
    if not (math.isfinite(span) and span > 0):
        raise InputError(f"span must be a positive angle, got {span!r}")
    axes = []
    for j in (ja, jb):
        lo = max(q0[j] - span, float(robot.position_lower[j]))
        hi = min(q0[j] + span, float(robot.position_upper[j]))
        if not lo < hi:
            raise InputError(f"joint {j + 1} has no room around q0 = {q0[j]:.4g} rad in its range")
        axes.append(np.linspace(lo, hi, int(grid)))
    tasks = []
    for k, vb in enumerate(axes[1]):
        order = range(int(grid)) if k % 2 == 0 else reversed(range(int(grid)))
        for i in order:
            goal = list(base)
            goal[ja], goal[jb] = float(axes[0][i]), float(vb)
            tasks.append(Task(f"a{i:03d}_b{k:03d}", q0, tuple(goal), int(N),
                              tuple(float(x) for x in dt_bounds), row=len(tasks) + 1))
    return tasks


def write_tasks(tasks: Sequence[Task], path: str | os.PathLike) -> Path:
    """The tasks as a JSONL table (:func:`read_tasks` reads it back), written atomically."""
    from ..atomic import atomic_write

    def write(f) -> None:
        for t in tasks:
            s = t.spec()
            rec = {"id": s["id"], "q0": s["q0"], "qf": s["qf"], "N": s["N"],
                   "dt_min": s["dt_bounds"][0], "dt_max": s["dt_bounds"][1]}
            if t.control_bounds is not None:
                rec["u_lower"], rec["u_upper"] = s["control_bounds"]
            if t.preset != "default":
                rec["preset"] = t.preset
            if t.max_iterations is not None:
                rec["max_iterations"] = t.max_iterations
            f.write(json.dumps(rec) + "\n")

    return atomic_write(path, write)


# --------------------------------------------------------------------------- warm starts
def resample_guess(controls: np.ndarray, dt: float, N: int) -> tuple[np.ndarray, float]:
    """Piecewise-constant controls (N0, m) on width dt resampled onto N intervals of the
    same total time: interval k takes the value at its midpoint. Returns (controls
    (N, m), dt * N0 / N)."""
    U = np.asarray(controls, dtype=float)
    N0 = U.shape[0]
    if N0 == N:
        return U.copy(), float(dt)
    mid = (np.arange(N) + 0.5) / N
    return U[np.minimum((mid * N0).astype(int), N0 - 1)], float(dt) * N0 / N


class _Neighbours:
    """The converged finished tasks, by (q0, qf); the nearest one to a new task."""

    def __init__(self) -> None:
        self.keys: list[np.ndarray] = []
        self.items: list[tuple[str, np.ndarray, float]] = []

    def add(self, task: Task, controls, dt) -> None:
        self.keys.append(np.concatenate((task.q0, task.qf)))
        self.items.append((task.id, np.asarray(controls), float(dt)))

    def guess(self, task: Task):
        if not self.keys:
            return None, None
        key = np.concatenate((task.q0, task.qf))
        i = int(np.argmin(np.linalg.norm(np.asarray(self.keys) - key, axis=1)))
        tid, U, dt = self.items[i]
        return resample_guess(U, dt, task.N), tid


# --------------------------------------------------------------------------- workers
_ROBOTS: dict[str, Any] = {}  # per worker process: unpickled robots by digest


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def _solve_task(robot_key: str, robot_blob: bytes, task: Task, guess, guess_from) -> dict:
    """Run one task where it lands (a Dask worker, or this process). Never raises for a
    refused problem: the row says ``failed`` with the message."""
    from ..solver import solve

    start = time.perf_counter()
    robot = _ROBOTS.get(robot_key)
    if robot is None:
        robot = _ROBOTS[robot_key] = pickle.loads(robot_blob)
    row = {c: None for c in ROW_COLUMNS}
    row.update(id=task.id, row=task.row, N=task.N, q0=list(task.q0), qf=list(task.qf),
               worker=_worker_name(), worker_pid=os.getpid(), warm_start_from=guess_from)
    solution = None
    try:
        solution = solve(task.problem(robot), task.settings(), initial_guess=guess)
    except InputError as exc:
        row.update(status="failed", error=" ".join(str(exc).split()))
    except Exception as exc:  # noqa: BLE001 - recorded, and retried on a rerun
        row.update(status=_RETRIED, error=f"{type(exc).__name__}: {exc}")
    else:
        e = solution.final_state_error
        row.update(status=solution.status.value, t_f=solution.t_final, dt=float(solution.dt),
                   final_state_error=e.max, position_error=e.position, velocity_error=e.velocity,
                   iterations=int(solution.iterations))
    row["wall_time"] = time.perf_counter() - start
    return {"row": row, "solution": solution}


def _solve_problem(problem, settings, guess):
    """solve_many's task: the solution, the problem left behind (the caller has it)."""
    from ..solver import solve

    return solve(problem, settings, initial_guess=guess)


def _noop(x):
    """A task that does nothing (benchmarks/batch.py measures Dask's overhead with it)."""
    return x


# --------------------------------------------------------------------------- clusters
@contextlib.contextmanager
def embedded_cluster(workers: int | None = None, *, scheduler: str | None = None,
                     client=None):
    """A ``distributed.Client``: the one given, one connected to ``scheduler``, or an
    embedded ``LocalCluster`` of ``workers`` single-threaded worker processes (default:
    one per core) listening on 127.0.0.1 only, dashboard off. What this opens, it closes.
    """
    if client is not None:
        yield client
        return
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout="20s") as c:
            yield c
        return
    n = workers or os.cpu_count() or 1
    # silence_logs: the workers' warnings about tasks cancelled at Ctrl-C are noise. The
    # scheduler serves its HTTP routes (health, metrics) even without a dashboard: on a
    # free port of 127.0.0.1, not on 8787, which another cluster may hold.
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, worker_dashboard_address=None,
                      scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                      silence_logs=logging.ERROR) as cluster:
        with Client(cluster) as c:
            c.register_plugin(_EmbeddedWorker(), name="tocopt-embedded-worker")
            yield c


def _ignore_sigint() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


try:
    from distributed.diagnostics.plugin import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover - distributed is a dependency
    _WorkerPlugin = object


class _HeartbeatAtClose(logging.Filter):
    """Drops an embedded cluster's worker's "Failed to communicate with scheduler during
    heartbeat" record. Its scheduler lives in the client's process, so it goes away only
    when that process closes the cluster (at the end, or at Ctrl-C); a heartbeat that
    races the close is not an error of the run, and its traceback on stderr would read as
    one."""

    MESSAGE = "Failed to communicate with scheduler during heartbeat"

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith(self.MESSAGE)


class _EmbeddedWorker(_WorkerPlugin):
    """Workers of an embedded cluster ignore Ctrl-C: the terminal sends SIGINT to the whole
    process group, and the client, which owns the cluster, stops it (each worker would
    otherwise print a KeyboardInterrupt traceback); and they keep quiet about a heartbeat
    that meets the scheduler closing (:class:`_HeartbeatAtClose`). Also applied to
    workers the nanny restarts."""

    def setup(self, worker) -> None:
        _ignore_sigint()
        log = logging.getLogger("distributed.worker")
        if not any(isinstance(f, _HeartbeatAtClose) for f in log.filters):
            log.addFilter(_HeartbeatAtClose())


def _nworkers(client) -> int:
    try:
        return max(1, sum(client.nthreads().values()))
    except Exception:  # pragma: no cover - a scheduler without workers yet
        return 1


# --------------------------------------------------------------------------- progress
class _Progress:
    """One line on stderr: bar, done / total, failed, rate and time left. Redrawn in place
    on a terminal; elsewhere (logs, CI) a line at most every 5 s and at the end."""

    def __init__(self, total: int, skipped: int, stream=None, enabled: bool = True) -> None:
        self.total, self.skipped = total, skipped
        self.done = self.failed = 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = self.last = time.monotonic()
        self.draw(force=True)

    def restart(self) -> None:
        """Count the rate from now (after a cluster has started)."""
        self.start = time.monotonic()

    def update(self, status: str) -> None:
        self.done += 1
        if status in ("failed", _RETRIED):
            self.failed += 1
        self.draw(force=self.done == self.total)

    def line(self) -> str:
        width = 24
        fill = int(width * self.done / self.total) if self.total else width
        elapsed = time.monotonic() - self.start
        rate = self.done / elapsed if elapsed > 0 and self.done else 0.0
        left = (self.total - self.done) / rate if rate else float("nan")
        eta = "--:--" if not math.isfinite(left) else time.strftime("%M:%S", time.gmtime(left))
        if left >= 3600:
            eta = f"{left / 3600:.1f} h"
        skipped = f", {self.skipped} skipped (done before)" if self.skipped else ""
        return (f"tocopt batch [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} done, "
                f"{self.failed} failed{skipped}, {rate:.2f} tasks/s, {eta} left")

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line())
            if self.done == self.total:
                self.stream.write("\n")
        elif force or now - self.last >= 5.0:
            self.stream.write(self.line() + "\n")
        else:
            return
        self.last = now
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty and self.done != self.total:
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------- output
def _task_dir(out: Path, task_id: str) -> Path:
    return out / "tasks" / task_id


def _write_task(out: Path, task: Task, row: dict, solution) -> None:
    """result.json first, then row.json: a row on disk means its result is complete."""
    from ..atomic import atomic_write
    from ..io import save

    folder = _task_dir(out, task.id)
    if solution is not None:
        save(solution, folder / "result.json")
        row["result"] = f"tasks/{task.id}/result.json"
    record = {"row": row, "task": task.spec()}
    atomic_write(folder / "row.json", lambda f: json.dump(record, f, indent=1, allow_nan=True))


def _read_row(out: Path, task_id: str) -> dict | None:
    path = _task_dir(out, task_id) / "row.json"
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        return None
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None  # cannot happen with atomic writes; rerun the task if it does


def read_rows(out: str | os.PathLike, tasks: Sequence[Task]) -> list[dict]:
    """The rows on disk of the given tasks, in their order (tasks not yet run left out)."""
    out = Path(out)
    rows = []
    for task in tasks:
        record = _read_row(out, task.id)
        if record is not None:
            rows.append(record["row"])
    return rows


def write_table(rows: Sequence[dict], path: str | os.PathLike) -> Path:
    """``rows`` (dicts with :data:`ROW_COLUMNS`) as a Parquet table, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..atomic import atomic_write

    schema = pa.schema([
        ("id", pa.string()), ("row", pa.int64()), ("status", pa.string()),
        ("t_f", pa.float64()), ("dt", pa.float64()), ("N", pa.int64()),
        ("final_state_error", pa.float64()), ("position_error", pa.float64()),
        ("velocity_error", pa.float64()), ("iterations", pa.int64()),
        ("wall_time", pa.float64()), ("worker", pa.string()), ("worker_pid", pa.int64()),
        ("error", pa.string()), ("warm_start_from", pa.string()), ("result", pa.string()),
        ("q0", pa.list_(pa.float64())), ("qf", pa.list_(pa.float64())),
    ])
    table = pa.Table.from_pylist([{c: r.get(c) for c in ROW_COLUMNS} for r in rows], schema=schema)
    return atomic_write(path, lambda f: pq.write_table(table, f), binary=True)


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out : Path
    table : Path
        ``results.parquet``.
    rows : list of dict
        Every task's row on disk, in table order.
    ran, skipped : int
        Tasks solved in this run, and tasks already done before it.
    interrupted : bool
    wall_time : float
        [s].
    """

    out: Path
    table: Path
    rows: list
    ran: int
    skipped: int
    interrupted: bool = False
    wall_time: float = 0.0

    def counts(self) -> dict[str, int]:
        c: dict[str, int] = {}
        for r in self.rows:
            c[r["status"]] = c.get(r["status"], 0) + 1
        return c

    def summary(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in sorted(self.counts().items()))
        rate = self.ran / self.wall_time if self.wall_time > 0 else 0.0
        state = "interrupted: " if self.interrupted else ""
        return (f"{state}{len(self.rows)} tasks on disk ({counts or 'none'}); {self.ran} solved in "
                f"this run, {self.skipped} skipped as done before; {self.wall_time:.1f} s, "
                f"{rate:.2f} tasks/s\ntable: {self.table}")


# --------------------------------------------------------------------------- runner
def run_batch(tasks: Sequence[Task], robot, out: str | os.PathLike, *, client=None,
              scheduler: str | None = None, workers: int | None = None,
              warm_start: bool = False, progress: bool = True, stream=None) -> BatchReport:
    """Solve every task of a table for ``robot`` into ``out`` (see the module docstring).

    Parameters
    ----------
    tasks : sequence of Task
        From :func:`read_tasks`.
    robot : tocopt.Robot
    out : path
        The output folder (created); rerunning into it resumes.
    client : distributed.Client, optional
        Run on this client (not closed).
    scheduler : str, optional
        Else connect to this scheduler address (``tcp://host:8786``).
    workers : int, optional
        Else start an embedded LocalCluster with this many worker processes (default one
        per core). ``0``: no Dask, every task in this process, one after the other.
    warm_start : bool
        Start each task from the nearest converged finished task.
    progress : bool
        Draw the progress bar on ``stream`` (stderr).

    Returns
    -------
    BatchReport
        Also after Ctrl-C (``interrupted`` set; the KeyboardInterrupt is not re-raised):
        every finished task is on disk and in the table.

    Raises
    ------
    InputError
        Before anything runs: a task id whose finished row on disk has another task.
    """
    t_start = time.perf_counter()
    out = Path(out)
    stream = stream or sys.stderr
    tasks = list(tasks)
    # Finished tasks: their row is on disk. A different task under the same id means the
    # folder belongs to another table: refuse rather than mix the two.
    pending, mismatched, neighbours = [], [], _Neighbours()
    skipped = 0
    for task in tasks:
        record = _read_row(out, task.id)
        if record is None or record["row"].get("status") == _RETRIED:
            pending.append(task)
            continue
        if record.get("task") != task.spec():
            mismatched.append(task.id)
            continue
        skipped += 1
    if mismatched:
        listing = ", ".join(map(repr, mismatched[:10])) + (" ..." if len(mismatched) > 10 else "")
        raise InputError(
            f"{out}: {len(mismatched)} finished task{'s' if len(mismatched) > 1 else ''} in this "
            f"folder differ from the table's task of the same id ({listing}); use another --out "
            "folder, or delete those tasks' folders to solve them again"
        )
    blob = pickle.dumps(robot)
    key = hashlib.sha1(blob).hexdigest()
    bar = _Progress(len(pending), skipped, stream, progress)
    interrupted = False

    def record(task: Task, result: dict) -> None:
        row, solution = result["row"], result["solution"]
        _write_task(out, task, row, solution)
        if warm_start and solution is not None and solution.converged:
            neighbours.add(task, solution.controls, solution.dt)
        bar.update(row["status"])

    def submit_args(task: Task):
        guess, source = neighbours.guess(task) if warm_start else (None, None)
        return (key, blob, task, guess, source)

    try:
        if not pending:
            pass
        elif workers == 0 and client is None and scheduler is None:
            for task in pending:
                record(task, _solve_task(*submit_args(task)))
        else:
            with embedded_cluster(workers, scheduler=scheduler, client=client) as c:
                bar.restart()
                _run_on(c, pending, submit_args, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        rows = read_rows(out, tasks)
        table = write_table(rows, out / TABLE_NAME)
    return BatchReport(out, table, rows, bar.done, skipped, interrupted,
                       time.perf_counter() - t_start)


def _run_on(client, pending: list[Task], submit_args, record) -> None:
    """Keep a few tasks per worker in flight (so that warm starts can use the latest
    finished neighbours, and the scheduler holds a window, not the whole table); record
    each as it finishes."""
    from distributed import as_completed

    window = max(4, 2 * _nworkers(client))
    token = uuid.uuid4().hex[:8]
    todo = iter(pending)
    futures: dict[Any, Task] = {}

    def submit(task: Task):
        fut = client.submit(_solve_task, *submit_args(task), key=f"tocopt-{task.id}-{token}",
                            pure=False)
        futures[fut] = task
        return fut

    # The results come with as_completed's own tracking: Future.result() would wait in
    # distributed's sync(), where a Ctrl-C that lands before its coroutine has started
    # makes distributed log a NameError traceback from its cancel callback.
    ac = as_completed([submit(t) for t in itertools.islice(todo, window)], with_results=True,
                      raise_errors=False)
    try:
        for fut, result in ac:
            task = futures.pop(fut)
            if fut.status != "finished":  # KilledWorker after allowed-failures, lost data, ...
                exc = result[1] if isinstance(result, tuple) else result
                row = {c: None for c in ROW_COLUMNS}
                row.update(id=task.id, row=task.row, N=task.N, q0=list(task.q0),
                           qf=list(task.qf), status=_RETRIED,
                           error=f"{type(exc).__name__}: {exc}")
                result = {"row": row, "solution": None}
            record(task, result)
            nxt = next(todo, None)
            if nxt is not None:
                ac.add(submit(nxt))
    finally:
        for fut in list(futures):
            fut.cancel()


# --------------------------------------------------------------------------- solve_many
def solve_many(problems: Sequence, settings=None, client=None, *, workers: int | None = None,
               initial_guesses: Sequence | None = None, progress: bool = False) -> list:
    """Solve many problems on Dask; the solutions in input order.

    Parameters
    ----------
    problems : sequence of tocopt.TimeOptimalProblem
        Robot or ODE problems (an :class:`tocopt.ODESystem`'s functions must pickle, i.e.
        be module-level functions).
    settings : SolverSettings or {'default', 'paper'}, optional
        For every problem. A callback must pickle (a module-level function); it runs on
        the workers.
    client : distributed.Client, optional
        None: an embedded LocalCluster with ``workers`` worker processes (default one per
        core), closed at the end.
    initial_guesses : sequence, optional
        One per problem, as :func:`tocopt.solve` takes them (None entries allowed).
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    list of Solution
        ``solutions[i].problem is problems[i]``: the problem objects are the caller's (the
        copy that travelled to the worker is dropped).

    Raises
    ------
    InputError
        Before anything runs: not problems, settings that are invalid or do not pickle,
        or ``initial_guesses`` of the wrong length.
    Exception
        What a solve raised on a worker (re-raised here); on Ctrl-C the tasks in flight
        are cancelled and KeyboardInterrupt propagates.
    """
    from ..problem import TimeOptimalProblem
    from ..settings import SolverSettings

    problems = list(problems)
    for i, p in enumerate(problems):
        if not isinstance(p, TimeOptimalProblem):
            raise InputError(f"problems[{i}] is a {type(p).__name__}, not a tocopt.TimeOptimalProblem")
    if settings is None or isinstance(settings, str):
        settings = SolverSettings.preset(settings or "default")
    if not isinstance(settings, SolverSettings):
        raise InputError("settings must be a tocopt.SolverSettings, 'default' or 'paper'")
    for p in {id(p.robot): p for p in problems}.values():
        settings.validate(p.n)
    try:
        pickle.dumps(settings)
    except pickle.PicklingError as exc:
        raise InputError(str(exc)) from None
    guesses = [None] * len(problems) if initial_guesses is None else list(initial_guesses)
    if len(guesses) != len(problems):
        raise InputError(f"initial_guesses has {len(guesses)} entries for {len(problems)} problems")
    if not problems:
        return []
    from distributed import as_completed

    results: list = [None] * len(problems)
    with embedded_cluster(workers, client=client) as c:
        token = uuid.uuid4().hex[:8]
        index = {}
        for i, (p, g) in enumerate(zip(problems, guesses)):
            fut = c.submit(_solve_problem, p, settings, g, key=f"tocopt-solve-{i}-{token}",
                           pure=False)
            index[fut] = i
        bar = _Progress(len(problems), 0, enabled=progress)
        try:
            # results through as_completed, not Future.result(): see _run_on
            for fut, solution in as_completed(list(index), with_results=True):
                i = index[fut]
                results[i] = replace(solution, problem=problems[i])
                bar.update(solution.status.value)
        finally:
            bar.close()
            for fut in index:
                fut.cancel()
    return results
