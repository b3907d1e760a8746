"""Batch runs at scale: tasks per second for a serial loop and for the embedded Dask
cluster with 1 and 2 workers, Dask's own cost per task, the cost of the files written per
task, and whether warm starts save iterations on a cycle-time map.

Run: ``python benchmarks/batch.py`` (about 5 minutes on 2 shared cores; ``--moves``,
``-N``, ``--map-grid``, ``--map-robot`` to change the size, ``--skip-map`` to leave out
the warm-start comparison).

The moves: MK2 rest-to-rest from q = 0 to the paper's goal (90, -90, 90, 0, 0) deg with
joints 1-3 moved by up to +-15 deg (uniform, seed 0): moves like the paper's, each
converging in about 22 iterations; N = 20, dt in [0.005, 0.25] s, default settings. Every
rate is measured in this one run, on the same tasks; compare the ratios (the machine is
shared). The warm-start comparison solves a cycle-time map (joints 1 and 2, goals within
+-90 deg of q = 0) twice in this process, cold and warm: by default the two-link arm at
N = 10 (cheap); ``--map-robot mk2`` for the MK2 (minutes).
"""

from __future__ import annotations

import argparse
import os
import platform
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np

import distributed
import tocopt
from tocopt import batch
from tocopt.examples import robot_file


def moves(robot, count: int, N: int) -> list[batch.Task]:
    rng = np.random.default_rng(0)
    paper = np.radians([90.0, -90.0, 90.0, 0.0, 0.0])
    span = np.radians([15.0, 15.0, 15.0, 0.0, 0.0])
    tasks = []
    for i in range(count):
        qf = paper + rng.uniform(-1, 1, robot.nq) * span
        tasks.append(batch.Task(f"m{i:03d}", tuple(np.zeros(robot.nq)), tuple(qf), N,
                                (0.005, 0.25), row=i + 1))
    return tasks


def serial(tasks, robot) -> tuple[float, list]:
    t = time.perf_counter()
    out = []
    for task in tasks:
        try:
            out.append(tocopt.solve(task.problem(robot), task.settings()))
        except tocopt.InputError:
            out.append(None)
    return time.perf_counter() - t, out


