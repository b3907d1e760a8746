"""Several starts at once, each in a process of its own (``SolverSettings.workers``).

The runs are those of the inline portfolio, decided by the same loop: the answer, every
start's record, an abandonment and a resumption are compared with ``workers=1`` on a
frictionless planar two-link arm, and the kept optimum with SLSQP on the same discrete
problem (the terminal state a hard equality, tests/_reference.py). An interrupt reaches
every start, which hands back its best iterate; no start's process outlives the solve,
also when the parent is killed.
"""

from __future__ import annotations

import multiprocessing
import signal
import subprocess
import sys
import textwrap
import threading
import time
from types import SimpleNamespace

import numpy as np
import psutil
import pytest

import tocopt
from tocopt.multistart import pool as start_pool
from tocopt.multistart import starts
from tocopt.problem.paper_cases import ROBOTS_DIR

from _reference import direct_min_time


@pytest.fixture(scope="module")
def two_optima():
    # the frictionless move of tests/solve/test_portfolio.py: the paper start converges
    # 9.6 % above the optimum that random:1 reaches
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    qf = np.random.default_rng(13).uniform(-2.0, 2.0, size=2)
    return tocopt.TimeOptimalProblem(arm, [0, 0], qf, N=20, dt_bounds=(0.005, 0.15))


def _records(sol):
    return [(r.name, r.status, r.t_final, r.iterations, r.abandoned) for r in sol.starts]


def test_starts_at_once_give_the_answer_of_starts_in_turn(two_optima):
    kw = dict(starts=("paper", "random:1"))
    inline = tocopt.solve(two_optima, tocopt.SolverSettings(workers=1, **kw))
    parallel = tocopt.solve(two_optima, tocopt.SolverSettings(workers=2, **kw))
    assert parallel.converged and parallel.t_final == inline.t_final
    assert np.array_equal(parallel.controls, inline.controls)
    assert _records(parallel) == _records(inline) and len(parallel.starts) == 2
    assert parallel.problem is two_optima  # the caller's object, not a copy
    assert parallel.initial_guess["start"] == "random:1"
    # each record names its start, whichever process made it
    assert {r.start for r in parallel.history} == {r.start for r in inline.history} == {
        "random:1"}
    # the better of the two optima, as SLSQP finds it from an independent start
    independent = direct_min_time(two_optima, *starts.interpolated_start(two_optima))
    assert independent.constraint_violation < 1e-8
    assert parallel.t_final == pytest.approx(independent.t_final, rel=1e-4)


def test_an_abandoned_start_is_resumed_in_its_own_process(two_optima, monkeypatch):
    # both starts are far from the goal at iteration 2 and abandoned; none converged, so
    # the nearest goes on where it stopped: in the process that kept its solver state
    monkeypatch.setattr(tocopt.multistart.portfolio, "RESUME_BELOW", 0.0)
    kw = dict(starts=("paper", "random:2"), abandon_after=2, restarts=())
    inline = tocopt.solve(two_optima, tocopt.SolverSettings(workers=1, **kw))
    parallel = tocopt.solve(two_optima, tocopt.SolverSettings(workers=2, **kw))
    assert _records(parallel) == _records(inline)
    gone = [r for r in parallel.starts if r.abandoned]
    kept = [r for r in parallel.starts if not r.abandoned]
    assert len(gone) == 1 and gone[0].iterations == 2
    assert len(kept) == 1 and kept[0].converged and kept[0].iterations == parallel.iterations
    assert [r.iteration for r in parallel.history] == list(range(1, parallel.iterations + 1))
    assert parallel.t_final == inline.t_final
    ref = direct_min_time(two_optima, parallel.controls, parallel.dt)
    assert ref.constraint_violation < 1e-8
    assert ref.t_final == pytest.approx(parallel.t_final, rel=1e-3)


