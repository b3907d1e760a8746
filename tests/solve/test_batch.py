"""Batch runs on an embedded Dask cluster of 2 worker processes: the task table, the
result files and the Parquet table, a worker killed mid-task, an interrupted run
resumed, bad tables refused before anything starts, and solve_many.

Every task is a two-link move with N = 10 (a few tenths of a second each). The values in
the tables are checked against the same problems solved here, in this process.
"""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import psutil
import pyarrow.parquet as pq
import pytest

import tocopt
from tocopt import batch
from tocopt.batch.cluster import EmbeddedWorker, HeartbeatAtClose
from tocopt.problem.paper_cases import example_robot
from tocopt.viz.maps import map_grid

ROBOT = example_robot("2dof")

CSV = """id,q0,qf,N,dt_max
a,0 0,1.2 0.4,10,0.2
b,0 0,0.6 -0.8,10,0.2
c,0 0,-0.9 0.3,10,0.2
d,0 0,4.0 0.0,10,0.2
e,0.2 0.1,0.2 1.0,10,0.2
f,0 0,-0.4 -0.6,10,0.2
"""


def _tasks(tmp_path: Path, text: str = CSV, name: str = "tasks.csv") -> list[batch.Task]:
    path = tmp_path / name
    path.write_text(text)
    return batch.read_tasks(path, ROBOT.nq)


def _serial(task: batch.Task) -> tocopt.Solution:
    return tocopt.solve(task.problem(ROBOT), task.settings())


def _table(out: Path) -> list[dict]:
    return pq.read_table(out / batch.TABLE_NAME).to_pylist()


