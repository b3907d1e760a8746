"""Scene files and obstacles: parsing, poses, and every kind of bad input.

References: the rotation of a pose is checked against Pinocchio's own rpy and quaternion
conversions; sizes against coal's shapes; each bad file against the line it is on.
"""

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import tocopt

from fixtures import ROOT
from tocopt.problem.scene import MAX_FILE_BYTES, Obstacle, Scene

EXAMPLES = ROOT / "examples"


def _write(tmp_path, text, name="cell.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_example_cell_reads_every_shape():
    scene = tocopt.Scene.from_file(EXAMPLES / "cell.yaml")
    shapes = {o.name: o.shape for o in scene}
    assert shapes == {"pillar": "cylinder", "table": "box", "lamp": "sphere", "rail": "capsule",
                      "fixture": "mesh"}
    rail = scene["rail"]
    np.testing.assert_allclose(rail.rotation, pin.rpy.rpyToMatrix(1.5708, 0, 0), atol=1e-12)
    fixture = scene["fixture"]
    np.testing.assert_allclose(
        fixture.rotation,
        pin.Quaternion(0.9238795, 0.0, 0.0, 0.3826834).matrix(),  # (w, x, y, z) constructor
        atol=1e-6)
    hull = fixture.geometry()
    # the example mesh is a 0.2 m cube, scaled by 0.5: hull vertices at +-0.05
    np.testing.assert_allclose(np.abs(np.asarray(hull.points())), 0.05, atol=1e-12)
    assert scene["pillar"].geometry().radius == 0.04
    assert scene["pillar"].geometry().halfLength == pytest.approx(0.6)


def test_python_constructor_matches_file(tmp_path):
    p = _write(tmp_path, "obstacles:\n  - name: b\n    box: [0.1, 0.2, 0.3]\n"
                         "    xyz: [1, 2, 3]\n    rpy: [0.1, 0.2, 0.3]\n")
    a = Scene.from_file(p)["b"]
    b = Obstacle.box("b", (0.1, 0.2, 0.3), xyz=(1, 2, 3), rpy=(0.1, 0.2, 0.3))
    assert a.size == b.size and a.xyz == b.xyz
    np.testing.assert_allclose(a.rotation, pin.rpy.rpyToMatrix(0.1, 0.2, 0.3), atol=1e-14)
    np.testing.assert_allclose(a.rotation, b.rotation, atol=0)


def test_halfspace_and_plane_alias(tmp_path):
    p = _write(tmp_path, "obstacles:\n  - name: floor\n    plane: {normal: [0, 0, 2], offset: -0.1}\n")
    o = Scene.from_file(p)["floor"]
    assert o.shape == "halfspace"
    assert o.size == (0.0, 0.0, 1.0, -0.05)  # normal made unit, offset with it


def test_json_scene_and_round_trip(tmp_path):
    scene = Scene([Obstacle.sphere("s", 0.1, xyz=(0.5, 0, 0.4)),
                   Obstacle.cylinder("c", 0.05, 1.0, xyz=(0.3, 0.3, 0.5), rpy=(0.2, 0, 0))])
    p = tmp_path / "cell.json"
    p.write_text(json.dumps(scene.to_dict()))
    back = Scene.from_file(p)
    for a, b in zip(scene, back):
        assert a.name == b.name and a.shape == b.shape and a.size == b.size
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-12)


@pytest.mark.parametrize("text, line, words", [
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    xyz: [0, 0, 0]\n  - name: b\n    cone: 0.2\n", 5, "unknown key"),
    ("obstacles:\n  - name: a\n    sphere: -0.1\n", 2, "radius"),
    ("obstacles:\n  - name: a\n    box: [1, 2]\n", 2, "box"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    xyz: [0, 0]\n", 2, "xyz"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    rpy: [0, 0, nan]\n", 2, "rpy"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    quat: [0, 0, 0, 2]\n", 2, "unit norm"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    rpy: [0, 0, 0]\n    quat: [0, 0, 0, 1]\n", 2, "not both"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    box: [1, 1, 1]\n", 2, "exactly one shape"),
    ("obstacles:\n  - name: a\n    cylinder: {radius: 0.1}\n", 2, "radius: R, length: L"),
    ("obstacles:\n  - sphere: 0.1\n", 2, "name"),
    ("obstacles:\n  - name: a\n    sphere: 0.1\n    xyz: [0, 0, 0]\n  - name: a\n    sphere: 0.2\n    xyz: [0, 0, 1]\n", 5, "twice"),
    ("obstacles:\n  - name: a\n    sphere: [0.1\n", 4, "not valid YAML"),
])
def test_bad_entries_name_the_line(tmp_path, text, line, words):
    p = _write(tmp_path, text)
    with pytest.raises(tocopt.InputError) as exc:
        Scene.from_file(p)
    msg = str(exc.value)
    assert f"{p}:{line}" in msg and words in msg, msg


def test_json_errors_name_the_entry(tmp_path):
    p = _write(tmp_path, json.dumps({"obstacles": [{"name": "a", "sphere": 0.1, "xyz": [0, 0, 0]},
                                                   {"name": "b", "torus": 1}]}), "c.json")
    with pytest.raises(tocopt.InputError, match=r"c.json entry 2: obstacle 'b': unknown key"):
        Scene.from_file(p)


def test_yaml_aliases_are_refused(tmp_path):
    # the first two rungs of "billion laughs": each alias multiplies the size
    text = ("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a]\n"
            "obstacles: []\n")
    with pytest.raises(tocopt.InputError, match=r"cell.yaml:2: YAML aliases"):
        Scene.from_file(_write(tmp_path, text))


def test_size_cap_and_python_tags(tmp_path):
    big = _write(tmp_path, "#" * (MAX_FILE_BYTES + 1) + "\n", "big.yaml")
    with pytest.raises(tocopt.InputError, match="byte cap"):
        Scene.from_file(big)
    evil = _write(tmp_path, "obstacles: !!python/object/apply:os.system ['true']\n", "evil.yaml")
    with pytest.raises(tocopt.InputError, match="not valid YAML"):
        Scene.from_file(evil)


def test_meshes_that_cannot_be_read(tmp_path):
    bad = tmp_path / "broken.stl"
    bad.write_text("this is not an STL file\n")
    with pytest.raises(tocopt.InputError, match="cannot read the mesh"):
        Obstacle.from_mesh("m", bad)
    p = _write(tmp_path, "obstacles:\n  - name: m\n    mesh: missing.stl\n")
    with pytest.raises(tocopt.InputError, match=r"cell.yaml:2: obstacle 'm': mesh file not found"):
        Scene.from_file(p)


def test_missing_file_and_wrong_top_level(tmp_path):
    with pytest.raises(tocopt.InputError, match="scene file not found"):
        Scene.from_file(tmp_path / "nope.yaml")
    with pytest.raises(tocopt.InputError, match="'obstacles'"):
        Scene.from_file(_write(tmp_path, "- name: a\n"))
