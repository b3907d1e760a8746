"""Batch runs from plain scripts and from the command line under hostile conditions: a
script without the ``__main__`` guard (refused before any worker starts) and with it
(solved); SIGTERM, SIGHUP and Ctrl-C of ``tocopt batch`` (the table written, 143 / 129 /
130, an interrupted task solved again on resume); a scheduler that is not an address;
more workers than the machine runs."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pyarrow.parquet as pq
import pytest

import tocopt
from tocopt import batch
from tocopt.problem.paper_cases import example_robot

pytestmark = pytest.mark.slow

ROBOT = example_robot("2dof")

BODY = """
import numpy as np
import tocopt
from tocopt.problem.paper_cases import example_robot

robot = example_robot("2dof")
problems = [tocopt.TimeOptimalProblem(robot, np.zeros(2), qf, N=8) for qf in ([0.6, 0.2], [-0.4, 0.5])]
"""


def _script(tmp_path: Path, text: str) -> subprocess.CompletedProcess:
    path = tmp_path / "script.py"
    path.write_text(textwrap.dedent(text))
    return subprocess.run([sys.executable, str(path)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)


def test_an_unguarded_script_is_refused_before_any_worker_starts(tmp_path):
    proc = _script(tmp_path, BODY + "solutions = tocopt.solve_many(problems, workers=2)\n")
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("tocopt.errors.InputError: solve_many is called at the top level of")
    assert "line 8" in last and 'if __name__ == "__main__":' in last
    assert "import the script again" in last
    assert "Nanny" not in proc.stderr and "distributed" not in proc.stderr
    # a main() called at the top level is no better: the workers would call it again
    proc = _script(tmp_path, BODY + "def main():\n    tocopt.batch.run_batch([], robot, 'o')\n"
                   "main()\n")
    assert "run_batch is called at the top level" in proc.stderr and "line 10" in proc.stderr


def test_a_guarded_script_solves(tmp_path):
    proc = _script(tmp_path, BODY + textwrap.dedent("""
        def main():
            for s in tocopt.solve_many(problems, workers=2):
                print(repr(s.t_final), s.status.value)

        if __name__ == "__main__":
            main()
        """))
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.split("\n")[:2]
    for line, qf in zip(lines, ([0.6, 0.2], [-0.4, 0.5])):
        reference = tocopt.solve(tocopt.TimeOptimalProblem(ROBOT, [0, 0], qf, N=8))
        assert line == f"{reference.t_final!r} {reference.status.value}"


def _moves(tmp_path: Path, count: int) -> Path:
    table = tmp_path / "moves.csv"
    table.write_text("id,q0,qf,N\n" + "".join(
        f"t{i:02d},0 0,{-1.2 + 2.4 * i / count} {0.6 - 1.2 * i / count},10\n" for i in range(count)))
    return table


def _start(tmp_path, table, out, *extra):
    return subprocess.Popen(
        [sys.executable, "-m", "tocopt.cli", "batch", str(table), "--robot", "two_link",
         "--out", str(out), "--no-progress", *extra], cwd=tmp_path, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _logged(out: Path) -> int:
    return sum(pq.read_metadata(p).num_rows for p in out.glob("parts/part-*.parquet"))


def _stop_after_two_rows(proc, out: Path, send) -> tuple[str, str, list]:
    """Wait until two rows are in the log, call ``send()``, and collect the output and
    the process's children at that moment."""
    try:
        deadline = time.monotonic() + 180
        while _logged(out) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.05)
        children = psutil.Process(proc.pid).children(recursive=True)
        send()
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    return stdout, stderr, children


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_write_the_table(tmp_path, sig, code):
    table = _moves(tmp_path, 40)
    out = tmp_path / "run"
    proc = _start(tmp_path, table, out, "--workers", "2")
    # the command alone, as `kill` or a job scheduler does
    stdout, stderr, children = _stop_after_two_rows(proc, out, lambda: proc.send_signal(sig))
    assert proc.returncode == code, stderr[-3000:]
    assert "run the same command again to resume" in stderr
    assert "Traceback" not in stderr and "resource_tracker" not in stderr, stderr[-3000:]
    rows = pq.read_table(out / batch.TABLE_NAME).to_pylist()
    assert len(rows) >= 2 and {r["id"] for r in rows} == set(batch.read_log(out)[1])
    gone, alive = psutil.wait_procs(children, timeout=30)
    assert not alive


def test_ctrl_c_in_process_stops_and_the_interrupted_task_is_solved_again(tmp_path):
    table = _moves(tmp_path, 40)
    out = tmp_path / "run"
    proc = _start(tmp_path, table, out, "--workers", "0")
    stdout, stderr, _ = _stop_after_two_rows(proc, out, lambda: os.killpg(proc.pid, signal.SIGINT))
    assert proc.returncode == 130, stderr[-3000:]
    rows = pq.read_table(out / batch.TABLE_NAME).to_pylist()
    assert 2 <= len(rows) < 40  # it stopped: the other tasks did not run
    interrupted = [r["id"] for r in rows if r["status"] == "interrupted"]
    assert len(interrupted) <= 1
    rerun = subprocess.run([sys.executable, "-m", "tocopt.cli", "batch", str(table), "--robot",
                            "two_link", "--out", str(out), "--workers", "0", "--no-progress"],
                           cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert rerun.returncode in (0, 1), rerun.stderr[-2000:]
    finished = len(rows) - len(interrupted)
    assert f"{finished} skipped as done before" in rerun.stdout
    final = {r["id"]: r for r in pq.read_table(out / batch.TABLE_NAME).to_pylist()}
    assert len(final) == 40 and "interrupted" not in {r["status"] for r in final.values()}
    for task_id in interrupted:  # solved again, to the answer of a solve here
        task = next(t for t in batch.read_tasks(table, 2) if t.id == task_id)
        assert final[task_id]["t_f"] == tocopt.solve(task.problem(ROBOT)).t_final


@pytest.mark.parametrize("args, words", [
    (["--scheduler", "not a url"], "'not a url' is not a Dask scheduler address"),
    (["--workers", "1000"], "1000 workers is more than this machine runs well: at most"),
])
def test_bad_scheduler_and_too_many_workers(tmp_path, args, words):
    table = _moves(tmp_path, 2)
    proc = subprocess.run([sys.executable, "-m", "tocopt.cli", "batch", str(table), "--robot",
                           "two_link", "--out", "run", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.startswith("tocopt: error: ") and len(proc.stderr.splitlines()) == 1
    assert words in proc.stderr
    assert not (tmp_path / "run").exists()


def test_a_map_grid_beyond_the_cap_is_refused_at_once(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "tocopt.cli", "map", "two_link", "--joints",
                           "1", "2", "--grid", "100000", "--out", "m"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1
    assert "10,000,000,000 tasks; at most 100,000" in proc.stderr
    assert not (tmp_path / "m").exists()