def _worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as c:
        c.wait_for_workers(2, timeout=60)
        pids = set(_worker_pids(c).values())
        yield c
    # No worker process outlives the cluster.
    deadline = time.monotonic() + 20
    while any(psutil.pid_exists(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [p for p in pids if psutil.pid_exists(p)]


def test_six_tasks(client, tmp_path):
    tasks = _tasks(tmp_path)
    out = tmp_path / "run"
    bar = io.StringIO()  # not a terminal: the progress line stays quiet
    report = batch.run_batch(tasks, ROBOT, out, client=client, stream=bar)
    assert bar.getvalue() == ""
    rows = _table(out)
    assert [r["id"] for r in rows] == [t.id for t in tasks]
    assert report.ran == 6 and report.skipped == 0 and not report.interrupted
    workers = {r["worker"] for r in rows if r["worker"] != "local"}
    assert workers <= set(client.scheduler_info()["workers"])
    for task, row in zip(tasks, rows):
        if task.id == "d":  # qf[0] = 4 rad is outside the joint's range [-pi, pi]
            assert row["status"] == "failed"
            assert "outside its URDF range" in row["error"]
            assert row["t_f"] is None and row["result"] is None
            assert not (out / "tasks" / "d" / "result.json").exists()
            continue
        reference = _serial(task)  # the same problem solved in this process
        assert row["status"] == reference.status.value
        assert row["t_f"] == reference.t_final
        assert row["dt"] == reference.dt
        assert row["iterations"] == reference.iterations
        assert row["final_state_error"] == reference.final_state_error.max
        assert row["error"] is None and row["wall_time"] > 0
        assert row["qf"] == list(task.qf)
        saved = tocopt.load(out / row["result"])
        np.testing.assert_array_equal(saved.controls, reference.controls)
    # The log holds the same rows as the table.
    log, latest = batch.read_log(out)
    logged = log.select(list(batch.ROW_COLUMNS)).to_pylist()
    assert [logged[latest[r["id"]]] for r in rows] == rows and len(logged) == len(rows)
    assert batch.read_rows(out, tasks[::-1]) == rows[::-1]
    # Nothing half-written: no temporary file anywhere in the output.
    assert not [p for p in out.rglob("*.tmp")]


@pytest.mark.slow
def test_worker_killed_mid_task(client, tmp_path):
    text = "id,q0,qf,N\n" + "".join(
        f"k{i},0 0,{0.4 + 0.1 * i} {(-1) ** i * 0.5},10\n" for i in range(8))
    tasks = _tasks(tmp_path, text)
    out = tmp_path / "run"
    pids = _worker_pids(client)
    killed: dict = {}

    def kill_one_busy_worker() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            busy = {w: keys for w, keys in client.processing().items() if keys and w in pids}
            if busy:
                worker, keys = next(iter(busy.items()))
                killed.update(worker=worker, pid=pids[worker], keys=list(keys))
                os.kill(pids[worker], signal.SIGKILL)
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_one_busy_worker)
    killer.start()
    report = batch.run_batch(tasks, ROBOT, out, client=client, progress=False)
    killer.join()
    assert killed, "no worker was busy"
    rows = _table(out)
    assert sorted(r["id"] for r in rows) == sorted(t.id for t in tasks)
    assert len(rows) == len(tasks) and report.ran == len(tasks)
    assert all(r["status"] not in ("error", "failed") for r in rows), rows
    # The tasks the killed worker was running were rerun by another worker process.
    assert all(r["worker_pid"] != killed["pid"] for r in rows
               if any(f"tocopt-{r['id']}-" in str(k) for k in killed["keys"]))
    client.wait_for_workers(2, timeout=60)  # the nanny restarts it, for the next tests


def test_rerun_skips_finished_tasks(client, tmp_path):
    tasks = _tasks(tmp_path)
    out = tmp_path / "run"
    first = batch.run_batch(tasks[:3], ROBOT, out, client=client, progress=False).rows
    parts = {p.name: p.stat().st_mtime_ns for p in (out / "parts").iterdir()}
    report = batch.run_batch(tasks, ROBOT, out, client=client, progress=False)
    assert report.skipped == 3 and report.ran == 3
    rows = _table(out)
    assert [r["id"] for r in rows] == [t.id for t in tasks]  # one row each, table order
    assert rows[:3] == first  # the finished rows, untouched
    # the earlier parts are as they were: the log is only appended to
    assert {n: (out / "parts" / n).stat().st_mtime_ns for n in parts} == parts
    assert len(list((out / "parts").iterdir())) > len(parts)
    # The same id with another move is refused rather than mixed in.
    changed = [replace(tasks[0], qf=(0.1, 0.1))] + tasks[1:]
    with pytest.raises(tocopt.InputError, match="differ from the table's task of the same id.*'a'"):
        batch.run_batch(changed, ROBOT, out, client=client, progress=False)


def _logged(out: Path) -> int:
    """Rows in the parts log so far."""
    return sum(pq.read_metadata(p).num_rows for p in out.glob("parts/part-*.parquet"))


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_embedded_workers_drop_only_the_heartbeat_record_of_a_closing_scheduler():
    # at Ctrl-C the client closes its cluster, and a worker's heartbeat racing that close
    # logged a traceback onto the command's stderr (seen in a CI run of the test below)
    import inspect
    import logging

    import distributed.worker

    # the record is the one this distributed logs, so the filter cannot go stale unseen
    assert HeartbeatAtClose.MESSAGE in inspect.getsource(distributed.worker.Worker.heartbeat)
    log = logging.getLogger("distributed.worker")
    filters, handler = list(log.filters), signal.getsignal(signal.SIGINT)
    try:
        EmbeddedWorker().setup(None)
        EmbeddedWorker().setup(None)  # a worker the nanny restarts: still one
        assert sum(isinstance(f, HeartbeatAtClose) for f in log.filters) == 1
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN

        def record(msg):
            return logging.LogRecord("distributed.worker", logging.ERROR, __file__, 1, msg,
                                     None, None)

        assert not log.filter(record("Failed to communicate with scheduler during heartbeat."))
        assert log.filter(record("Unexpected exception during heartbeat. Closing worker."))
        assert log.filter(record("Compute Failed"))
    finally:
        log.filters[:] = filters
        signal.signal(signal.SIGINT, handler)


@pytest.mark.slow
def test_interrupted_run_resumes_without_duplicates(tmp_path):
    # Enough moves that the interrupt, sent once three are logged, finds some unfinished
    # on a free machine too (two workers finish a two-link move in about 0.1 s)
    total = 40
    text = "id,q0,qf,N\n" + "".join(
        f"t{i:02d},0 0,{-1.2 + 2.2 * i / (total - 1):.4f} {0.6 - 1.1 * i / (total - 1):.4f},10\n"
        for i in range(total))
    table = tmp_path / "moves.csv"
    table.write_text(text)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tocopt.cli", "batch", str(table), "--robot", "two_link",
           "--out", str(out), "--workers", "2"]
    # Its own process group, so that SIGINT goes to the command and its worker processes
    # together, as Ctrl-C in a terminal does. SIGINT at its default disposition, as in a
    # terminal's foreground job: a test run started as a background job of a
    # non-interactive shell (`cmd &`) has SIGINT ignored, the command inherits that, and
    # rightly respects it (Python then installs no KeyboardInterrupt handler).
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_default_sigint)
    try:
        deadline = time.monotonic() + 120
        while _logged(out) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)
            assert proc.poll() is None, proc.communicate()
        children = psutil.Process(proc.pid).children(recursive=True)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr[-2000:]
    assert "run the same command again to resume" in stderr
    assert "Traceback" not in stderr, stderr[-3000:]
    # Every worker process went with it.
    gone, alive = psutil.wait_procs(children, timeout=30)
    assert not alive
    first = _table(out)
    done = set(batch.read_log(out)[1])
    assert 3 <= len(first) < total and {r["id"] for r in first} == done
    for r in first:  # every finished task's result is complete on disk
        tocopt.load(out / r["result"])
    rerun = subprocess.run(cmd + ["--no-progress"], cwd=tmp_path, capture_output=True, text=True,
                           timeout=300)
    assert rerun.returncode in (0, 1), rerun.stderr[-2000:]
    assert f"{len(first)} skipped as done before" in rerun.stdout
    rows = _table(out)
    ids = [r["id"] for r in rows]
    assert ids == [f"t{i:02d}" for i in range(total)]  # all, once each, in table order
    assert {r["id"]: r["t_f"] for r in rows if r["id"] in done} == {r["id"]: r["t_f"] for r in first}


