"""The ROBOT argument of ``tocopt solve``, ``batch`` and ``map``: a bare word is a robot's
name, even where a file or folder of that name is in the working directory; a path is an
argument containing ``/`` or ending in ``.urdf``. Which robot was loaded is told by its
joint count in the error that follows (the UR5 has 6 joints, the MK2 5), so nothing is
solved."""

from __future__ import annotations

import shutil

import pytest

from tocopt.cli import main
from tocopt.cli.robot_argument import looks_like_path
from tocopt.problem.paper_cases import robot_file


@pytest.mark.parametrize("spec, is_path", [
    ("ur5", False), ("mk2", False), ("Panda", False), ("arm.xml", False),
    ("./ur5", True), ("ur5/", True), ("robots/arm.xml", True), ("arm.urdf", True),
    ("ARM.URDF", True), ("/abs/arm", True),
])
def test_looks_like_path(spec, is_path):
    assert looks_like_path(spec) is is_path


def _error(capsys) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("tocopt: error: "), err
    return err[0]


@pytest.fixture
def here(tmp_path, monkeypatch):
    """A working directory holding a folder named ur5 and a folder named mk2."""
    (tmp_path / "ur5").mkdir()
    (tmp_path / "mk2").mkdir()
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_folder_named_ur5_does_not_hide_the_arm(here, capsys):
    assert main(["solve", "ur5", "--q0", "0", "--qf", "1"]) == 2
    line = _error(capsys)
    assert "robot 'ur5' has 6 joints" in line and "folder" not in line


def test_a_folder_named_mk2_does_not_hide_the_shipped_robot(here, capsys):
    assert main(["solve", "mk2", "--q0", "0", "--qf", "1"]) == 2
    assert "has 5 joints" in _error(capsys)


def test_the_folder_is_meant_when_written_as_a_path(here, capsys):
    assert main(["solve", "./ur5", "--q0", "0", "--qf", "1"]) == 2
    line = _error(capsys)
    assert "ROBOT './ur5' is a folder" in line and "ur5" in line.split("robot name")[-1]


def test_map_and_batch_take_the_name_too(here, capsys):
    # map checks --joints against the loaded robot: 1..6 is the UR5's
    assert main(["map", "ur5", "--joints", "1", "9", "--workers", "0"]) == 2
    assert "1..6" in _error(capsys)
    (here / "t.csv").write_text("id,q0,qf\na,0,1\n")
    assert main(["batch", "t.csv", "--robot", "ur5", "--out", "o", "--workers", "0"]) == 2
    assert "the robot has 6 joints" in _error(capsys)
    assert not (here / "o").exists()


def test_an_unknown_name_lists_the_names_and_the_path_rule(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "ur7", "--q0", "0", "--qf", "1"]) == 2
    line = _error(capsys)
    assert "no robot named 'ur7' (known: mk2, two_link, panda, ur10, ur3, ur5)" in line
    assert "a URDF path must end in .urdf or contain /" in line


def test_a_urdf_path_relative_or_not_still_loads(tmp_path, monkeypatch, capsys):
    shutil.copy(robot_file("mk2"), tmp_path / "arm.urdf")
    monkeypatch.chdir(tmp_path)
    for spec in ("arm.urdf", "./arm.urdf", str(tmp_path / "arm.urdf")):
        assert main(["solve", spec, "--q0", "0", "--qf", "1"]) == 2
        assert "has 5 joints" in _error(capsys)


def test_a_file_without_the_extension_needs_a_separator(tmp_path, monkeypatch, capsys):
    shutil.copy(robot_file("mk2"), tmp_path / "arm.xml")
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "arm.xml", "--q0", "0", "--qf", "1"]) == 2
    line = _error(capsys)
    assert "no robot named 'arm.xml'" in line and "write ./arm.xml" in line
    assert main(["solve", "./arm.xml", "--q0", "0", "--qf", "1"]) == 2
    assert "has 5 joints" in _error(capsys)


def test_a_missing_path_says_it_was_taken_as_a_path(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "missing.urdf", "--q0", "0", "--qf", "1"]) == 2
    line = _error(capsys)
    assert "URDF file not found: 'missing.urdf' (taken as a path" in line
    assert list(tmp_path.iterdir()) == []