def test_the_pool_is_inline_where_processes_cannot_help_or_may_not_be_made(monkeypatch):
    make = lambda *args: None  # noqa: E731 - never called here
    assert isinstance(start_pool.make_pool(make, None, 2, 2), start_pool.ProcessPool)
    assert isinstance(start_pool.make_pool(make, None, 1, 3), start_pool.InlinePool)
    assert isinstance(start_pool.make_pool(make, None, 4, 1), start_pool.InlinePool)
    # off the main thread (a threaded Dask worker) a fork could copy another thread's lock
    chosen = []
    worker = threading.Thread(target=lambda: chosen.append(start_pool.make_pool(make, None, 2, 2)))
    worker.start()
    worker.join()
    assert isinstance(chosen[0], start_pool.InlinePool)
    # a Dask or multiprocessing worker process is daemonic and may not have children
    monkeypatch.setattr(multiprocessing, "current_process", lambda: SimpleNamespace(daemon=True))
    assert isinstance(start_pool.make_pool(make, None, 2, 2), start_pool.InlinePool)


_LONG_SOLVE = textwrap.dedent("""
    import sys, numpy as np, tocopt
    from tocopt.problem.paper_cases import robot_file
    # the MK2 without friction, two starts: tens of seconds each
    arm = tocopt.Robot.from_urdf(robot_file("mk2"), friction=0.0)
    problem = tocopt.TimeOptimalProblem(arm, np.zeros(5), np.radians([90, -90, 90, 0, 0]),
                                        N=20, dt_bounds=(0.005, 0.25))
    print("ready", flush=True)
    sol = tocopt.solve(problem, tocopt.SolverSettings(starts=("paper", "random:1"), workers=2))
    print(sol.status.value, [r.status.value for r in sol.starts], sol.iterations,
          float(np.max(np.abs(sol.final_state_error.residual))), flush=True)
""")


def _children_when_started(proc, count=2, seconds=60.0):
    """The pids of ``proc``'s first ``count`` children, once both run."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        kids = psutil.Process(proc.pid).children()
        if len(kids) >= count:
            return [k.pid for k in kids]
        time.sleep(0.05)
    raise AssertionError("the starts' processes did not appear")


def _gone(pids, seconds=10.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        alive = []
        for pid in pids:
            try:
                if psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
                    alive.append(pid)
            except psutil.NoSuchProcess:
                pass
        if not alive:
            return True
        time.sleep(0.05)
    return False


def _long_solve_under_way():
    """A process solving ``_LONG_SOLVE`` and the pids of its two starts' processes."""
    proc = subprocess.Popen([sys.executable, "-c", _LONG_SOLVE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        return proc, _children_when_started(proc)
    except BaseException:
        proc.kill()
        raise


def test_an_interrupt_reaches_every_start_and_each_hands_back_its_best_iterate():
    proc, kids = _long_solve_under_way()
    try:
        time.sleep(1.0)  # both starts under way
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert out.startswith("interrupted ['interrupted', 'interrupted'] "), out + err
    assert int(out.split("] ")[1].split()[0]) > 0  # iterations were made, and kept
    assert _gone(kids)


def test_the_starts_die_with_a_killed_parent():
    proc, kids = _long_solve_under_way()
    try:
        proc.kill()  # SIGKILL: no handler runs, nothing is passed on
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _gone(kids, seconds=10.0), "a start's process outlived its parent"


def test_sigterm_to_the_command_saves_every_start_s_best_iterate(tmp_path):
    import json

    from fixtures import finish, start_command, temp_files, wait_for_progress

    out = tmp_path / "run"
    # N = 60 with the paper's line search runs for minutes; two starts at once
    args = ["solve", "--example", "mk2", "-N", "60", "--preset", "paper", "--starts", "paper",
            "random:1", "--workers", "2", "--no-replay"]
    proc = start_command(args, out)
    try:
        kids = _children_when_started(proc)
        wait_for_progress(proc)  # a start has printed an iteration
        proc.send_signal(signal.SIGTERM)
    finally:
        stdout, stderr = finish(proc)
    assert proc.returncode == 143, stderr
    assert "Traceback" not in stderr
    data = json.loads((out / "result.json").read_text())
    assert data["result"]["status"] == "interrupted"
    assert [s["status"] for s in data["result"]["starts"]] == ["interrupted", "interrupted"]
    sol = tocopt.load(out / "result.json")  # its states match its controls
    assert sol.iterations >= 1 and temp_files(out) == []
    assert _gone(kids)
