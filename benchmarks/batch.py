"""Batch runs at scale: what the runner itself costs per task, measured with tasks that
do no solving, and short real MK2 moves.

Run: ``python benchmarks/batch.py`` (10,000 no-op tasks and 10,000 MK2 moves at N = 6
on an embedded cluster of 2 workers; ``--tasks``, ``--mk2-moves``, ``--resume-tasks`` to
change the sizes, ``--external`` to add a ``dask scheduler`` + ``dask worker`` on
127.0.0.1 started and stopped here).

Printed, per configuration:

- tasks/s: finished tasks per second of ``run_batch`` (the cluster already started);
- Dask per task: ``client.map`` of ``--dask-tasks`` no-op tasks, gathered (the
  scheduler's and workers' share, no tocopt in it);
- client write per task: ``ResultLog.add`` of that many rows, flushes included (the
  client's share for the folder);
- resume: a second ``run_batch`` into the finished folder (reads the log, skips every
  task, writes ``results.parquet``), and the same for a log of ``--resume-tasks`` rows;
- disk per task: the output folder's bytes over the tasks.

No-op task: the row of a converged task with made-up values, at once. MK2 moves: from
q = 0 to the paper's goal (90, -90, 90, 0, 0) deg with joints 1-3 moved by up to +-15 deg
(uniform, seed 0), N = 6, default settings. The machine is shared: compare figures of one
run.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np

import distributed
import tocopt
from tocopt import batch
from tocopt.batch.store import ResultLog, blank_row
from tocopt.problem.paper_cases import example_robot, robot_file


def noop_task(robot_key, robot_blob, task, guess, guess_from):
    """A task that does nothing: the row of a converged task, at once."""
    row = blank_row(task)
    row.update(status="converged", t_f=1.0, dt=0.1, iterations=1, wall_time=0.0,
               worker="bench", worker_pid=os.getpid(), final_state_error=0.0,
               position_error=0.0, velocity_error=0.0)
    return {"row": row, "solution": None}


def nothing(x):
    return x


def noop_tasks(count: int) -> list[batch.Task]:
    return [batch.Task(f"t{i:06d}", (0.0, 0.0), (0.5, 0.1 + i * 1e-6), 6, row=i + 1)
            for i in range(count)]


def mk2_moves(robot, count: int, N: int) -> list[batch.Task]:
    rng = np.random.default_rng(0)
    paper = np.radians([90.0, -90.0, 90.0, 0.0, 0.0])
    span = np.radians([15.0, 15.0, 15.0, 0.0, 0.0])
    return [batch.Task(f"m{i:06d}", tuple(np.zeros(robot.nq)),
                       tuple(float(x) for x in paper + rng.uniform(-1, 1, robot.nq) * span), N,
                       row=i + 1) for i in range(count)]


def disk(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def dask_per_task(client, count: int) -> float:
    client.gather(client.map(nothing, range(50), pure=False))  # warm the path
    t = time.perf_counter()
    client.gather(client.map(nothing, range(count), pure=False))
    return (time.perf_counter() - t) / count


def write_per_task(tasks, folder: Path) -> float:
    rows = [noop_task(None, None, t, None, None)["row"] for t in tasks]
    t = time.perf_counter()
    with ResultLog(folder, keep="none") as log:
        for task, row in zip(tasks, rows):
            log.add(task, row, None)
    return (time.perf_counter() - t) / len(tasks)


def run(tasks, robot, out: Path, client, task_function=None) -> dict:
    t = time.perf_counter()
    report = batch.run_batch(tasks, robot, out, client=client, progress=False,
                             task_function=task_function)
    wall = time.perf_counter() - t
    t = time.perf_counter()
    again = batch.run_batch(tasks, robot, out, client=client, progress=False,
                            task_function=task_function)
    resume = time.perf_counter() - t
    assert again.ran == 0 and again.skipped == len(tasks)
    return {"rate": report.ran / wall, "wall": wall, "resume": resume,
            "disk": disk(out) / len(tasks), "report": report}


@contextmanager
def external_cluster(workers: int):
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, stopped at the end."""
    port = 40000 + os.getpid() % 20000
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    scheduler = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                                  "--host", "127.0.0.1", "--port", str(port),
                                  "--dashboard-address", "127.0.0.1:0", "--no-show"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                               f"tcp://127.0.0.1:{port}", "--host", "127.0.0.1", "--nworkers",
                               str(workers), "--nthreads", "1", "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:
        with distributed.Client(f"tcp://127.0.0.1:{port}", timeout="60s") as client:
            client.wait_for_workers(workers, timeout=120)
            yield client
    finally:
        for proc in (worker, scheduler):
            proc.terminate()
        for proc in (worker, scheduler):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()


