"""``tocopt solve --torque-limit``: the bounds -U..U replace the URDF's effort limits in
the problem, the solve and result.json; bad values stop the command before any work.

The independent check is a scaling law of the two-link arm of ``--example 2dof``: its
plane is horizontal (no gravity), so without friction ``M(q) q'' + C(q, q') q' = u`` and
the motion q(c t) under torques c^2 u(c t) solves the same equations. Four times the
torque bounds reach the same goal in exactly half the time; the ranges do not change
and the speed limits (100 rad/s) stay far off."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tocopt.cli import main


def _solve(tmp_path, name, *extra):
    out = tmp_path / name
    code = main(["solve", "--example", "2dof", "--friction", "0", "--no-replay",
                 "--out", str(out), *extra])
    return code, out, json.loads((out / "result.json").read_text())


def test_four_times_the_torque_halves_the_time(tmp_path, capsys):
    code, _, urdf = _solve(tmp_path, "urdf")
    assert code == 0
    assert urdf["problem"]["u_upper"] == [5.0, 2.0]  # the URDF's <limit effort>
    code, out, strong = _solve(tmp_path, "strong", "--torque-limit", "20", "8")
    assert code == 0
    assert strong["problem"]["u_lower"] == [-20.0, -8.0]
    assert strong["problem"]["u_upper"] == [20.0, 8.0]
    t_urdf = urdf["result"]["t_final"]
    t_strong = strong["result"]["t_final"]
    assert t_strong == pytest.approx(t_urdf / 2, rel=1e-4)
    # the controls use the new bounds: within them, and bang-bang at them
    u = np.array(strong["result"]["controls"])
    assert np.all(np.abs(u) <= np.array([20.0, 8.0]) + 1e-9)
    assert np.isclose(np.abs(u[:, 0]).max(), 20.0) and np.abs(u[:, 0]).max() > 5.0


def test_one_value_for_every_joint(tmp_path):
    code, _, data = _solve(tmp_path, "one", "--torque-limit", "4", "--max-iterations", "1")
    assert code in (0, 1)
    assert data["problem"]["u_lower"] == [-4.0, -4.0]
    assert data["problem"]["u_upper"] == [4.0, 4.0]


@pytest.mark.parametrize("values, expected", [
    (["0"], "--torque-limit must be > 0 N m"),
    (["5", "-2"], "--torque-limit must be > 0 N m"),
    (["inf"], "--torque-limit: 'inf' is not a finite number"),
    (["nan"], "--torque-limit: 'nan' is not a finite number"),
    (["big"], "--torque-limit: 'big' is not a number"),
    (["1", "2", "3"], "--torque-limit has 3 values; robot 'two_link' has 2 joints"),
])
def test_bad_values_exit_2_before_any_work(values, expected, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "--example", "2dof", "--torque-limit", *values, "--out", "o"]) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("tocopt: error: ") and expected in err[0], err
    assert list(tmp_path.iterdir()) == []  # nothing solved, nothing written


def test_a_count_for_a_urdf_robot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "mk2", "--q0", *"00000", "--qf", "1", "0", "0", "0", "0",
                 "--torque-limit", "1", "2"]) == 2
    assert "--torque-limit has 2 values; robot 'mk2' has 5 joints" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
