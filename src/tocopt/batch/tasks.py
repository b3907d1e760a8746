"""Task tables: one move per row (CSV or JSONL), read into :class:`Task` values, and the
tasks of a cycle-time map.

Every bad row is reported at once, with its row and line numbers, as one
:class:`tocopt.InputError` raised before anything runs. Whatever a file holds (deep
nesting, numbers of thousands of digits, cells of any size, bytes that are not text), the
reader gives valid tasks or that error, never another exception.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Sequence

import numpy as np

from tocopt.errors import InputError

__all__ = ["Task", "COLUMNS", "MAX_MAP_CELLS", "MAX_CELL_CHARS", "read_tasks",
           "tasks_from_records", "map_tasks", "write_tasks"]

#: The largest cycle-time map (grid x grid goals): 100,000 cells (grid 316). Each cell is
#: a task held in memory and a row of the table; larger maps are better split into
#: several runs.
MAX_MAP_CELLS = 100_000

#: The largest CSV cell, in characters: the csv module's own field limit. A cell holds
#: a few numbers; anything near this size is not a task.
MAX_CELL_CHARS = csv.field_size_limit()

_ID = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")

COLUMNS = {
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
        from tocopt.problem.time_optimal import TimeOptimalProblem

        return TimeOptimalProblem(robot, np.array(self.q0), np.array(self.qf), N=self.N,
                                  dt_bounds=self.dt_bounds, control_bounds=self.control_bounds)

    def settings(self):
        from tocopt.solver.settings import SolverSettings

        settings = SolverSettings.preset(self.preset)
        if self.max_iterations is not None:
            settings = settings.replace(max_iterations=self.max_iterations)
        return settings


def _shown(value: Any, limit: int = 60) -> str:
    """``repr(value)``, cut to ``limit`` characters (a cell may hold megabytes)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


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
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be {m} numbers, got {_shown(value)}") from None
    if len(numbers) != m:
        raise ValueError(f"{name} has {len(numbers)} numbers, the robot has {m} joints")
    if not all(math.isfinite(x) for x in numbers):
        raise ValueError(f"{name} must be finite numbers, got {_shown(value)}")
    return tuple(x * scale for x in numbers)


def _number(value: Any, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a number, got {_shown(value)}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {_shown(value)}")
    return x


def _whole(value: Any, name: str) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a whole number >= 1, got {_shown(value)}")
    try:
        x = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a whole number >= 1, got {_shown(value)}") from None
    if not (math.isfinite(x) and x == int(x) and x >= 1):
        raise ValueError(f"{name} must be a whole number >= 1, got {_shown(value)}")
    return int(x)


def _task_from_record(record: dict, row: int, m: int, degrees: bool) -> Task:
    """One table row as a Task; ValueError with a message naming the column."""
    rec = {k: v for k, v in record.items() if v is not None and not (isinstance(v, str) and not v.strip())}
    settings = rec.pop("settings", None)
    if settings is not None:
        if not isinstance(settings, dict):
            raise ValueError(f"settings must be an object with preset / max_iterations, got {_shown(settings)}")
        for key, value in settings.items():
            rec.setdefault(key, value)
    if "dt_bounds" in rec:
        bounds = _vector(rec.pop("dt_bounds"), 2, "dt_bounds", 1.0)
        rec.setdefault("dt_min", bounds[0])
        rec.setdefault("dt_max", bounds[1])
    unknown = sorted(set(rec) - set(COLUMNS))
    if unknown:
        raise ValueError(f"unknown column{'s' if len(unknown) > 1 else ''} "
                         f"{', '.join(map(repr, unknown))}; the columns are {', '.join(COLUMNS)}")
    task_id = str(rec.get("id", row)).strip()
    if not _ID.match(task_id):
        raise ValueError(f"id {task_id!r} is not a usable name: letters, digits, '_', '.', '-' "
                         "(not first), at most 100 characters")
    scale = math.pi / 180.0 if degrees else 1.0
    for key in ("q0", "qf"):
        if key not in rec:
            raise ValueError(f"{key} is missing ({COLUMNS[key]})")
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
                raise ValueError(f"a task must be an object with q0, qf, ..., got {_shown(record)}")
            task = _task_from_record(record, row, m, degrees)
        except (ValueError, OverflowError) as exc:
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

    Columns (see ``COLUMNS``): ``id`` (optional), ``q0``, ``qf`` (m numbers each: in a CSV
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
            raise InputError(f"{p}: empty CSV; the first line names the columns ({', '.join(COLUMNS)})")
        fields = [f.strip() for f in reader.fieldnames]
        reader.fieldnames = fields

        def rows() -> Iterator[tuple[int, int, Any]]:
            i = 0
            while True:
                try:
                    rec = next(reader)
                except StopIteration:
                    return
                except csv.Error as exc:  # a cell over MAX_CELL_CHARS, a NUL byte
                    raise InputError(f"{p}: line {reader.line_num + 1}: not a readable CSV "
                                     f"row ({exc}); a cell holds at most {MAX_CELL_CHARS:,} "
                                     "characters") from None
                i += 1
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
            records.append((row, line_no, _json_record(line)))
    else:
        raise InputError(f"{p}: unknown table type {suffix!r}; give a .csv or .jsonl file")
    return tasks_from_records(records, m, degrees=degrees, where=str(p))


def _json_record(line: str) -> Any:
    """One JSONL line as a value, or a ValueError saying why it is not one."""
    try:
        return json.loads(line)
    except json.JSONDecodeError as exc:
        return ValueError(f"not JSON ({exc.msg})")
    except RecursionError:
        return ValueError("JSON nested too deep for a task")
    except ValueError as exc:  # an integer beyond Python's digit limit
        return ValueError(f"not a usable JSON value ({exc})")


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
    if grid * grid > MAX_MAP_CELLS:
        raise InputError(f"a grid of {grid} x {grid} goals is {grid * grid:,} tasks; at most "
                         f"{MAX_MAP_CELLS:,} ({math.isqrt(MAX_MAP_CELLS)} per joint) are made at "
                         "once: split the map into several runs")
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
    from tocopt.io.atomic import atomic_write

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


