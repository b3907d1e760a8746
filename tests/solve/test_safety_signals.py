"""Signals lose nothing: SIGTERM and SIGHUP are handled like Ctrl-C (best iterate saved,
status interrupted), result.json is written first and completely even under a second
signal, and no temporary file is left behind. Real signals to a `tocopt solve` process."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

import tocopt
from fixtures import finish, start_command, temp_files, wait_for_progress

# N = 60 with the paper's fixed-cost line search runs for minutes: long enough to be
# interrupted at any point
LONG = ["solve", "--example", "mk2", "-N", "60", "--preset", "paper"]


def _complete_result(out: Path):
    data = json.loads((out / "result.json").read_text())  # complete JSON
    sol = tocopt.load(out / "result.json")  # and a result whose states match its controls
    return data, sol


@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_save_the_best_iterate(tmp_path, sig, code):
    out = tmp_path / "run"
    proc = start_command(LONG, out)
    try:
        wait_for_progress(proc)
        proc.send_signal(sig)
    finally:
        stdout, stderr = finish(proc)
    assert proc.returncode == code, stderr
    assert "Traceback" not in stderr
    data, sol = _complete_result(out)
    assert data["result"]["status"] == "interrupted"
    assert sol.status is tocopt.Status.INTERRUPTED and sol.iterations >= 1
    assert {"result.json", "result.csv", "controls.png", "replay.html"} <= {p.name for p in out.iterdir()}
    assert temp_files(out) == []


@pytest.mark.parametrize("gap", [0.1, 0.25, 0.4])
def test_two_ctrl_c_still_leave_a_complete_result(tmp_path, gap):
    out = tmp_path / "run"
    proc = start_command(LONG, out)
    try:
        wait_for_progress(proc)
        proc.send_signal(signal.SIGINT)
        time.sleep(gap)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    finally:
        stdout, stderr = finish(proc)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    data, sol = _complete_result(out)
    assert sol.status is tocopt.Status.INTERRUPTED
    assert temp_files(out) == []
    # what the message calls complete is on disk, complete
    listed = [l for l in stderr.splitlines() if "written completely:" in l]
    for line in listed:
        for name in line.split("written completely:")[1].split(","):
            assert (out / name.strip()).is_file()


@pytest.mark.parametrize("delay", [0.0, 0.15, 0.4])
def test_sigterm_while_the_files_are_written_leaves_no_temporary_file(tmp_path, delay):
    out = tmp_path / "run"
    proc = start_command(["solve", "--example", "2dof"], out)
    try:
        deadline = time.monotonic() + 120
        while not (out / "result.json").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    finally:
        stdout, stderr = finish(proc)
    assert proc.returncode in (0, 143), stderr
    assert "Traceback" not in stderr
    data, sol = _complete_result(out)
    assert sol.status is tocopt.Status.CONVERGED
    assert temp_files(out) == []
    for png in out.glob("*.png"):  # every image that is there is whole
        assert png.read_bytes()[-8:] == b"IEND\xaeB`\x82"


def test_result_json_is_written_before_the_plotting_stack_is_imported(tmp_path):
    import sys
    import textwrap

    script = textwrap.dedent(f"""
        import json, sys
        import tocopt.io.writing as io
        import tocopt.cli as cli
        original = io.save
        seen = []
        def save(solution, path):
            seen.append(["matplotlib" in sys.modules, "meshcat" in sys.modules, str(path)])
            return original(solution, path)
        io.save = save
        code = cli.main(["solve", "--example", "2dof", "-N", "5", "--max-iterations", "1",
                         "--out", {str(tmp_path / 'out')!r}])
        print(json.dumps([code, seen, "matplotlib" in sys.modules]))
    """)
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    code, seen, plotted = json.loads(proc.stdout.strip().splitlines()[-1])
    assert code == 1 and plotted  # the plots were drawn, after
    assert seen == [[False, False, str(tmp_path / "out" / "result.json")]]


def test_a_signal_during_a_plot_lets_that_file_finish_and_stops_before_the_next(tmp_path):
    # The signal is sent from inside the first savefig, before matplotlib draws: raised
    # there, the KeyboardInterrupt could land inside a pybind11 argument conversion and
    # come out as a TypeError (exit 1). Held, the file is finished and the writing stops
    # before the next one.
    import sys
    import textwrap

    out = tmp_path / "out"
    script = textwrap.dedent(f"""
        import json, os, signal
        from matplotlib.figure import Figure
        import tocopt.cli as cli
        original = Figure.savefig
        def savefig(self, *args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)
            sum(range(10000))  # Python code after the signal: where it would be raised
            return original(self, *args, **kwargs)
        Figure.savefig = savefig
        code = cli.main(["solve", "--example", "2dof", "-N", "5", "--out", {str(out)!r}])
        print(json.dumps(code))
    """)
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == 143, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (out / "controls.png").read_bytes()[-8:] == b"IEND\xaeB`\x82"
    assert not (out / "positions.png").exists() and not (out / "replay.html").exists()
    listed = [l for l in proc.stderr.splitlines() if "written completely:" in l]
    assert listed and listed[0].split("written completely:")[1].split(", ") == [
        " result.json", "result.csv", "controls.png"]
    assert temp_files(out) == []
