"""The output folder is never chosen by the file's content, and it is checked (and
locked) before the solve."""

from __future__ import annotations

import os
import re
import stat
import subprocess
from pathlib import Path

import pytest

from tocopt.cli import safe_folder_name
from fixtures import TWO_LINK_URDF, run, tocopt_command

TWO_LINK = TWO_LINK_URDF.read_text()


def _urdf_named(folder: Path, name: str) -> Path:
    text = TWO_LINK.replace('<robot name="two_link">', f'<robot name="{name}">')
    path = folder / "arm.urdf"
    path.write_text(text)
    return path


QUICK = ["--q0", "0", "0", "--qf", "0.5", "0", "-N", "5", "--max-iterations", "2", "--no-replay"]


@pytest.mark.parametrize("name, folder", [
    ("/abs/elsewhere", "abs_elsewhere"),
    ("../../../../elsewhere", "elsewhere"),
    ("..", "robot"),
    ("a/../../b c", "a_b_c"),
])
def test_robot_name_cannot_choose_the_output_folder(tmp_path, name, folder):
    work = tmp_path / "work"
    work.mkdir()
    urdf = _urdf_named(tmp_path, name)
    proc = run(tocopt_command() + ["solve", str(urdf)] + QUICK, cwd=work)
    assert proc.returncode in (0, 1), proc.stderr
    out = work / "results" / folder
    assert (out / "result.json").is_file(), proc.stdout
    # nothing was written anywhere else: only results/<folder> under the working folder
    assert sorted(p.name for p in (work / "results").iterdir()) == [folder]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.urdf", "work"]
    assert not Path("/abs/elsewhere").exists()


@pytest.mark.parametrize("name", ["/etc/x", "../..", "a\\b", "x" * 300, "\n\t", "", ".hidden", "ok-name_1.2"])
def test_safe_folder_name_is_one_harmless_component(name):
    out = safe_folder_name(name)
    assert re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}", out), out
    assert out not in (".", "..") and os.sep not in out
    assert Path("results", out).resolve().parent == Path("results").resolve()


def test_out_that_is_a_file_is_refused_before_the_solve(tmp_path):
    target = tmp_path / "taken"
    target.write_text("x")
    proc = run(tocopt_command() + ["solve", "--example", "2dof", "--out", str(target)])
    assert proc.returncode == 2
    assert "is an existing file" in proc.stderr
    assert "iter" not in proc.stderr  # refused before the first iteration
    assert target.read_text() == "x"


def test_unwritable_out_is_refused_before_the_solve(tmp_path):
    if os.geteuid() == 0:
        target = Path("/proc")  # a folder that nobody, root included, can create files in
    else:
        target = tmp_path / "ro"
        target.mkdir()
        target.chmod(stat.S_IRUSR | stat.S_IXUSR)
    proc = run(tocopt_command() + ["solve", "--example", "2dof", "--out", str(target)])
    assert proc.returncode == 2 and "is not writable" in proc.stderr, proc.stderr
    assert "iter" not in proc.stderr


def test_a_second_solve_into_a_locked_folder_is_refused(tmp_path):
    from tocopt.io.folder_lock import lock_folder

    out = tmp_path / "busy"
    with lock_folder(out, wait=False):
        proc = run(tocopt_command() + ["solve", "--example", "2dof", "--out", str(out)])
    assert proc.returncode == 2, proc.stderr
    assert "another tocopt process is writing into" in proc.stderr
    assert "iter" not in proc.stderr and list(out.iterdir()) == []
    # the lock is gone with the holder: the same command now runs
    proc = run(tocopt_command() + ["solve", "--example", "2dof", "-N", "5", "--max-iterations", "2",
                                   "--no-replay", "--out", str(out)])
    assert proc.returncode in (0, 1), proc.stderr
    assert (out / "result.json").is_file()


def test_two_concurrent_solves_into_one_folder_never_mix(tmp_path):
    out = tmp_path / "shared"
    cmd = tocopt_command() + ["solve", "--example", "2dof", "--no-replay", "--out", str(out)]
    env = dict(os.environ, MPLBACKEND="Agg")
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    # one solve wrote the folder, the other was refused up front (exit 2, nothing written)
    assert codes == [0, 2], results
    refused = results[[p.returncode for p in procs].index(2)][1]
    assert "another tocopt process is writing into" in refused