def resume_of(count: int, folder: Path) -> tuple[float, float]:
    """Seconds to write a log of ``count`` finished rows, and to resume from it (nothing
    to run: read the log, write results.parquet)."""
    tasks = noop_tasks(count)
    write = write_per_task(tasks, folder) * count
    robot = example_robot("2dof")
    t = time.perf_counter()
    report = batch.run_batch(tasks, robot, folder, workers=0, progress=False)
    assert report.skipped == count and report.ran == 0
    return write, time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=10_000, help="no-op tasks (default 10000)")
    ap.add_argument("--mk2-moves", type=int, default=10_000, help="MK2 moves (default 10000)")
    ap.add_argument("-N", type=int, default=6, help="MK2 control intervals (default 6)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--resume-tasks", type=int, default=100_000,
                    help="rows of the log a resume reads (default 100000)")
    ap.add_argument("--dask-tasks", type=int, default=2000,
                    help="no-op tasks of the plain Dask measurement (default 2000)")
    ap.add_argument("--external", action="store_true",
                    help="also on an external dask scheduler + dask worker on 127.0.0.1")
    args = ap.parse_args()
    print(f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"tocopt {tocopt.__version__}, distributed {distributed.__version__}")
    tmp = Path(tempfile.mkdtemp(prefix="tocopt-batch-bench-"))
    try:
        robot2 = example_robot("2dof")
        tasks = noop_tasks(args.tasks)
        configs = [("embedded", lambda: batch.embedded_cluster(args.workers))]
        if args.external:
            configs.append(("external", lambda: external_cluster(args.workers)))
        print(f"\n{'':32s} {'tasks/s':>8s} {'wall [s]':>9s} {'resume [s]':>10s} "
              f"{'disk/task [B]':>13s} {'Dask/task [ms]':>14s}")
        for name, cluster in configs:
            with cluster() as client:
                client.wait_for_workers(args.workers, timeout=120)
                dask = dask_per_task(client, args.dask_tasks)
                r = run(tasks, robot2, tmp / f"noop-{name}", client, noop_task)
                print(f"{f'{args.tasks} no-op, {name} {args.workers} workers':32s} "
                      f"{r['rate']:8.1f} {r['wall']:9.1f} {r['resume']:10.2f} {r['disk']:13.0f} "
                      f"{dask * 1e3:14.3f}")
                if name == "embedded" and args.mk2_moves:
                    mk2 = tocopt.Robot.from_urdf(robot_file("mk2"))
                    m = run(mk2_moves(mk2, args.mk2_moves, args.N), mk2, tmp / "mk2", client)
                    counts = m["report"].counts()
                    print(f"{f'{args.mk2_moves} MK2 N={args.N}, {name} {args.workers} workers':32s} "
                          f"{m['rate']:8.1f} {m['wall']:9.1f} {m['resume']:10.2f} "
                          f"{m['disk']:13.0f}   {counts}")
        write = write_per_task(tasks, tmp / "write")
        print(f"\nclient write per task (ResultLog.add, {args.tasks} rows, flushes included): "
              f"{write * 1e3:.3f} ms")
        if args.resume_tasks:
            wrote, resumed = resume_of(args.resume_tasks, tmp / "resume")
            print(f"resume of a {args.resume_tasks}-task folder: {resumed:.2f} s "
                  f"(writing its log took {wrote:.1f} s; disk "
                  f"{disk(tmp / 'resume') / args.resume_tasks:.0f} B per task)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
