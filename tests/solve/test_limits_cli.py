"""The command line with joint limits: --velocity-limits, --no-limits, the summary."""

from __future__ import annotations

import pytest

import tocopt
from tocopt.cli import main
from _reference import single_joint_urdf

# whole solves (see tests/conftest.py: `pytest -m 'not slow'` is the quick loop)
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def urdf(tmp_path_factory):
    return single_joint_urdf(tmp_path_factory.mktemp("cli") / "joint.urdf", 0.05, 1.0, 0.0)


def _solve(urdf, out, *extra):
    return main(["solve", str(urdf), "--q0", "0", "--qf", "1", "-N", "10", "--dt-bounds",
                 "0.0005", "0.25", "--no-replay", "--out", str(out), *extra])


def test_velocity_limits_and_summary(urdf, tmp_path, capsys):
    assert _solve(urdf, tmp_path / "a", "--velocity-limits", "2.5") == 0
    out = capsys.readouterr().out
    # the closed-form cruise at 2.5 rad/s is 0.525 s; N = 10 is a little slower
    assert "/ 2.5 = 1.000" in out and "limits within" in out
    sol = tocopt.load(tmp_path / "a" / "result.json")
    assert sol.problem.robot.velocity_limit.tolist() == [2.5]
    assert 0.525 < sol.t_final < 0.535


def test_no_limits_is_the_old_problem(urdf, tmp_path, capsys):
    assert _solve(urdf, tmp_path / "b", "--no-limits") == 0
    out = capsys.readouterr().out
    assert "not enforced" in out
    sol = tocopt.load(tmp_path / "b" / "result.json")
    assert not sol.problem.state_limits
    assert sol.t_final == pytest.approx(2 * (0.05 / 1.0) ** 0.5, rel=1e-4)


@pytest.mark.parametrize("extra, expected", [
    (["--velocity-limits", "0"], "must be > 0 rad/s"),
    (["--velocity-limits", "1", "2"], "has 2 values"),
    (["--velocity-limits", "2", "--no-limits"], "no effect with --no-limits"),
])
def test_bad_limit_arguments(urdf, tmp_path, capsys, extra, expected):
    assert _solve(urdf, tmp_path / "c", *extra) == 2
    assert expected in capsys.readouterr().err
