"""Checked before the work (meshes, package folders) and what a newcomer meets on the
command line (--version, the --deg hint, --open on a headless machine)."""

from __future__ import annotations

import os
import signal
import subprocess

import pytest

import tocopt
import tocopt.viz
from fixtures import MK2_URDF, TWO_LINK_URDF, run, tocopt_command

TWO_LINK = TWO_LINK_URDF.read_text()
STL = """solid tip
facet normal 0 0 1
outer loop
vertex 0 0 0
vertex 0.05 0 0
vertex 0 0.05 0
endloop
endfacet
endsolid tip
"""
QUICK = ["--q0", "0", "0", "--qf", "0.5", "0", "-N", "5", "--max-iterations", "2"]


@pytest.fixture
def mesh_arm(tmp_path):
    """An arm whose forearm is a package:// mesh, the package outside the URDF's folder."""
    mesh = tmp_path / "pkgs" / "arm" / "meshes" / "tip.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_text(STL)
    urdf = tmp_path / "urdf" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(TWO_LINK.replace('<cylinder radius="0.015" length="0.3"/>',
                                     '<mesh filename="package://arm/meshes/tip.stl"/>'))
    return urdf, tmp_path / "pkgs"


def test_missing_meshes_are_reported_before_the_solve(mesh_arm, tmp_path):
    urdf, _ = mesh_arm
    out = tmp_path / "out"
    proc = run(tocopt_command() + ["solve", str(urdf)] + QUICK + ["--out", str(out)])
    assert proc.returncode == 2
    assert "--package-dir" in proc.stderr and "--no-replay" in proc.stderr
    assert "iter" not in proc.stderr and not (out / "result.json").exists()


def test_package_dir_finds_the_meshes(mesh_arm, tmp_path):
    urdf, pkgs = mesh_arm
    out = tmp_path / "out"
    proc = run(tocopt_command() + ["solve", str(urdf)] + QUICK + ["--package-dir", str(pkgs), "--out", str(out)])
    assert proc.returncode == 1, proc.stderr  # 2 iterations: not converged, files written
    assert (out / "replay.html").is_file()
    assert "warning" not in proc.stderr  # the mesh is inside a package folder


def test_no_replay_needs_no_meshes(mesh_arm, tmp_path):
    urdf, _ = mesh_arm
    out = tmp_path / "out"
    proc = run(tocopt_command() + ["solve", str(urdf)] + QUICK + ["--no-replay", "--out", str(out)])
    assert proc.returncode == 1, proc.stderr
    assert (out / "result.json").is_file() and not (out / "replay.html").exists()


def test_meshes_outside_the_urdf_and_package_folders_are_named(tmp_path):
    outside = tmp_path / "elsewhere" / "secret.stl"
    outside.parent.mkdir()
    outside.write_text(STL)
    urdf = tmp_path / "urdf" / "arm.urdf"
    urdf.parent.mkdir()
    urdf.write_text(TWO_LINK.replace('<cylinder radius="0.015" length="0.3"/>',
                                     f'<mesh filename="{outside}"/>'))
    out = tmp_path / "out"
    proc = run(tocopt_command() + ["solve", str(urdf)] + QUICK + ["--out", str(out)])
    assert proc.returncode == 1, proc.stderr
    warned = [l for l in proc.stderr.splitlines() if "warning" in l and str(outside) in l]
    assert len(warned) == 1 and "outside the URDF's folder" in warned[0]
    with pytest.warns(UserWarning, match="secret.stl"):
        tocopt.viz.to_html(tocopt.load(out / "result.json"), tmp_path / "page.html")


def test_version():
    proc = run(tocopt_command() + ["--version"])
    assert proc.returncode == 0 and proc.stdout.strip() == f"tocopt {tocopt.__version__}"


def test_range_error_suggests_deg_when_the_angles_look_like_degrees(tmp_path):
    mk2 = str(MK2_URDF)
    proc = run(tocopt_command() + ["solve", mk2, "--q0", "0", "0", "0", "0", "0", "--qf", "45", "-30", "60", "0", "0",
                                   "--out", str(tmp_path / "x")])
    assert proc.returncode == 2 and "outside its URDF range" in proc.stderr
    assert "look like degrees: add --deg" in proc.stderr
    # radians out of range: no such hint
    proc = run(tocopt_command() + ["solve", str(TWO_LINK_URDF), "--q0", "0", "0",
                                   "--qf", "3.5", "0", "--out", str(tmp_path / "y")])
    assert proc.returncode == 2 and "outside its URDF range" in proc.stderr
    assert "--deg" not in proc.stderr


def test_open_on_a_headless_machine_says_so(mk2_result, tmp_path):
    result = mk2_result.save(tmp_path / "result.json")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.Popen(tocopt_command() + ["replay", str(result), "--open"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        line = proc.stdout.readline()
        assert line.startswith("meshcat viewer: http://127.0.0.1:")
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "--open: no display on this machine" in stderr
    assert proc.returncode == 0
