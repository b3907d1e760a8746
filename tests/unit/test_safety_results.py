"""Result files: every malformed or hostile content gives an InputError (one line and exit
code 2 on the command line), in bounded time, and a status the states belie is refused."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import tocopt
from fixtures import TWO_LINK_URDF, run, tocopt_command

TWO_LINK = TWO_LINK_URDF


@pytest.fixture(scope="module")
def converged(tmp_path_factory):
    robot = tocopt.Robot.from_urdf(TWO_LINK)
    sol = tocopt.solve(tocopt.TimeOptimalProblem(robot, [0, 0], [1.0, 0], N=8, dt_bounds=(0.005, 0.15)))
    assert sol.converged
    path = sol.save(tmp_path_factory.mktemp("res") / "result.json")
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def unfinished(tmp_path_factory):
    robot = tocopt.Robot.from_urdf(TWO_LINK)
    sol = tocopt.solve(tocopt.TimeOptimalProblem(robot, [0, 0], [1.0, 0], N=8, dt_bounds=(0.005, 0.15)),
                       tocopt.SolverSettings(max_iterations=2))
    assert sol.status is tocopt.Status.MAX_ITERATIONS
    path = sol.save(tmp_path_factory.mktemp("res") / "result.json")
    return json.loads(path.read_text())


def _write(tmp_path, data=None, text=None):
    path = tmp_path / "result.json"
    path.write_text(text if text is not None else json.dumps(data))
    return path


def _refused(path, *words):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.load(path)
    message = str(info.value)
    for w in words:
        assert w in message, (w, message)
    return message


def _edit(data, dotted, value):
    data = copy.deepcopy(data)
    node = data
    keys = dotted.split(".")
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return data


def test_the_unedited_file_loads(converged, tmp_path):
    sol = tocopt.load(_write(tmp_path, converged))
    assert sol.converged


def test_deep_nesting(tmp_path):
    _refused(_write(tmp_path, text="[" * 100_000 + "]" * 100_000), "nested too deeply")


def test_deep_nesting_inside_a_result(converged, tmp_path):
    text = json.dumps(converged).replace('"settings": {', '"settings": {"x": ' + "[" * 100_000 + "]" * 100_000 + ", ", 1)
    _refused(_write(tmp_path, text=text), "nested too deeply")


@pytest.mark.parametrize("literal, words", [
    ("1e400", ["1e400", "float range"]),
    ("-1e400", ["float range"]),
    ("NaN", ["NaN", "non-finite"]),
    ("Infinity", ["Infinity"]),
    ("9" * 5000, ["5000-digit integer"]),
])
def test_numbers_beyond_range_in_N(converged, tmp_path, literal, words):
    text = json.dumps(converged).replace('"N": 8', f'"N": {literal}', 1)
    assert text != json.dumps(converged)
    _refused(_write(tmp_path, text=text), *words)


def test_nan_in_final_state_error(converged, tmp_path):
    text = json.dumps(_edit(converged, "result.final_state_error.position", float("nan")))
    assert "NaN" in text
    _refused(_write(tmp_path, text=text), "NaN")


@pytest.mark.parametrize("dotted, value, words", [
    ("problem.system.joint_names", 5, ["joint_names", "list of joint names"]),
    ("problem.system.locked_joints", 5, ["locked_joints", "list of joint names"]),
    ("problem.system.name", {"a": 1}, ["'problem.system.name' must be a string"]),
    ("problem.integrator.step_rate", "fast", ["step_rate", "number"]),
    ("problem.integrator.substeps_fixed", 0, ["substeps_fixed", "between 1 and"]),
    ("problem.integrator.substeps_fixed", 1e9, ["substeps_fixed", "whole number"]),
    ("problem.integrator.substeps_fixed", 10**9, ["substeps_fixed", "between 1 and"]),
    ("problem.integrator.max_substep", 1e-300, ["substeps per interval"]),
    ("problem.integrator", [1, 2], ["'problem.integrator' must be an object"]),
    ("problem.N", 2.5, ["'problem.N' must be a positive whole number"]),
    ("problem.N", True, ["'problem.N' must be a positive whole number"]),
    ("format_version", True, ["'format_version' must be a positive integer"]),
    ("result.history", 5, ["malformed"]),
    ("result.history", [{"x": 1}], ["malformed"]),
    ("result.status", ["converged"], ["malformed"]),
    ("result.qp_counts", 7, ["malformed"]),
    ("settings", "fast", ["malformed"]),
    ("problem.system.friction", "sticky", ["cannot be rebuilt"]),
    ("result.final_state_error.integration", -1.0, ["final_state_error.integration", ">= 0"]),
])
def test_wrong_types_and_values(converged, tmp_path, dotted, value, words):
    _refused(_write(tmp_path, _edit(converged, dotted, value)), *words)


def test_a_status_the_states_belie_is_refused(unfinished, tmp_path):
    sol = tocopt.load(_write(tmp_path, unfinished))
    far = float(np.max(np.abs(sol.states[-1] - sol.problem.xf)))
    assert far > 0.1  # the unfinished solve is far from its goal
    edited = _edit(unfinished, "result.status", "converged")
    message = _refused(_write(tmp_path, edited), "records status 'converged'", "edited or corrupted")
    # the distance in the message is the independent DOP853 one
    X, _, _ = sol.problem.resimulate(sol.controls, sol.dt)
    assert f"{np.max(np.abs(X[-1, :2] - sol.problem.xf[:2])):.3g} rad" in message


@pytest.mark.parametrize("dotted, value", [
    ("problem.system.name", {"a": 1}),
    ("problem.integrator.substeps_fixed", 0),
    ("format_version", True),
])
def test_the_command_line_answers_in_one_line(converged, tmp_path, dotted, value):
    path = _write(tmp_path, _edit(converged, dotted, value))
    proc = run(tocopt_command() + ["replay", str(path), "--html", str(tmp_path / "page.html")])
    assert proc.returncode == 2, proc.stderr
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("tocopt: error: ") and "Traceback" not in proc.stderr
    assert not (tmp_path / "page.html").exists()


def test_nan_states_are_never_saved(converged, tmp_path):
    sol = tocopt.load(_write(tmp_path, converged))
    import dataclasses

    bad = dataclasses.replace(sol, states=np.full_like(sol.states, np.nan))
    with pytest.raises(tocopt.InputError, match="non-finite"):
        bad.save(tmp_path / "nan.json")
    assert not (tmp_path / "nan.json").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
