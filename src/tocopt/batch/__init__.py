"""Many motions at once: a table of moves solved on Dask, with nothing lost.

Two entry points:

- :func:`solve_many` -- a list of :class:`tocopt.TimeOptimalProblem` in, the list of
  :class:`tocopt.Solution` out (input order), solved on a ``dask.distributed`` client:
  an embedded ``LocalCluster`` (one single-threaded worker process per core, bound to
  127.0.0.1, no dashboard) unless one is given.
- :func:`run_batch` -- the runner behind ``tocopt batch`` and ``tocopt map``: a task
  table (:func:`read_tasks`, CSV or JSONL, one move per row) for one robot, solved into an
  output folder (:mod:`tocopt.batch.store`): ``results.parquet``, one row per task, and
  optionally each task's ``result.json``.

An interruption (Ctrl-C, SIGTERM, SIGHUP, a crash) leaves every finished task on disk;
running the same command again skips them (except rows with status ``error`` or
``interrupted``, which are solved again) and rewrites ``results.parquet``: one row per
task, never a duplicate. A task whose problem is refused (:class:`tocopt.InputError`,
e.g. a goal outside the joint ranges or one the motors cannot hold) is recorded as
``failed`` with its message and the others go on. A worker that dies mid-task has its
task rerun elsewhere by Dask (the scheduler's ``allowed-failures``, 3 by default); a task
that kills three workers is recorded as ``error``.

Warm starts (``warm_start=True``): each task starts from the converged solution of the
nearest finished task (:mod:`tocopt.batch.warm`). The result then depends on the order in
which tasks finish.

The package, one concept per module: ``tasks`` (tables and maps), ``store`` (the output
folder), ``worker`` (what runs on a worker), ``cluster`` (Dask), ``script_guard``,
``progress``, ``warm``, ``report`` and ``runner``. Only this package (and ``tocopt map``'s
plot) imports Dask and pyarrow, and only when a run starts; the core does not.
"""

from __future__ import annotations

from tocopt.batch.cluster import embedded_cluster
from tocopt.batch.report import BatchReport
from tocopt.batch.runner import run_batch, solve_many
from tocopt.batch.store import KEEP, ROW_COLUMNS, TABLE_NAME, read_log, read_rows, write_table
from tocopt.batch.tasks import Task, map_tasks, read_tasks, tasks_from_records, write_tasks
from tocopt.batch.warm import resample_guess
from tocopt.batch.worker import solve_task

__all__ = [
    "Task",
    "BatchReport",
    "ROW_COLUMNS",
    "TABLE_NAME",
    "KEEP",
    "read_tasks",
    "tasks_from_records",
    "run_batch",
    "solve_many",
    "solve_task",
    "embedded_cluster",
    "read_log",
    "read_rows",
    "write_table",
    "resample_guess",
    "map_tasks",
    "write_tasks",
]
