"""Command-line numbers and the command's first seconds: a QP beyond the machine's
memory refused before it is allocated, counts of starts capped and read as ASCII digits,
and a Ctrl-C while the package is still being imported answered with one line."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import tocopt
import tocopt.problem.time_optimal as tp
from tocopt.cli import main
from tocopt.multistart.starts import MAX_STARTS, check_spec
from tocopt.startup import started_as_command
from fixtures import TWO_LINK_URDF


_MEASURE_QP = """
import resource, sys
import numpy as np
import proxsuite

def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()

d, n = int(sys.argv[1]), int(sys.argv[2])
before = rss()
qp = proxsuite.proxqp.dense.QP(d, n, 0, True)
qp.init(np.eye(d), np.zeros(d), np.zeros((n, d)), np.zeros(n), None, None, None,
        -np.ones(d), np.ones(d))
print(rss() - before)
"""


def test_the_qp_estimate_is_what_proxsuite_allocates():
    """The estimate against proxsuite's own allocation, in a fresh process (in this one,
    memory freed by earlier tests is reused): a dense QP as the Gauss-Newton step builds
    it (N m + 1 + n variables, n equality rows, a box), set up once."""
    N, m = 600, 2
    n = 2 * m
    d = N * m + 1 + n
    proc = subprocess.run([sys.executable, "-c", _MEASURE_QP, str(d), str(n)],
                          capture_output=True, text=True, timeout=120, check=True)
    grown = int(proc.stdout)
    estimate = tp.qp_bytes(N, m, n)
    assert 0.7 * estimate <= grown <= 1.3 * estimate, (grown, estimate)


def test_a_qp_beyond_the_memory_is_refused_up_front(monkeypatch):
    # -N 100000 on the two-link arm passed the Jacobians' estimate, then proxsuite's
    # allocation failed with MemoryError: std::bad_alloc after the set-up
    robot = tocopt.Robot.from_urdf(TWO_LINK_URDF)
    monkeypatch.setattr(tp, "available_memory", lambda: 64 * 2**30)
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(robot, [0, 0], [1, 0], N=100_000)
    message = str(info.value)
    d = 100_000 * 2 + 1 + 4
    assert f"{d} variables" in message and "Gauss-Newton QP" in message
    assert f"{32 * d * d / 2**30:.1f} GiB for the Gauss-Newton QP" in message


@pytest.mark.parametrize("argv, words", [
    (["--starts", "100000000"], [f"at most {MAX_STARTS}", "100000000"]),
    (["--starts", "9" * 5000], [f"at most {MAX_STARTS}"]),
    (["--starts", "²"], ["unknown start '²'"]),
    (["--starts", "random:²"], ["'random:²'", "digits (0-9)"]),
    (["-N", "²"], ["-N", "not a whole number"]),
    (["-N", "٣"], ["-N", "not a whole number"]),
    (["-N", "1" * 5000], ["-N", "not a whole number"]),
    (["--workers", "1e3"], ["--workers", "not a whole number"]),
])
def test_counts_are_ascii_and_capped(capsys, argv, words):
    code = main(["solve", "two_link", "--q0", "0", "0", "--qf", "1", "0", "--no-replay", *argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("tocopt: error:"), err
    for word in words:
        assert word in err, (word, err)


def test_the_starts_cap_holds_for_lists_and_counts():
    check_spec(MAX_STARTS)
    with pytest.raises(tocopt.InputError, match=f"at most {MAX_STARTS}"):
        check_spec(MAX_STARTS + 1)
    with pytest.raises(tocopt.InputError, match=f"at most {MAX_STARTS}"):
        check_spec(["paper"] * (MAX_STARTS + 1))


@pytest.mark.parametrize("argv, expected", [
    (["/usr/bin/python3", "/venv/bin/tocopt", "solve"], True),
    (["python", "-m", "tocopt.cli", "solve"], True),
    (["python", "-X", "importtime", "-u", "-m", "tocopt.cli"], True),
    (["python", "-mtocopt.cli"], True),
    (["python", "-m", "pytest", "tests"], False),
    (["python", "-c", "import tocopt"], False),
    (["python", "script.py", "tocopt"], False),
    (["python"], False),
])
def test_only_the_command_is_guarded(argv, expected):
    assert started_as_command(argv) is expected


def test_a_ctrl_c_while_importing_is_one_line_and_130(tmp_path):
    # the package's import takes a second or more (pinocchio, scipy, proxsuite): the
    # signal at 0.4 s lands inside it, as the message (not main's) shows
    proc = subprocess.Popen(
        [sys.executable, "-m", "tocopt.cli", "solve", "two_link", "--q0", "0", "0", "--qf",
         "1", "0", "--no-replay", "--out", str(tmp_path / "out")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(0.4)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert err == "tocopt: interrupted while starting; nothing was done\n", err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("vmax", [1e-300, 1e-12])
def test_a_speed_limit_that_locks_the_joint_is_refused(vmax):
    # 1e-300 rad/s ended `stalled` with numpy overflow warnings
    robot = tocopt.Robot.from_urdf(TWO_LINK_URDF, velocity_limits=[vmax, 100.0])
    horizon = 20 * 0.25
    with pytest.raises(tocopt.InputError) as info:
        tocopt.TimeOptimalProblem(robot, [0, 0], [1, 0], N=20, dt_bounds=(0.005, 0.25))
    message = str(info.value)
    assert "joint 'shoulder'" in message and f"{vmax * horizon:.3g} rad" in message


def test_a_speed_limit_that_only_slows_the_joint_is_the_solves_to_answer():
    # 1e-3 rad/s moves the joint 5 mrad within N dt_max: set up, left to the solve
    # (status `unreachable`, tests/solve/test_limits_solve.py)
    robot = tocopt.Robot.from_urdf(TWO_LINK_URDF, velocity_limits=[1e-3, 100.0])
    problem = tocopt.TimeOptimalProblem(robot, [0, 0], [1, 0], N=20, dt_bounds=(0.005, 0.25))
    assert problem.robot.velocity_limit[0] == 1e-3


@pytest.mark.parametrize("bounds", [(1.3407807929942597e154, 1.3407807929942597e154),
                                    (1e-300, 1e-300), (1e-10, 0.1), (0.1, 1e7)])
def test_interval_widths_that_overflow_the_scales_are_refused(bounds):
    # found by tests/hostile/test_fuzz.py: dt_min^2 raised OverflowError (1.3e154) and
    # underflows to a division by zero (1e-300)
    robot = tocopt.Robot.from_urdf(TWO_LINK_URDF)
    with pytest.raises(tocopt.InputError, match=r"outside \[1e-09, 1e\+06\] s"):
        tocopt.TimeOptimalProblem(robot, [0, 0], [1, 0], N=10, dt_bounds=bounds)
