"""The runners: :func:`run_batch` (a task table into an output folder, behind
``tocopt batch`` and ``tocopt map``) and :func:`solve_many` (problems in, solutions out).

A run reads the output folder's log first (:func:`tocopt.batch.store.read_log`): tasks
with a finished row are skipped (except ``error`` and ``interrupted`` rows, which are
solved again), and a different task under a finished id is refused rather than mixed in.
The rest run on Dask (or in this process with ``workers=0``), a window of tasks at a time,
and each result goes into the log the moment it arrives. However the run ends (done,
Ctrl-C, SIGTERM or SIGHUP turned into KeyboardInterrupt by the command line), the log is
flushed and ``results.parquet`` written: every finished task is in it, once.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import sys
import time
import uuid
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Sequence

from tocopt.errors import InputError
from tocopt.batch.cluster import check_scheduler, check_workers, embedded_cluster, nworkers
from tocopt.batch.progress import Progress
from tocopt.batch.report import BatchReport
from tocopt.batch.script_guard import check_script_guard
from tocopt.batch.store import (RETRIED, ROW_COLUMNS, TABLE_NAME, ResultLog, blank_row, default_keep,
                    read_log, rows_table, write_table)
from tocopt.batch.warm import Neighbours
from tocopt.batch.worker import run_chunk, solve_problem, solve_task

__all__ = ["run_batch", "solve_many"]


def _finished(tasks, out: Path):
    """The folder's log, the finished tasks among ``tasks`` (id -> index of the row in the
    log) and the tasks still to run.

    Raises InputError if a finished row on disk holds another task under the same id."""
    log, latest = read_log(out)
    statuses = log.column("status").to_pylist()
    specs = log.column("task").to_pylist()
    done, pending, mismatched = {}, [], []
    for task in tasks:
        i = latest.get(task.id)
        if i is None or statuses[i] in RETRIED:
            pending.append(task)
        elif json.loads(specs[i]) != task.spec():  # json.loads is C, dumps mostly not
            mismatched.append(task.id)
        else:
            done[task.id] = i
    if mismatched:
        listing = ", ".join(map(repr, mismatched[:10])) + (" ..." if len(mismatched) > 10 else "")
        raise InputError(
            f"{out}: {len(mismatched)} finished task{'s' if len(mismatched) > 1 else ''} in this "
            f"folder differ from the table's task of the same id ({listing}); use another --out "
            "folder, or delete the folder to solve them again"
        )
    return log, done, pending


def _final_table(tasks, log, done: dict, new: dict):
    """The rows of ``tasks`` in table order: the finished ones from the log (``done``: id
    -> row index) and this run's (``new``: id -> row), this run's winning."""
    import numpy as np
    import pyarrow as pa

    old = [i for task_id, i in done.items() if task_id not in new]
    parts = [log.take(pa.array(old, type=pa.int64())).select(list(ROW_COLUMNS)),
             rows_table(list(new.values()))]
    table = pa.concat_tables([p.cast(parts[1].schema) for p in parts])
    position = {t.id: k for k, t in enumerate(tasks)}
    order = np.argsort(np.array([position[i] for i in table.column("id").to_pylist()],
                                dtype=np.int64), kind="stable")
    return table.take(pa.array(order, type=pa.int64()))


def run_batch(tasks: Sequence, robot, out: str | os.PathLike, *, client=None,
              scheduler: str | None = None, workers: int | None = None,
              warm_start: bool = False, progress: bool = True, stream=None,
              keep_results: str | None = None, history: bool = True,
              task_function: Callable | None = None, flush_seconds: float = 1.0,
              label: str = "tocopt batch") -> BatchReport:
    """Solve every task of a table for ``robot`` into ``out`` (see
    :mod:`tocopt.batch.store` for the folder).

    Parameters
    ----------
    tasks : sequence of Task
        From :func:`read_tasks` or :func:`map_tasks`.
    robot : tocopt.Robot
    out : path
        The output folder (created); rerunning into it resumes.
    client : distributed.Client, optional
        Run on this client (not closed).
    scheduler : str, optional
        Else connect to this scheduler address (``tcp://host:8786``).
    workers : int, optional
        Else start an embedded LocalCluster with this many worker processes (default one
        per core, at most :func:`tocopt.batch.cluster.worker_cap`). ``0``: no Dask, every
        task in this process, one after the other.
    warm_start : bool
        Start each task from the nearest converged finished task.
    progress : bool
        Draw the progress line on ``stream`` (stderr) when it is a terminal.
    keep_results : {'all', 'failed', 'none'}, optional
        Which tasks keep a ``tasks/ID/result.json``: all, those that did not converge, or
        none. Default ``all`` below 1,000 tasks, ``failed`` from 1,000 on.
    history : bool
        Keep each solve's iteration history in its result file (default True).
    task_function : callable, optional
        What runs on the worker for each task, with the signature and return value of
        :func:`tocopt.batch.worker.solve_task` (default that function); benchmarks give
        a function that does nothing to measure the runner itself.
    flush_seconds : float
        Rows wait at most this long [s] before they are written to the log (default 1).
    label : str
        The progress line's first words (``tocopt map`` for a map).

    Returns
    -------
    BatchReport
        Also after Ctrl-C (``interrupted`` set; the KeyboardInterrupt is not re-raised):
        every finished task is on disk and in the table.

    Raises
    ------
    InputError
        Before anything runs: a task id whose finished row on disk has another task, a
        folder of an older tocopt, a bad ``workers`` or ``scheduler``, or a call from the
        top level of an unguarded script (see :mod:`tocopt.batch.script_guard`).
    """
    t_start = time.perf_counter()
    out = Path(out)
    stream = stream or sys.stderr
    tasks = list(tasks)
    embedded = client is None and scheduler is None
    if scheduler is not None:
        check_scheduler(scheduler)
    if embedded:
        check_workers(workers)
        if workers != 0:
            check_script_guard("run_batch")
    keep = default_keep(len(tasks)) if keep_results is None else keep_results
    run_task = solve_task if task_function is None else task_function
    log_rows, done, pending = _finished(tasks, out)
    skipped = len(done)
    new: dict[str, dict] = {}
    log = ResultLog(out, keep=keep, history=history, flush_seconds=flush_seconds)
    blob = pickle.dumps(robot)
    key = hashlib.sha1(blob).hexdigest()
    neighbours = Neighbours()
    bar = Progress(len(pending), skipped, stream, progress,
                   label=label)
    interrupted = False

    def record(task, result: dict) -> None:
        row, solution = result["row"], result["solution"]
        log.add(task, row, solution, result.get("task_json"))
        new[task.id] = row
        if warm_start and solution is not None and solution.converged:
            neighbours.add(task, solution.controls, solution.dt)
        bar.update(row["status"])

    def submit_args(task):
        guess, source = neighbours.guess(task) if warm_start else (None, None)
        return (key, blob, task, guess, source)

    try:
        with log:
            if not pending:
                pass
            elif workers == 0 and embedded:
                for task in pending:
                    result = run_task(*submit_args(task))
                    record(task, result)
                    if result["row"]["status"] == "interrupted":  # Ctrl-C inside the solve
                        raise KeyboardInterrupt
            else:
                with embedded_cluster(workers, scheduler=scheduler, client=client) as c:
                    bar.restart()
                    _run_on(c, pending, run_task, submit_args, record, warm_start)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
        final = _final_table(tasks, log_rows, done, new)
        table = write_table(final, out / TABLE_NAME)
    return BatchReport(out, table, final, bar.done, skipped, interrupted,
                       time.perf_counter() - t_start)


def chunk_size(mean_task_seconds: float | None, remaining: int, workers: int,
               target: float = 1.0, largest: int = 256) -> int:
    """Tasks per Dask task: enough that a chunk keeps its worker busy about ``target``
    seconds (Dask costs milliseconds per task of its own: at 100 workers on moves of
    0.4 s, one Dask task per move would ask 250 tasks/s of the scheduler), never more
    than a fair share of what is left (so that the last chunks still spread over every
    worker), between 1 and ``largest``. Before any task has finished (``mean_task_seconds`` None): 1."""
    if mean_task_seconds is None or math.isnan(mean_task_seconds):
        return 1
    by_time = largest if mean_task_seconds <= 0 else int(target / mean_task_seconds)
    fair = remaining // (2 * max(1, workers))
    return max(1, min(largest, by_time, fair))


def _run_on(client, pending: list, run_task, submit_args, record, warm_start: bool) -> None:
    """Keep a window of chunks in flight and record each task as its chunk finishes. With
    warm starts every chunk is one task and the window small (two per worker), so that
    each task can start from the latest finished neighbours; without, chunks grow to
    :func:`chunk_size` from the measured task times."""
    from distributed import as_completed

    n = nworkers(client)
    window = max(4, 2 * n) if warm_start else max(8, 4 * n)
    token = uuid.uuid4().hex[:8]
    todo = list(reversed(pending))  # popped from the end: table order
    futures: dict[Any, list] = {}
    spent = [0.0, 0]  # worker seconds, tasks: the mean task time

    def submit():
        mean = spent[0] / spent[1] if spent[1] else None
        size = 1 if warm_start else chunk_size(mean, len(todo), n)
        chunk = [todo.pop() for _ in range(min(size, len(todo)))]
        items = []
        for task in chunk:
            key, blob, _, guess, source = submit_args(task)
            items.append((task, guess, source))
        fut = client.submit(run_chunk, run_task, key, blob, items,
                            key=f"tocopt-{chunk[0].id}-{token}", pure=False)
        futures[fut] = chunk
        return fut

    # The results come with as_completed's own tracking: Future.result() would wait in
    # distributed's sync(), where a Ctrl-C that lands before its coroutine has started
    # makes distributed log a NameError traceback from its cancel callback.
    ac = as_completed([submit() for _ in range(min(window, len(todo)))], with_results=True,
                      raise_errors=False)
    try:
        for fut, results in ac:
            chunk = futures.pop(fut)
            if fut.status != "finished":  # KilledWorker after allowed-failures, lost data, ...
                exc = results[1] if isinstance(results, tuple) else results
                results = []
                for task in chunk:
                    row = blank_row(task)
                    row.update(status=RETRIED[0], error=f"{type(exc).__name__}: {exc}")
                    results.append({"row": row, "solution": None})
            for task, result in zip(chunk, results):
                record(task, result)
                spent[0] += result["row"].get("wall_time") or 0.0
                spent[1] += 1
            if todo:
                ac.add(submit())
    finally:
        for fut in list(futures):
            fut.cancel()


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
        core), closed at the end. Called from a script, that needs the script's
        ``if __name__ == "__main__":`` guard (its workers import the script again).
    initial_guesses : sequence, optional
        One per problem, as :func:`tocopt.solve` takes them (None entries allowed).
    progress : bool
        A progress line on stderr (when it is a terminal).

    Returns
    -------
    list of Solution
        ``solutions[i].problem is problems[i]``: the problem objects are the caller's (the
        copy that travelled to the worker is dropped).

    Raises
    ------
    InputError
        Before anything runs: not problems, settings that are invalid or do not pickle,
        ``initial_guesses`` of the wrong length, ``workers`` beyond the machine's cap, or
        a call from the top level of a script outside its ``__main__`` guard.
    Exception
        What a solve raised on a worker (re-raised here); on Ctrl-C the tasks in flight
        are cancelled and KeyboardInterrupt propagates.
    """
    from tocopt.problem.time_optimal import TimeOptimalProblem
    from tocopt.solver.settings import SolverSettings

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
    if client is None:
        check_workers(workers)
        check_script_guard("solve_many")
    from distributed import as_completed

    results: list = [None] * len(problems)
    with embedded_cluster(workers, client=client) as c:
        token = uuid.uuid4().hex[:8]
        index = {}
        for i, (p, g) in enumerate(zip(problems, guesses)):
            fut = c.submit(solve_problem, p, settings, g, key=f"tocopt-solve-{i}-{token}",
                           pure=False)
            index[fut] = i
        bar = Progress(len(problems), 0, enabled=progress, label="solve_many")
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
