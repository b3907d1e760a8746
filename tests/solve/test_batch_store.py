"""The output folder of a batch as a log of Parquet parts: a client killed with SIGKILL
mid-run and resumed (no duplicate, no finished task lost, the table equal to a clean
run's), a part of the log edited on disk solved again, --keep-results, and a folder of the older
format refused. Tasks here do no solving (a function of the task's goal), so that the
runner itself is what is tested."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import tocopt
from tocopt import batch
from tocopt.problem.paper_cases import example_robot

pytestmark = pytest.mark.slow

ROBOT = example_robot("2dof")

# A run in a child process: COUNT tasks, each a few milliseconds of "work" whose result
# is a function of its goal, in this process (workers=0) so that SIGKILL of the one
# process is SIGKILL of the client.
SCRIPT = textwrap.dedent('''
    import os, sys, time
    from tocopt import batch
    from tocopt.problem.paper_cases import example_robot

    def fake_task(robot_key, robot_blob, task, guess, guess_from):
        time.sleep(0.004)
        row = batch.store.blank_row(task)
        row.update(status="converged", t_f=1.0 + task.qf[0] ** 2 + task.qf[1] ** 2,
                   dt=0.01, iterations=int(10 * abs(task.qf[0])), wall_time=0.004,
                   worker="local", worker_pid=os.getpid())
        return {"row": row, "solution": None}

    def tasks(count):
        return [batch.Task(f"t{i:05d}", (0.0, 0.0), (i / count, -i / count), 6, row=i + 1)
                for i in range(count)]

    if __name__ == "__main__":
        out, count = sys.argv[1], int(sys.argv[2])
        report = batch.run_batch(tasks(count), example_robot("2dof"), out, workers=0,
                                 progress=False, task_function=fake_task)
        print(report.ran, report.skipped)
''')


def _run(script: Path, out: Path, count: int) -> tuple[int, int]:
    proc = subprocess.run([sys.executable, str(script), str(out), str(count)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    ran, skipped = map(int, proc.stdout.split())
    return ran, skipped


def _logged(out: Path) -> int:
    return sum(pq.read_metadata(p).num_rows for p in out.glob("parts/part-*.parquet"))


def _comparable(rows):
    return [{k: v for k, v in r.items() if k not in ("wall_time", "worker_pid")} for r in rows]


def test_sigkill_of_the_client_then_resume(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    count = 1500
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, str(script), str(out), str(count)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while _logged(out) < 300 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        time.sleep(0.5)  # kill between two flushes
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    logged = _logged(out)
    assert 300 <= logged < count
    assert not list(out.rglob("*.tmp"))  # no part half-written
    ran, skipped = _run(script, out, count)
    assert skipped == logged and ran == count - logged  # nothing finished is redone
    clean = tmp_path / "clean"
    assert _run(script, clean, count) == (count, 0)
    resumed, reference = pq.read_table(out / batch.TABLE_NAME), pq.read_table(clean / batch.TABLE_NAME)
    ids = resumed.column("id").to_pylist()
    assert ids == [f"t{i:05d}" for i in range(count)]  # every task once, in table order
    assert _comparable(resumed.to_pylist()) == _comparable(reference.to_pylist())
    # the log itself holds each task once: the rerun appended only what was missing
    log_ids = pa.concat_tables([pq.read_table(p) for p in sorted(out.glob("parts/*.parquet"))]
                               ).column("id").to_pylist()
    assert sorted(log_ids) == ids


def test_a_part_edited_in_the_log_is_solved_again(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    out = tmp_path / "run"
    assert _run(script, out, 20) == (20, 0)
    part = sorted(out.glob("parts/*.parquet"))[0]
    table = pq.read_table(part).to_pylist()
    honest = next(r for r in table if r["id"] == "t00007")["t_f"]
    for r in table:
        if r["id"] == "t00007":
            r["t_f"] = 0.001  # a shorter motion than was found
    pq.write_table(pa.Table.from_pylist(table, schema=pq.read_schema(part)), part)
    proc = subprocess.run([sys.executable, "-W", "always", str(script), str(out), "20"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "do not match their checksum" in proc.stderr and part.name in proc.stderr
    # the tasks of the edited part are solved again, the others are kept
    assert proc.stdout.split() == [str(len(table)), str(20 - len(table))]
    row = next(r for r in pq.read_table(out / batch.TABLE_NAME).to_pylist() if r["id"] == "t00007")
    assert row["t_f"] == honest == 1.0 + (7 / 20) ** 2 + (-7 / 20) ** 2


def _moves(n: int) -> list[batch.Task]:
    # goal 1 converges; goal (3.0, 0) is outside the joint range of the first joint
    # (refused: failed); max_iterations 2 stops the others early (not converged)
    tasks = []
    for i in range(n):
        qf = (0.4 + 0.05 * i, -0.3)
        tasks.append(batch.Task(f"m{i}", (0.0, 0.0), qf, 8, max_iterations=2 if i % 2 else None,
                                row=i + 1))
    return tasks


def test_keep_results_failed_interrupted_and_resumed(tmp_path):
    """--keep-results failed: result files only for tasks that did not converge; a run
    stopped part-way (Ctrl-C) and resumed keeps that rule and solves each task once."""
    tasks = _moves(6)
    out = tmp_path / "run"
    calls = []

    def stop_after_three(robot_key, robot_blob, task, guess, guess_from):
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C between two tasks
        calls.append(task.id)
        return batch.solve_task(robot_key, robot_blob, task, guess, guess_from)

    first = batch.run_batch(tasks, ROBOT, out, workers=0, progress=False, keep_results="failed",
                            task_function=stop_after_three)
    assert first.interrupted and [r["id"] for r in first.rows] == ["m0", "m1", "m2"]
    second = batch.run_batch(tasks, ROBOT, out, workers=0, progress=False, keep_results="failed")
    assert second.skipped == 3 and second.ran == 3 and not second.interrupted
    rows = pq.read_table(out / batch.TABLE_NAME).to_pylist()
    assert [r["id"] for r in rows] == [t.id for t in tasks]
    for task, row in zip(tasks, rows):
        reference = tocopt.solve(task.problem(ROBOT), task.settings())
        assert row["status"] == reference.status.value and row["t_f"] == reference.t_final
        kept = out / "tasks" / task.id / "result.json"
        if reference.converged:
            assert row["result"] is None and not kept.exists()
        else:
            assert row["result"] == f"tasks/{task.id}/result.json"
            assert tocopt.load(kept).t_final == reference.t_final
    assert any(r["status"] == "converged" for r in rows) and any(r["result"] for r in rows)


def test_default_keep_and_no_history(tmp_path):
    assert batch.store.default_keep(999) == "all" and batch.store.default_keep(1000) == "failed"
    [task] = _moves(1)
    report = batch.run_batch([task], ROBOT, tmp_path / "run", workers=0, progress=False,
                             history=False)
    saved = tocopt.load(tmp_path / "run" / report.rows[0]["result"])
    assert saved.history == () and saved.t_final == report.rows[0]["t_f"]
    with pytest.raises(tocopt.InputError, match="keep_results must be one of all, failed, none"):
        batch.run_batch([task], ROBOT, tmp_path / "x", workers=0, keep_results="some")


def test_a_folder_of_the_older_format_is_refused(tmp_path):
    out = tmp_path / "old"
    (out / "tasks" / "a").mkdir(parents=True)
    (out / "tasks" / "a" / "row.json").write_text(json.dumps({"row": {"id": "a"}, "task": {}}))
    (tmp_path / "t.csv").write_text("q0,qf\n0 0,1 0\n")
    proc = subprocess.run([sys.executable, "-m", "tocopt.cli", "batch", "t.csv", "--robot",
                           "two_link", "--out", str(out), "--workers", "0"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    [error] = [line for line in proc.stderr.splitlines() if "error" in line]
    assert error.startswith("tocopt: error: ") and "Traceback" not in proc.stderr
    assert "written by an older tocopt" in error and "another --out" in error
    assert sorted(p.name for p in out.rglob("*")) == ["a", "row.json", "tasks"]  # untouched
