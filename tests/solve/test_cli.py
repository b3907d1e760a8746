"""The ``tocopt`` command, run as a user runs it (subprocesses), plus in-process checks
of its argument errors."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest

import tocopt
from tocopt.cli import main
from fixtures import (  # noqa: F401 - fixture
    MK2_URDF, finish, mk2_result, progress_line, resimulated_error, run, start_command, temp_files,
    tocopt_command, wait_for_progress,
)

OUTPUTS = ["controls.png", "positions.png", "replay.html", "result.csv", "result.json", "velocities.png"]


def test_solve_example_mk2(tmp_path):
    out = tmp_path / "mk2"
    proc = run(tocopt_command() + ["solve", "--example", "mk2", "--out", str(out)])
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in out.iterdir()) == OUTPUTS
    sol = tocopt.load(out / "result.json")
    assert sol.status is tocopt.Status.CONVERGED
    assert "status: converged" in proc.stdout and "t_f = " in proc.stdout
    # independent check of what was written: re-simulate the saved controls
    pos, vel = resimulated_error(sol)
    assert pos < 1e-4 and vel < 1e-4
    assert np.allclose(sol.problem.xf[:5], np.radians([90, -90, 90, 0, 0]))
    # one progress line per iteration on stderr, stdout kept for the summary
    progress = [l for l in proc.stderr.splitlines() if progress_line(l)]
    assert len(progress) == sol.iterations
    assert all(("J = " in l and "t_f = " in l and "residual = " in l) for l in progress)
    assert not [l for l in proc.stdout.splitlines() if progress_line(l)]
    assert "meshcat" not in proc.stdout.lower()


def _one_error_line(stderr: str) -> str:
    lines = [l for l in stderr.splitlines() if l.strip()]
    assert len(lines) == 1, stderr
    assert lines[0].startswith("tocopt: error: ")
    return lines[0]


def test_bad_arguments_subprocess(tmp_path):
    proc = run(tocopt_command() + ["solve", str(MK2_URDF), "--q0", "0", "0", "--qf", "1", "1", "1", "1", "1",
                                   "--out", str(tmp_path / "x")])
    assert proc.returncode == 2
    line = _one_error_line(proc.stderr)
    assert "--q0 has 2 angles" in line and "5 joints" in line
    assert "Traceback" not in proc.stderr and not (tmp_path / "x").exists()


URDF = str(MK2_URDF)
Q5 = ["0", "0", "0", "0", "0"]


@pytest.mark.parametrize("argv, expected", [
    (["solve"], "give a ROBOT"),
    (["solve", "missing.urdf", "--q0", "0", "--qf", "1"], "URDF file not found"),
    (["solve", "ur7", "--q0", "0", "--qf", "1"], "no robot named 'ur7'"),
    (["solve", URDF, "--q0", *Q5, "--qf", "1", "1", "1", "x", "1"], "'x' is not a number"),
    (["solve", URDF, "--q0", *Q5, "--qf", *Q5, "--dt-bounds", "0.2", "0.1"], "0 < MIN <= MAX"),
    (["solve", URDF, "--q0", *Q5, "--qf", *Q5, "--dt-bounds", "0", "0.1"], "0 < MIN <= MAX"),
    (["solve", URDF, "--q0", *Q5, "--qf", *Q5, "--dt-bounds", "0.1"], "--dt-bounds"),
    (["solve", URDF, "--q0", *Q5, "--qf", "9", "0", "0", "0", "0"], "outside its URDF range"),
    (["solve", URDF, "--q0", *Q5], "--qf is required"),
    (["solve", URDF, "--q0", *Q5, "--qf", *Q5, "-N", "0"], "-N must be a positive"),
    (["solve", "--example", "nope"], "unknown example 'nope'"),
    (["solve", "--example", "mk2", "--q0", "1"], "leave out --q0"),
    (["solve", "-N", "abc", "--example", "mk2"], "'abc' is not a whole number"),
    (["solve", "--example", "mk2", "--preset", "fast"], "invalid choice"),
    (["replay", "missing.json"], "result file not found"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_arguments(argv, expected, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert expected in _one_error_line(captured.err)
    assert captured.out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_replay_of_a_foreign_file(tmp_path, capsys):
    (tmp_path / "r.json").write_text(json.dumps({"hello": "world"}))
    assert main(["replay", str(tmp_path / "r.json"), "--html", str(tmp_path / "p.html")]) == 2
    assert "not a tocopt result file" in _one_error_line(capsys.readouterr().err)
    assert not (tmp_path / "p.html").exists()


def test_interrupted_solve_saves_best_iterate(tmp_path):
    out = tmp_path / "long"
    # N = 60 with the paper's fixed-cost line search runs for minutes: long enough
    proc = start_command(["solve", "--example", "mk2", "-N", "60", "--preset", "paper"], out)
    try:
        wait_for_progress(proc)
        proc.send_signal(signal.SIGINT)
    finally:
        stdout, stderr = finish(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert sorted(p.name for p in out.iterdir()) == OUTPUTS
    assert temp_files(out) == []
    data = json.loads((out / "result.json").read_text())
    assert data["result"]["status"] == "interrupted"
    sol = tocopt.load(out / "result.json")
    assert sol.status is tocopt.Status.INTERRUPTED and sol.problem.N == 60
    assert sol.iterations >= 1
    assert sol.iterations == len(sol.history)
    assert "status: interrupted" in stdout


def test_replay_html(mk2_result, tmp_path):
    result = mk2_result.save(tmp_path / "result.json")
    page = tmp_path / "page.html"
    proc = run(tocopt_command() + ["replay", str(result), "--html", str(page)])
    assert proc.returncode == 0, proc.stderr
    assert page.read_text().lstrip().lower().startswith("<!doctype html>")
    assert temp_files(tmp_path) == []


def test_replay_live_until_ctrl_c(mk2_result, tmp_path):
    result = mk2_result.save(tmp_path / "result.json")
    proc = subprocess.Popen(tocopt_command() + ["replay", str(result)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("meshcat viewer: http://127.0.0.1:"), line + proc.stderr.read()
        url = line.split()[2]
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0
    time.sleep(0.2)
    with pytest.raises(OSError):
        urllib.request.urlopen(url, timeout=2)


def test_help_exits_cleanly():
    proc = run([sys.executable, "-m", "tocopt.cli", "solve", "--help"])
    assert proc.returncode == 0 and "--example" in proc.stdout and "--dt-bounds" in proc.stdout