def serial_one_blas_thread(count: int, N: int) -> float:
    """The serial loop in a child process with one BLAS thread, as Dask's workers run
    (its nanny sets OMP_NUM_THREADS=1 and the like): separates what the cluster gains
    from the BLAS setting from what it gains from processes."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, __file__, "--serial-only", "--moves", str(count),
                          "-N", str(N)], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["wall"]


def on_cluster(tasks, robot, workers: int, folder: Path) -> dict:
    t0 = time.perf_counter()
    with batch.embedded_cluster(workers) as client:
        client.wait_for_workers(workers, timeout=120)
        startup = time.perf_counter() - t0
        t = time.perf_counter()
        report = batch.run_batch(tasks, robot, folder, client=client, progress=False)
        wall = time.perf_counter() - t
        overhead = noop_overhead(client) if workers == 2 else None
    return {"startup": startup, "wall": wall, "report": report, "noop": overhead}


def noop_overhead(client, count: int = 1000, latency_rounds: int = 50) -> dict:
    """Dask's cost of a task that does nothing: throughput of ``count`` no-op tasks
    submitted at once, and the round trip of one task at a time."""
    client.gather(client.map(batch._noop, range(20), pure=False))  # warm the path
    t = time.perf_counter()
    futures = client.map(batch._noop, range(count), pure=False)
    client.gather(futures)
    throughput = (time.perf_counter() - t) / count
    del futures
    trips = []
    for i in range(latency_rounds):
        t = time.perf_counter()
        client.submit(batch._noop, i, pure=False).result()
        trips.append(time.perf_counter() - t)
    return {"per_task": throughput, "round_trip": statistics.median(trips)}


def file_costs(robot, solutions, tasks, folder: Path) -> dict:
    """Writing result.json + row.json per task (what the client does as results arrive),
    and rebuilding results.parquet from the row files at the end."""
    done = [(t, s) for t, s in zip(tasks, solutions) if s is not None]
    t = time.perf_counter()
    for task, solution in done:
        row = {c: None for c in batch.ROW_COLUMNS}
        row.update(id=task.id, status=solution.status.value, t_f=solution.t_final,
                   q0=list(task.q0), qf=list(task.qf))
        batch._write_task(folder, task, row, solution)
    write = (time.perf_counter() - t) / len(done)
    t = time.perf_counter()
    rows = batch.read_rows(folder, tasks)
    batch.write_table(rows, folder / batch.TABLE_NAME)
    table = (time.perf_counter() - t) / len(rows)
    return {"write": write, "table": table}


def warm_start_map(name: str, grid: int, N: int, folder: Path) -> None:
    """The map of joints 1 and 2 (goals within +-90 deg, q0 = 0), solved in this process
    (deterministic: each task's nearest finished neighbour is the previous cell of the
    serpentine), cold and warm."""
    robot = tocopt.Robot.from_urdf(robot_file(name))
    tasks = batch.map_tasks(robot, (0, 1), grid, np.zeros(robot.nq), N=N)
    results = {}
    for mode in ("cold", "warm"):
        t = time.perf_counter()
        report = batch.run_batch(tasks, robot, folder / mode, workers=0,
                                 warm_start=mode == "warm", progress=False)
        results[mode] = (time.perf_counter() - t, {r["id"]: r for r in report.rows})
    print(f"\nwarm starts on the {name} map, joints 1 and 2, {grid} x {grid} goals within +-90 deg, "
          f"N = {N}, in-process:")
    print(f"{'':6s} {'converged':>9s} {'iterations (median, mean, total)':>34s} {'wall [s]':>9s}")
    for mode, (wall, rows) in results.items():
        conv = [r for r in rows.values() if r["status"] == "converged"]
        its = [r["iterations"] for r in rows.values() if r["iterations"] is not None]
        print(f"{mode:6s} {len(conv):9d} {statistics.median(its):14.0f} {statistics.mean(its):9.1f} "
              f"{sum(its):9d} {wall:9.1f}")
    cold, warm = results["cold"][1], results["warm"][1]
    both = [k for k in cold if cold[k]["status"] == warm[k]["status"] == "converged"]
    diff = np.array([warm[k]["t_f"] - cold[k]["t_f"] for k in both])
    rel = diff / np.array([cold[k]["t_f"] for k in both])
    print(f"both converged: {len(both)}; warm t_f - cold t_f: {np.sum(rel < -1e-6)} shorter, "
          f"{np.sum(rel > 1e-6)} longer, {np.sum(np.abs(rel) <= 1e-6)} the same (1e-6 relative); "
          f"largest relative differences {rel.min():+.2e} / {rel.max():+.2e}")
    its_c = sum(cold[k]["iterations"] for k in both)
    its_w = sum(warm[k]["iterations"] for k in both)
    print(f"iterations on those: cold {its_c}, warm {its_w} (ratio {its_w / its_c:.2f})")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=40, help="MK2 moves (default 40)")
    ap.add_argument("-N", type=int, default=20, help="control intervals (default 20)")
    ap.add_argument("--map-grid", type=int, default=7, help="warm-start map grid (default 7)")
    ap.add_argument("--map-robot", choices=("two_link", "mk2"), default="two_link",
                    help="the warm-start map's robot (default two_link)")
    ap.add_argument("--map-N", type=int, default=10, help="the warm-start map's N (default 10)")
    ap.add_argument("--skip-map", action="store_true", help="leave out the warm-start map")
    ap.add_argument("--serial-only", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.serial_only:  # the child of serial_one_blas_thread
        robot = tocopt.Robot.from_urdf(robot_file("mk2"))
        wall, _ = serial(moves(robot, args.moves, args.N), robot)
        print(json.dumps({"wall": wall}))
        return 0
    print(f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
          f"tocopt {tocopt.__version__}, distributed {distributed.__version__}")
    robot = tocopt.Robot.from_urdf(robot_file("mk2"))
    tasks = moves(robot, args.moves, args.N)
    print(f"{len(tasks)} MK2 moves, N = {args.N}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        wall_serial, solutions = serial(tasks, robot)
        statuses = {}
        for s in solutions:
            key = "refused" if s is None else s.status.value
            statuses[key] = statuses.get(key, 0) + 1
        print(f"outcomes: {statuses}")
        runs = {"serial loop (this process, no files)": {"wall": wall_serial, "startup": 0.0},
                "serial loop, 1 BLAS thread (child)": {
                    "wall": serial_one_blas_thread(args.moves, args.N), "startup": 0.0}}
        for k in (1, 2):
            runs[f"embedded cluster, {k} worker{'s' if k > 1 else ''}"] = on_cluster(
                tasks, robot, k, tmp / f"c{k}")
        print(f"\n{'':40s} {'tasks/s':>8s} {'vs serial':>9s} {'wall [s]':>9s} {'cluster start [s]':>18s}")
        base = len(tasks) / wall_serial
        for name, r in runs.items():
            rate = len(tasks) / r["wall"]
            print(f"{name:40s} {rate:8.2f} {rate / base:9.2f} {r['wall']:9.1f} {r['startup']:18.1f}")
        # the cluster results are those of the serial loop
        rows = runs["embedded cluster, 2 workers"]["report"].rows
        pairs = [(r["t_f"], s.t_final) for r, s in zip(rows, solutions) if s is not None]
        same = sum(a == b for a, b in pairs)
        worst = max(abs(a - b) / b for a, b in pairs)
        # Workers run with one BLAS thread (Dask sets OMP_NUM_THREADS=1), this process
        # with several: sums in another order can steer a solve to another iterate.
        print(f"2-worker t_f bit-equal to the serial loop's: {same} of {len(pairs)}; largest "
              f"relative difference {worst:.1e}")
        noop = runs["embedded cluster, 2 workers"]["noop"]
        files = file_costs(robot, solutions, tasks, tmp / "files")
        per_task = wall_serial / len(tasks)
        print(f"\nDask, per no-op task (2 workers): {noop['per_task'] * 1e3:.2f} ms when 1000 are "
              f"submitted at once, {noop['round_trip'] * 1e3:.2f} ms round trip one at a time")
        print(f"files per task (client): result.json + row.json {files['write'] * 1e3:.2f} ms; "
              f"results.parquet rebuild {files['table'] * 1e3:.3f} ms per row")
        print(f"mean solve {per_task:.3f} s: Dask's cost is {noop['per_task'] / per_task:.2%} of a "
              f"task, the files {files['write'] / per_task:.2%}")
        if not args.skip_map:
            warm_start_map(args.map_robot, args.map_grid, args.map_N, tmp / "map")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
