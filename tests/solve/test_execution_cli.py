"""tocopt robustness and tocopt solve --torque-margin on the command line."""

import json

import numpy as np
import pytest

from tocopt.cli import main


@pytest.fixture(scope="module")
def result_file(mk2_result, tmp_path_factory):
    return mk2_result.save(tmp_path_factory.mktemp("rob") / "result.json")


def test_robustness_writes_its_report_and_plot_reproducibly(result_file, tmp_path, capsys):
    args = ["robustness", str(result_file), "--samples", "3", "--seed", "4", "--workers", "1"]
    assert main(args + ["--out", str(tmp_path / "a")]) == 0
    out = capsys.readouterr().out
    assert "open loop: final error median" in out and "feedback" in out
    assert main(args + ["--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "robustness.json").read_text())
    b = json.loads((tmp_path / "b" / "robustness.json").read_text())
    assert a == b
    assert a["samples"] == 3 and len(a["feedback"]["final_error"]) == 3
    assert a["open_loop"]["worst"] == max(a["open_loop"]["final_error"])
    png = (tmp_path / "a" / "robustness.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("extra, match", [
    (["--samples", "0"], "samples"), (["--mass-error", "1.5"], "mass_error"),
    (["--friction-error", "-1"], "friction_error"), (["--feedback-rate", "0"], "sample rate"),
])
def test_robustness_refuses_bad_arguments(result_file, tmp_path, capsys, extra, match):
    assert main(["robustness", str(result_file), "--workers", "1"] + extra) == 2
    err = capsys.readouterr().err
    assert err.startswith("tocopt: error: ") and match in err and err.count("\n") == 1


@pytest.mark.parametrize("margin", ["1", "-0.2", "1.5"])
def test_solve_refuses_a_bad_torque_margin(tmp_path, capsys, margin):
    assert main(["solve", "--example", "mk2", "--torque-margin", margin, "--no-replay",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "torque_margin must be in [0, 1)" in err
    assert not (tmp_path / "o" / "result.json").exists()


def test_the_robustness_figure_shows_both_controllers(mk2_result):
    from tocopt.execution.robustness import robustness
    from tocopt.viz.robustness import plot_robustness

    r = robustness(mk2_result, samples=2, workers=1)
    fig = plot_robustness(r)
    top = fig.axes[0]
    ys = [line.get_ydata() for line in top.lines if line.get_linestyle() == "None"]
    np.testing.assert_array_equal(ys[0], r.open_loop.final_error)
    np.testing.assert_array_equal(ys[1], r.feedback.final_error)
    assert len(fig.axes) == 3


def test_solve_with_a_torque_margin_plans_inside_and_costs_time(mk2_result, tmp_path, capsys):
    import tocopt

    assert main(["solve", "--example", "mk2", "--torque-margin", "0.1", "--no-replay",
                 "--with-gains", "--out", str(tmp_path)]) == 0
    assert "torque margin 10 %: planned within 90 %" in capsys.readouterr().out
    sol = tocopt.load(tmp_path / "result.json")
    # the gains saved with it are those of its motion, default weights
    from tocopt.execution.feedback import gains_for

    np.testing.assert_array_equal(sol.gains.K, gains_for(sol.problem, sol.controls, sol.dt).K)
    p = sol.problem
    assert p.torque_margin == 0.1
    np.testing.assert_allclose(p.u_upper, 0.9 * p.u_upper_physical, rtol=1e-15)
    assert np.all(np.abs(sol.controls) <= p.u_upper * (1 + 1e-12))
    assert np.any(np.isclose(np.abs(sol.controls), p.u_upper, rtol=1e-6))  # it uses them
    assert sol.t_final > mk2_result.t_final  # less torque, a slower motion


def _state(pid: int):
    """(parent pid, state letter) of a process from /proc, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[1]), fields[0]


def _running(pid: int) -> bool:
    st = _state(pid)
    return st is not None and st[1] != "Z"


def _children(pid: int) -> list[int]:
    import os

    return [int(e) for e in os.listdir("/proc") if e.isdigit()
            and (_state(int(e)) or (None,))[0] == pid and _running(int(e))]


@pytest.mark.skipif(not __import__("os").path.isdir("/proc"), reason="reads /proc (Linux)")
def test_the_worker_processes_end_with_their_parent(result_file):
    import os
    import signal
    import subprocess
    import sys
    import time

    code = ("import tocopt; s = tocopt.load(%r); "
            "tocopt.robustness(s, samples=400, workers=2)" % str(result_file))
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    try:
        deadline = time.monotonic() + 120
        while len(_children(proc.pid)) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = _children(proc.pid)
        assert len(workers) >= 2, "the workers did not start"
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # no chance to clean up: the workers must go alone
        proc.wait()
    deadline = time.monotonic() + 10
    while any(map(_running, workers)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(map(_running, workers))


def test_a_progress_line_only_on_a_terminal(monkeypatch):
    import io

    from tocopt.cli.robustness import progress_line

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress_line() is None
    term = Terminal()
    monkeypatch.setattr("sys.stderr", term)
    show = progress_line()
    show(1, 2)
    show(2, 2)
    assert term.getvalue() == "\rrobustness: 1/2 models\rrobustness: 2/2 models\n"


def test_robustness_refuses_an_output_folder_that_is_a_file(result_file, tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    assert main(["robustness", str(result_file), "--samples", "1", "--workers", "1",
                 "--out", str(tmp_path / "f")]) == 2
    assert "is an existing file" in capsys.readouterr().err
    assert (tmp_path / "f").read_text() == "x"