def test_existing_scheduler(client, tmp_path):
    """--scheduler ADDR: the runner connects its own client to a running scheduler."""
    tasks = _tasks(tmp_path)[:2]
    out = tmp_path / "run"
    report = batch.run_batch(tasks, ROBOT, out, scheduler=client.scheduler.address,
                             progress=False)
    assert [r["id"] for r in report.rows] == ["a", "b"]
    assert {r["worker"] for r in report.rows} <= set(client.scheduler_info()["workers"])
    assert [r["t_f"] for r in report.rows] == [_serial(t).t_final for t in tasks]


def test_embedded_cluster_listens_on_loopback_only():
    with batch.embedded_cluster(2) as c:
        c.wait_for_workers(2, timeout=60)
        workers = [psutil.Process(p) for p in c.run(os.getpid).values()]
        # This process holds the scheduler (and any other cluster of the tests: loopback too).
        listening = [conn.laddr for proc in [psutil.Process(), *workers]
                     for conn in proc.net_connections(kind="inet")
                     if conn.status == psutil.CONN_LISTEN]
    assert listening and all(addr.ip == "127.0.0.1" for addr in listening), listening
    gone, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive


def test_bad_rows_reported_before_anything_starts(tmp_path):
    bad_csv = (
        "id,q0,qf,N,dt_min\n"
        "a,0 0,1 0,10,0.005\n"
        "b,0 0,1,10,0.005\n"          # row 2: one angle for two joints
        "c,0 0,x 0,10,0.005\n"        # row 3: not a number
        "a,0 0,1 1,10,0.005\n"        # row 4: duplicate id
        "e,0 0,1 1,0,0.005\n"         # row 5: N = 0
        "f,0 0,1 1,10,-1\n"           # row 6: dt_min < 0
        "g/x,0 0,1 1,10,0.005\n"      # row 7: not a folder name
    )
    with pytest.raises(tocopt.InputError) as info:
        _tasks(tmp_path, bad_csv)
    message = str(info.value)
    assert "6 bad rows, nothing was started" in message
    for row, line, what in [(2, 3, "qf has 1 numbers"), (3, 4, "qf must be 2 numbers"),
                            (4, 5, "id 'a' already used by row 1"), (5, 6, "N must be"),
                            (6, 7, "dt bounds must satisfy 0 < dt_min <= dt_max"), (7, 8, "id 'g/x'")]:
        assert f"row {row} (line {line}): {what}" in message, message
    jsonl = ('{"id": "a", "q0": [0, 0], "qf": [1, 0]}\n'
             '{"id": "b", "q0": [0, 0], "qf": [1, 0], "preset": "fast"}\n'
             '\n'
             '{"id": "c", "q0": [0, 0], "qf": [1, 0], "speed": 2}\n'
             '{"id": "d", "q0": [0, 0], \n'
             '{"id": "e", "q0": [0, 0], "qf": [1, 0], "settings": {"max_iterations": 50}}\n')
    with pytest.raises(tocopt.InputError) as info:
        _tasks(tmp_path, jsonl, "tasks.jsonl")
    message = str(info.value)
    assert "3 bad rows" in message
    assert "row 2 (line 2): preset must be default or paper" in message
    assert "row 3 (line 4): unknown column 'speed'" in message
    assert "row 4 (line 5): not JSON" in message
    # On the command line: exit code 2, one line, no output folder created.
    (tmp_path / "bad.csv").write_text(bad_csv)
    proc = subprocess.run([sys.executable, "-m", "tocopt.cli", "batch", "bad.csv", "--robot",
                           "two_link", "--out", "run"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("tocopt: error: ") and "row 2 (line 3)" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_jsonl_task_fields(tmp_path):
    text = json.dumps({"id": "x", "q0": [0, 0], "qf": [90, 0], "dt_bounds": [0.01, 0.2],
                       "u_max": [4, 1.5], "settings": {"preset": "paper", "max_iterations": 7},
                       "N": 12}) + "\n"
    (tmp_path / "t.jsonl").write_text(text)
    [task] = batch.read_tasks(tmp_path / "t.jsonl", 2, degrees=True)
    assert task.qf == (np.pi / 2, 0.0) and task.N == 12 and task.dt_bounds == (0.01, 0.2)
    assert task.control_bounds == ((-4.0, -1.5), (4.0, 1.5))
    assert task.settings() == tocopt.SolverSettings.paper(max_iterations=7)
    problem = task.problem(ROBOT)
    np.testing.assert_array_equal(problem.u_upper, [4.0, 1.5])
    # write_tasks gives a table that reads back to the same tasks
    batch.write_tasks([task], tmp_path / "again.jsonl")
    assert batch.read_tasks(tmp_path / "again.jsonl", 2) == [task]


def test_solve_many(client):
    moves = [(1.0, 0.3), (-0.5, 0.9), (0.7, -0.7)]
    problems = [tocopt.TimeOptimalProblem(ROBOT, np.zeros(2), qf, N=10) for qf in moves]
    solutions = tocopt.solve_many(problems, client=client)
    for problem, solution in zip(problems, solutions):
        assert solution.problem is problem  # input order, the caller's objects
        reference = tocopt.solve(problem)
        assert np.array_equal(solution.controls, reference.controls)
        assert solution.dt == reference.dt and solution.status is reference.status
    with pytest.raises(tocopt.InputError, match="cannot be pickled"):
        tocopt.solve_many(problems, tocopt.SolverSettings(callback=lambda r: None), client=client)
    with pytest.raises(tocopt.InputError, match=r"problems\[1\] is a str"):
        tocopt.solve_many([problems[0], "move"], client=client)


def test_warm_start_from_nearest_finished(tmp_path):
    """In-process (workers=0): every task after the first starts from the converged task
    nearest to it, and the table says which."""
    text = "id,q0,qf,N\n" + "".join(f"w{i},0 0,{0.8 + 0.05 * i} 0.2,10\n" for i in range(3))
    tasks = _tasks(tmp_path, text)
    report = batch.run_batch(tasks, ROBOT, tmp_path / "run", workers=0, warm_start=True,
                             progress=False)
    rows = report.rows
    assert rows[0]["warm_start_from"] is None
    assert [r["warm_start_from"] for r in rows[1:]] == ["w0", "w1"]
    assert all(r["worker"] == "local" for r in rows)
    # Started elsewhere, the solve still ends at the same optimum as a cold start.
    for task, row in zip(tasks, rows):
        assert row["status"] == "converged"
        assert abs(row["t_f"] - _serial(task).t_final) < 1e-6


def test_resample_guess():
    U = np.arange(8.0).reshape(4, 2)
    same, dt = batch.resample_guess(U, 0.1, 4)
    np.testing.assert_array_equal(same, U) and dt == 0.1
    fine, dt = batch.resample_guess(U, 0.1, 8)  # each interval split in two
    np.testing.assert_array_equal(fine, np.repeat(U, 2, axis=0))
    assert dt == pytest.approx(0.05)
    coarse, dt = batch.resample_guess(U, 0.1, 2)  # midpoints 0.25, 0.75 -> intervals 1, 3
    np.testing.assert_array_equal(coarse, U[[1, 3]])
    assert dt * 2 == pytest.approx(0.4)


def test_map_command(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "tocopt.cli", "map", "two_link", "--joints", "1", "2", "--grid",
         "3", "-N", "10", "--span", "0.8", "--out", "m", "--workers", "0", "--no-progress"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode in (0, 1), proc.stderr[-2000:]
    out = tmp_path / "m"
    assert (out / "map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = _table(out)
    assert len(rows) == 9 and len({r["id"] for r in rows}) == 9
    goals = sorted((round(r["qf"][0], 12), round(r["qf"][1], 12)) for r in rows)
    assert goals == sorted((round(a, 12), round(b, 12)) for a in (-0.8, 0, 0.8) for b in (-0.8, 0, 0.8))
    corner = next(r for r in rows if r["qf"] == [0.8, 0.8])
    reference = tocopt.solve(tocopt.TimeOptimalProblem(ROBOT, [0, 0], [0.8, 0.8], N=10))
    assert corner["t_f"] == reference.t_final
    _, _, T = map_grid(rows, (0, 1))
    assert T.shape == (3, 3)
    # A planar arm without gravity, from rest at (0, 0): the mirror image of a motion is a
    # motion, so t_f(q1, q2) = t_f(-q1, -q2), which the map must show.
    mirrored = np.rot90(T, 2)
    both = ~np.isnan(T) & ~np.isnan(mirrored)
    assert both.sum() >= 4
    np.testing.assert_allclose(T[both], mirrored[both], rtol=1e-8)
    if reference.converged:
        assert T[2, 2] == reference.t_final
    else:
        assert np.isnan(T[2, 2])


def test_a_task_that_fails_on_its_worker_is_a_row_with_the_error(tmp_path):
    """A task whose worker call raises (what a KilledWorker or lost data look like to
    the runner) is recorded as an ``error`` row naming the exception; the others solve."""
    from distributed import Client

    def solve_task(robot_key, robot_blob, task, guess, guess_from):
        if task.id == "bad":
            raise RuntimeError("worker lost")
        return batch.solve_task(robot_key, robot_blob, task, guess, guess_from)

    tasks = _tasks(tmp_path, "id,q0,qf,N\nok1,0 0,0.5 -0.3,8\nbad,0 0,0.6 -0.2,8\nok2,0 0,0.4 0.3,8\n")
    out = tmp_path / "run"
    with Client(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as c:
        report = batch.run_batch(tasks, ROBOT, out, client=c, progress=False,
                                 task_function=solve_task)
    rows = {r["id"]: r for r in _table(out)}
    assert rows["bad"]["status"] == "error" and rows["bad"]["error"] == "RuntimeError: worker lost"
    for i in ("ok1", "ok2"):
        assert rows[i]["status"] == "converged"
        direct = tocopt.solve(next(t for t in tasks if t.id == i).problem(ROBOT))
        assert rows[i]["t_f"] == pytest.approx(direct.t_final, rel=1e-9)
    assert report.ran == 3
