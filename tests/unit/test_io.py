"""Result files: exact round trip, atomic writes, refusal of corrupt, foreign and
mismatched files, and the CSV export."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil

import numpy as np
import pytest

import tocopt
import tocopt.io.writing as tio
from fixtures import MK2_QF, MK2_URDF, mk2_result, temp_files  # noqa: F401 - fixture


def _assert_same(a, b):
    assert np.array_equal(a.controls, b.controls)
    assert np.array_equal(a.states, b.states)
    assert np.array_equal(a.weights, b.weights)
    assert a.dt == b.dt and a.t_final == b.t_final
    assert a.status is b.status and a.message == b.message
    fa, fb = a.final_state_error, b.final_state_error
    assert np.array_equal(fa.residual, fb.residual)
    assert np.array_equal(fa.residual_resimulated, fb.residual_resimulated)
    assert (fa.position, fa.velocity, fa.integration) == (fb.position, fb.velocity, fb.integration)
    assert a.history == b.history
    assert (a.iterations, a.rollouts, a.linearizations, a.wall_time) == (
        b.iterations, b.rollouts, b.linearizations, b.wall_time)
    # JSON has no tuples: compare settings in their JSON form
    assert json.loads(json.dumps(a.settings)) == b.settings
    assert json.loads(json.dumps(a.initial_guess)) == b.initial_guess
    assert a.problem.describe() == b.problem.describe()


def test_round_trip_is_exact(mk2_result, tmp_path):
    path = mk2_result.save(tmp_path / "r.json")
    back = tocopt.load(path)
    _assert_same(mk2_result, back)
    # the rebuilt problem is a working problem: its rollout gives the recorded states (to
    # rounding: the solver's own rollout path may order the operations differently)
    X = back.problem.rollout(back.controls, back.dt)
    assert np.max(np.abs(X - mk2_result.states)) < 1e-12
    # and the file is plain JSON a user can read without tocopt
    data = json.loads(path.read_text())
    assert data["format"] == "tocopt-result" and data["format_version"] == tio.FORMAT_VERSION
    assert data["result"]["dt"] == mk2_result.dt
    assert data["problem"]["system"]["urdf_path"] == str(MK2_URDF.resolve())
    assert temp_files(tmp_path) == []


def test_a_shipped_robot_recorded_at_its_old_place_still_loads(mk2_result, tmp_path):
    # result files written before the URDFs moved to the top-level robots/ folder record
    # .../src/tocopt/robots/mk2.urdf; that path is gone, the shipped robot is found instead
    data = tio.solution_to_dict(mk2_result)
    old = "/nowhere/old-checkout/src/tocopt/robots/mk2.urdf"
    data["problem"]["system"]["urdf_path"] = old
    data["problem"]["system"]["source"] = old
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    back = tocopt.load(path)  # the recorded motion is re-simulated on the found robot
    _assert_same(mk2_result, back)
    data["problem"]["system"]["urdf_path"] = data["problem"]["system"]["source"] = (
        "/nowhere/src/tocopt/robots/not_shipped.urdf")
    path.write_text(json.dumps(data))
    with pytest.raises(tocopt.InputError, match="URDF is not found"):
        tocopt.load(path)


@pytest.mark.slow
def test_round_trip_example_robot_data(tmp_path):
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.3)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
    problem = tocopt.TimeOptimalProblem(robot, q0, q0 + 0.2, N=5, dt_bounds=(0.01, 0.1))
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=2))
    back = tocopt.load(sol.save(tmp_path / "ur5.json"))
    _assert_same(sol, back)
    assert back.problem.robot.source == "example-robot-data:ur5"
    assert np.array_equal(back.problem.robot.friction, np.full(6, 0.3))


def test_failed_write_leaves_nothing(mk2_result, tmp_path, monkeypatch):
    def broken_dump(*args, **kwargs):
        args[1].write('{"format": "tocopt-res')  # half a file, then the failure
        raise RuntimeError("disk full")

    monkeypatch.setattr(tio.json, "dump", broken_dump)
    with pytest.raises(RuntimeError, match="disk full"):
        mk2_result.save(tmp_path / "r.json")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_previous_version(mk2_result, tmp_path, monkeypatch):
    path = mk2_result.save(tmp_path / "r.json")
    before = path.read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tio.json, "dump", interrupted)
    with pytest.raises(KeyboardInterrupt):
        mk2_result.save(path)
    assert path.read_bytes() == before
    assert temp_files(tmp_path) == []


def test_truncated_file(mk2_result, tmp_path):
    text = mk2_result.save(tmp_path / "r.json").read_text()
    (tmp_path / "cut.json").write_text(text[: len(text) // 2])
    with pytest.raises(tocopt.InputError, match="not valid JSON.*truncated or corrupt"):
        tocopt.load(tmp_path / "cut.json")


def test_binary_garbage(tmp_path):
    (tmp_path / "g.json").write_bytes(bytes(range(256)) * 4)
    with pytest.raises(tocopt.InputError, match="not a tocopt result file|not valid JSON"):
        tocopt.load(tmp_path / "g.json")


@pytest.mark.parametrize("content", [
    {"name": "some other tool", "values": [1, 2, 3]},
    [1, 2, 3],
    {"format": "tocopt-result-v0"},
])
def test_foreign_file(tmp_path, content):
    (tmp_path / "f.json").write_text(json.dumps(content))
    with pytest.raises(tocopt.InputError, match="not a tocopt result file"):
        tocopt.load(tmp_path / "f.json")


def test_newer_format_is_refused(mk2_result, tmp_path):
    data = tio.solution_to_dict(mk2_result)
    data["format_version"] = tio.FORMAT_VERSION + 1
    (tmp_path / "n.json").write_text(json.dumps(data))
    with pytest.raises(tocopt.InputError, match="upgrade tocopt"):
        tocopt.load(tmp_path / "n.json")


def test_missing_entry(mk2_result, tmp_path):
    data = tio.solution_to_dict(mk2_result)
    del data["result"]["controls"]
    (tmp_path / "m.json").write_text(json.dumps(data))
    with pytest.raises(tocopt.InputError, match="'result.controls' is missing"):
        tocopt.load(tmp_path / "m.json")


def test_missing_file(tmp_path):
    with pytest.raises(tocopt.InputError, match="result file not found"):
        tocopt.load(tmp_path / "nothing.json")


def _solution_on_copy(mk2_result, tmp_path):
    """The MK2 result re-attached to a copy of the URDF, saved next to it."""
    urdf = tmp_path / "arm.urdf"
    shutil.copy(MK2_URDF, urdf)
    robot = tocopt.Robot.from_urdf(urdf)
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), MK2_QF, N=20, dt_bounds=(0.005, 0.25))
    sol = dataclasses.replace(mk2_result, problem=problem)
    return urdf, sol.save(tmp_path / "r.json")


def test_renamed_joint_is_a_mismatch(mk2_result, tmp_path):
    urdf, path = _solution_on_copy(mk2_result, tmp_path)
    tocopt.load(path)  # matches as saved
    urdf.write_text(urdf.read_text().replace('"joint5"', '"wrist_roll"'))
    with pytest.raises(tocopt.InputError, match="does not match.*wrist_roll"):
        tocopt.load(path)


def test_fewer_joints_is_a_mismatch(mk2_result, tmp_path):
    urdf, path = _solution_on_copy(mk2_result, tmp_path)
    two_link = MK2_URDF.parent / "two_link.urdf"
    shutil.copy(two_link, urdf)  # another robot now at the recorded path
    with pytest.raises(tocopt.InputError, match="2 joints|cannot be rebuilt"):
        tocopt.load(path)


def test_changed_inertia_is_a_mismatch(mk2_result, tmp_path):
    urdf, path = _solution_on_copy(mk2_result, tmp_path)
    text = urdf.read_text()
    i = text.index("<mass value=")
    j = text.index('"', i + len("<mass value=") + 1)
    urdf.write_text(text[:i] + '<mass value="9.5' + text[j:])
    with pytest.raises(tocopt.InputError, match="does not reproduce the recorded motion"):
        tocopt.load(path)
    assert np.array_equal(tocopt.load(path, check=False).controls, mk2_result.controls)


def test_moved_result_finds_urdf_beside_it(mk2_result, tmp_path, monkeypatch):
    """A result saved with a relative URDF path is found relative to the result file."""
    (tmp_path / "robots").mkdir()
    shutil.copy(MK2_URDF, tmp_path / "robots" / "arm.urdf")
    monkeypatch.chdir(tmp_path)
    robot = tocopt.Robot.from_urdf("robots/arm.urdf")
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), MK2_QF, N=20, dt_bounds=(0.005, 0.25))
    sol = dataclasses.replace(mk2_result, problem=problem)
    data = tio.solution_to_dict(sol)
    data["problem"]["system"]["urdf_path"] = "/nonexistent/arm.urdf"  # saved elsewhere
    (tmp_path / "r.json").write_text(json.dumps(data))
    monkeypatch.chdir("/")
    back = tocopt.load(tmp_path / "r.json")
    assert np.array_equal(back.states, mk2_result.states)


def test_csv(mk2_result, tmp_path):
    path = tio.save_csv(mk2_result, tmp_path / "r.csv")
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    m, N = 5, 20
    assert rows[0] == ["t"] + [f"u_{i}" for i in range(1, m + 1)] + [f"q_{i}" for i in range(1, m + 1)] + [
        f"v_{i}" for i in range(1, m + 1)]
    body = rows[1:]
    assert len(body) == N + 1
    t = np.array([float(r[0]) for r in body])
    assert np.array_equal(t, mk2_result.dt * np.arange(N + 1))
    U = np.array([[float(x) for x in r[1:1 + m]] for r in body[:-1]])
    assert np.array_equal(U, mk2_result.controls)
    assert body[-1][1:1 + m] == [""] * m
    X = np.array([[float(x) for x in r[1 + m:]] for r in body])
    assert np.array_equal(X, mk2_result.states)
    # the last row is the goal, to the solver's tolerance
    assert np.max(np.abs(X[-1] - mk2_result.problem.xf)) < 1e-4


def test_ode_solutions_are_refused(mk2_result, tmp_path):
    ode = tocopt.ODESystem(
        f=lambda x, u: np.array([x[1], u[0]]),
        jacobian=lambda x, u: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
        state_dim=2, control_dim=1, control_lower=[-1.0], control_upper=[1.0],
    )
    problem = tocopt.TimeOptimalProblem.from_states(ode, [0.0, 0.0], [1.0, 0.0], N=4)
    sol = dataclasses.replace(mk2_result, problem=problem)
    with pytest.raises(tocopt.InputError, match="only solutions of robot problems"):
        sol.save(tmp_path / "o.json")
    assert list(tmp_path.iterdir()) == []
