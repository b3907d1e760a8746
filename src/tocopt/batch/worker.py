"""What runs on a worker: one task of a table (:func:`solve_task`) or one problem of
:func:`tocopt.solve_many` (:func:`solve_problem`)."""

from __future__ import annotations

import os
import pickle
import time
from typing import Any

from tocopt.errors import InputError
from tocopt.batch.store import RETRIED, blank_row, task_json

__all__ = ["solve_task", "run_chunk", "solve_problem", "worker_name"]

_ROBOTS: dict[str, Any] = {}  # per worker process: unpickled robots by digest


def worker_name() -> str:
    """The Dask worker's address, ``local`` outside a worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


def solve_task(robot_key: str, robot_blob: bytes, task, guess, guess_from) -> dict:
    """Run one task where it lands (a Dask worker, or this process).

    Parameters
    ----------
    robot_key : str
        Digest of ``robot_blob``: a worker unpickles each robot once.
    robot_blob : bytes
        The pickled :class:`tocopt.Robot`.
    task : Task
    guess : (controls (N, m) [N m], dt [s]) or None
        A warm start.
    guess_from : str or None
        The id of the task the guess comes from (recorded in the row).

    Returns
    -------
    dict
        ``row`` (the table row, :data:`ROW_COLUMNS`) and ``solution`` (a
        :class:`tocopt.Solution`, None when the problem was refused). Never raises for a
        refused problem: the row says ``failed`` with the message.
    """
    from tocopt.solver.entry import solve

    start = time.perf_counter()
    robot = _ROBOTS.get(robot_key)
    if robot is None:
        robot = _ROBOTS[robot_key] = pickle.loads(robot_blob)
    row = blank_row(task)
    row.update(worker=worker_name(), worker_pid=os.getpid(), warm_start_from=guess_from)
    solution = None
    try:
        solution = solve(task.problem(robot), task.settings(), initial_guess=guess)
    except InputError as exc:
        row.update(status="failed", error=" ".join(str(exc).split()))
    except Exception as exc:  # noqa: BLE001 - recorded, and retried on a rerun
        row.update(status=RETRIED[0], error=f"{type(exc).__name__}: {exc}")
    else:
        e = solution.final_state_error
        row.update(status=solution.status.value, t_f=solution.t_final, dt=float(solution.dt),
                   final_state_error=e.max, position_error=e.position, velocity_error=e.velocity,
                   iterations=int(solution.iterations))
    row["wall_time"] = time.perf_counter() - start
    return {"row": row, "solution": solution}


def run_chunk(run_task, robot_key: str, robot_blob: bytes, items: list) -> list[dict]:
    """Several tasks in one Dask task, one after the other: Dask's own cost per task
    (milliseconds) then counts once per chunk, not once per move.

    Parameters
    ----------
    run_task : callable
        :func:`solve_task` or a function of its signature.
    items : list of (Task, guess, guess_from)

    Returns
    -------
    list of dict
        One result per item, as :func:`solve_task` returns it, plus ``task_json`` (the
        task's spec for the log, made here rather than on the busy client); an exception
        of one task becomes its ``error`` row, and the others still run.
    """
    results = []
    for task, guess, guess_from in items:
        try:
            result = dict(run_task(robot_key, robot_blob, task, guess, guess_from))
        except Exception as exc:  # noqa: BLE001 - recorded, and retried on a rerun
            row = blank_row(task)
            row.update(status=RETRIED[0], error=f"{type(exc).__name__}: {exc}",
                       worker=worker_name(), worker_pid=os.getpid())
            result = {"row": row, "solution": None}
        result["task_json"] = task_json(task)
        results.append(result)
    return results


def solve_problem(problem, settings, guess):
    """solve_many's task: the solution, the problem left behind (the caller has it)."""
    from tocopt.solver.entry import solve

    return solve(problem, settings, initial_guess=guess)
