"""The output folder of a batch: an append-only log of Parquet parts, the optional result
file of each task, and the table users read::

    DIR/parts/part-000001.parquet ...  the log: rows as they arrive, a part per batch
    DIR/tasks/ID/result.json           a task's full result (tocopt.load reads it), kept
                                       for all tasks, the failed ones or none
    DIR/results.parquet                one row per task of the table (ROW_COLUMNS), in
                                       table order

The client writes every file (workers need no shared file system), each atomically
(:func:`tocopt.io.atomic.atomic_write`). A task's result file is written before its row
enters the log, and the rows are flushed as one part every ``flush_rows`` rows or every
``flush_seconds`` (whichever comes first): so a row in a part means its task is complete,
and a client killed outright (``kill -9``) loses at most the rows of its last second. A
resume reads the parts (a few hundred files for 100,000 tasks), not a file per task.

Each row of the log carries its task (as JSON), and each part's name the SHA-256 digest
of its content: a part edited on disk no longer matches, and its tasks are solved again
rather than trusted.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import threading
import time
import warnings
from pathlib import Path
from typing import Sequence

from tocopt.errors import InputError

__all__ = ["TABLE_NAME", "PARTS", "ROW_COLUMNS", "RETRIED", "KEEP", "blank_row",
           "task_json", "default_keep", "ResultLog", "read_log", "read_rows", "rows_table",
           "write_table"]

TABLE_NAME = "results.parquet"
PARTS = "parts"

#: Columns of ``results.parquet``, in order: the task's id and row number, its status
#: (a :class:`tocopt.Status` value, ``failed`` for a refused problem, ``error`` for an
#: unexpected exception), ``t_f`` and ``dt`` [s], ``N``, the final-state error of the
#: DOP853 re-simulation (``final_state_error`` = max of ``position_error`` [rad] and
#: ``velocity_error`` [rad/s]), ``iterations``, ``wall_time`` [s] (on the worker),
#: ``worker`` (its address, ``local`` in-process) and ``worker_pid``, ``error`` (the
#: message of a failed task), ``warm_start_from`` (the id of the task it started from),
#: ``result`` (the result file, relative to the output folder; None when not kept), ``q0``
#: and ``qf`` [rad].
ROW_COLUMNS = (
    "id", "row", "status", "t_f", "dt", "N", "final_state_error", "position_error",
    "velocity_error", "iterations", "wall_time", "worker", "worker_pid", "error",
    "warm_start_from", "result", "q0", "qf",
)

#: The statuses a rerun solves again: an unexpected exception (or a task that killed its
#: workers), and a solve stopped by Ctrl-C or a signal. Every other row marks its task
#: finished for good.
RETRIED = ("error", "interrupted")

#: Which result files are kept: every task's, those of tasks that did not converge, none.
KEEP = ("all", "failed", "none")

_PART = re.compile(r"^part-(\d{6,})-([0-9a-f]{16})\.parquet$")


def _schema(log: bool):
    import pyarrow as pa

    fields = [
        ("id", pa.string()), ("row", pa.int64()), ("status", pa.string()),
        ("t_f", pa.float64()), ("dt", pa.float64()), ("N", pa.int64()),
        ("final_state_error", pa.float64()), ("position_error", pa.float64()),
        ("velocity_error", pa.float64()), ("iterations", pa.int64()),
        ("wall_time", pa.float64()), ("worker", pa.string()), ("worker_pid", pa.int64()),
        ("error", pa.string()), ("warm_start_from", pa.string()), ("result", pa.string()),
        ("q0", pa.list_(pa.float64())), ("qf", pa.list_(pa.float64())),
    ]
    if log:
        fields.append(("task", pa.string()))
    return pa.schema(fields)


def blank_row(task) -> dict:
    """A row of :data:`ROW_COLUMNS` for ``task``: its id, row, N, q0 and qf, the rest None."""
    row = dict.fromkeys(ROW_COLUMNS)
    row.update(id=task.id, row=task.row, N=task.N, q0=list(task.q0), qf=list(task.qf))
    return row


def task_json(task) -> str:
    """A task's spec as the compact JSON text stored beside its row (and compared on
    reruns)."""
    return json.dumps(task.spec(), allow_nan=True, separators=(",", ":"))


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def default_keep(count: int) -> str:
    """``all`` result files below 1,000 tasks, only the ``failed`` ones from 1,000 on (a
    full MK2 result is about 27 kB: 2.7 GB for 100,000 tasks)."""
    return "all" if count < 1000 else "failed"


def _keeps(keep: str, row: dict) -> bool:
    return keep == "all" or (keep == "failed" and row.get("status") != "converged")


class ResultLog:
    """The rows of a run as they arrive, flushed to the parts log in batches.

    Parameters
    ----------
    out : Path
        The output folder.
    keep : {'all', 'failed', 'none'}
        Which tasks' ``result.json`` to write (see :data:`KEEP`).
    history : bool
        Keep the iteration history in the result files (about half of an MK2 result).
    flush_rows : int
        A part is written when this many rows wait (default 2000).
    flush_seconds : float
        ... or when the oldest waiting row is this old [s] (default 1.0), also while no
        other result arrives (a background thread looks every tenth of it).

    Use as a context manager: leaving it flushes what is left.
    """

    def __init__(self, out: Path, *, keep: str = "all", history: bool = True,
                 flush_rows: int = 2000, flush_seconds: float = 1.0) -> None:
        if keep not in KEEP:
            raise InputError(f"keep_results must be one of {', '.join(KEEP)}, got {keep!r}")
        self.out, self.keep, self.history = Path(out), keep, history
        self.flush_rows, self.flush_seconds = int(flush_rows), float(flush_seconds)
        self.folder = self.out / PARTS
        self.next = 1 + max((int(m.group(1)) for m in map(_PART.match, _names(self.folder)) if m),
                            default=0)
        self.waiting: list[dict] = []
        self.since: float | None = None
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.timer = threading.Thread(target=self._tick, name="tocopt-batch-flush", daemon=True)
        self.parts_written = 0

    def __enter__(self) -> "ResultLog":
        self.timer.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.timer.join()
        self.flush()

    def add(self, task, row: dict, solution, spec: str | None = None) -> None:
        """Record a finished task: its result file first (if kept), then its row.
        ``spec``: the task's :func:`task_json`, if already made (by the worker)."""
        if solution is not None and _keeps(self.keep, row):
            from dataclasses import replace

            from tocopt.io.writing import save

            kept = solution if self.history else replace(solution, history=())
            save(kept, self.out / "tasks" / task.id / "result.json")
            row["result"] = f"tasks/{task.id}/result.json"
        entry = dict(row)  # from_pylist takes the schema's columns from it
        entry["task"] = task_json(task) if spec is None else spec
        with self.lock:
            self.waiting.append(entry)
            if self.since is None:
                self.since = time.monotonic()
            due = len(self.waiting) >= self.flush_rows
        if due:
            self.flush()

    def flush(self) -> None:
        """Write the waiting rows as the next part (atomically), if any wait."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        from tocopt.io.atomic import atomic_write

        with self.lock:
            if not self.waiting:
                return
            table = pa.Table.from_pylist(self.waiting, schema=_schema(log=True))
            sink = pa.BufferOutputStream()
            pq.write_table(table, sink)
            data = sink.getvalue().to_pybytes()
            atomic_write(self.folder / f"part-{self.next:06d}-{_digest(data)}.parquet",
                         lambda f: f.write(data), binary=True)
            self.next += 1
            self.parts_written += 1
            self.waiting.clear()
            self.since = None

    def _tick(self) -> None:
        while not self.stop.wait(self.flush_seconds / 10):
            since = self.since
            if since is not None and time.monotonic() - since >= self.flush_seconds:
                self.flush()


def _names(folder: Path) -> list[str]:
    try:
        return os.listdir(folder)
    except FileNotFoundError:
        return []


def _old_format(out: Path) -> bool:
    """A folder of tocopt before the parts log: tasks/ID/row.json files, no parts/."""
    return not (out / PARTS).is_dir() and any((out / "tasks").glob("*/row.json"))


def read_log(out: str | os.PathLike):
    """The parts log of a folder: its rows, and the latest row of each task id (a rerun's
    row replaces an earlier ``error`` or ``interrupted`` one).

    Returns
    -------
    table : pyarrow.Table
        Every row of the intact parts, in log order (:data:`ROW_COLUMNS` plus ``task``,
        the task's spec as JSON text). A part whose content no longer matches the
        SHA-256 digest in its name (edited on disk) is left out, with a warning naming
        it: its tasks are solved again.
    latest : dict
        Task id -> index of its latest row in ``table``.

    Raises
    ------
    InputError
        ``out`` holds a batch of an older tocopt (row.json files per task).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = Path(out)
    if _old_format(out):
        raise InputError(
            f"{out} holds a batch written by an older tocopt (tasks/ID/row.json files); "
            "this version keeps its rows in parts/*.parquet. Its results.parquet and "
            "result.json files stay readable as they are: give another --out folder to run "
            "the table with this version")
    found = sorted((int(m.group(1)), m.group(2), m.group(0))
                   for m in map(_PART.match, _names(out / PARTS)) if m)
    tables, edited = [], []
    for _, digest, name in found:
        data = (out / PARTS / name).read_bytes()
        if _digest(data) != digest:
            edited.append(name)
            continue
        tables.append(pq.read_table(pa.BufferReader(data)))
    if edited:
        shown = ", ".join(edited[:5]) + (" ..." if len(edited) > 5 else "")
        warnings.warn(f"{out}: {len(edited)} part{'s' if len(edited) > 1 else ''} of the log "
                      f"do not match their checksum (edited on disk?): {shown}; their tasks "
                      "are solved again", stacklevel=2)
    table = pa.concat_tables(tables) if tables else _schema(log=True).empty_table()
    latest = {task_id: i for i, task_id in enumerate(table.column("id").to_pylist())}
    return table, latest


def read_rows(out: str | os.PathLike, tasks: Sequence) -> list[dict]:
    """The latest rows in the log of the given tasks, in their order (tasks not yet run
    left out), as dicts of :data:`ROW_COLUMNS`."""
    import pyarrow as pa

    table, latest = read_log(out)
    wanted = [latest[t.id] for t in tasks if t.id in latest]
    return table.take(pa.array(wanted, type=pa.int64())).select(list(ROW_COLUMNS)).to_pylist()


def rows_table(rows: Sequence[dict]):
    """``rows`` (dicts with :data:`ROW_COLUMNS`) as a pyarrow Table of the table's schema."""
    import pyarrow as pa

    return pa.Table.from_pylist([{c: r.get(c) for c in ROW_COLUMNS} for r in rows],
                                schema=_schema(log=False))


def write_table(rows, path: str | os.PathLike) -> Path:
    """``rows`` (dicts with :data:`ROW_COLUMNS`, or a pyarrow Table with those columns)
    as a Parquet table, written atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from tocopt.io.atomic import atomic_write

    table = rows if isinstance(rows, pa.Table) else rows_table(rows)
    table = table.select(list(ROW_COLUMNS)).cast(_schema(log=False))
    return atomic_write(path, lambda f: pq.write_table(table, f), binary=True)
