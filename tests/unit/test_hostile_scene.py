"""Scene files past the parsers' limits, empty, with numbers beyond a cell's size, with
more obstacles than the set-up can bear, or with loose values: each an InputError naming
the file and the field, raised before any work."""

from __future__ import annotations

import json

import numpy as np
import pytest

import tocopt
from tocopt.problem.scene import MAX_MAGNITUDE, MAX_OBSTACLES, Obstacle, Scene
from fixtures import MK2_QF


def _refused(tmp_path, text: str, name: str = "cell.yaml", *words) -> str:
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(tocopt.InputError) as info:
        Scene.from_file(p)
    message = str(info.value)
    assert str(p) in message, message
    for word in words:
        assert word in message, (word, message)
    return message


@pytest.mark.parametrize("name, text", [
    ("deep.json", "[" * 100_000 + "]" * 100_000),
    ("deep.yaml", "[" * 100_000 + "]" * 100_000),
    ("deepmap.yaml", "obstacles: " + "[" * 50_000 + "]" * 50_000 + "\n"),
], ids=["json", "yaml", "yaml-mappings"])
def test_deep_nesting_is_an_input_error(tmp_path, name, text):
    _refused(tmp_path, text, name, "nesting too deep")


@pytest.mark.parametrize("name, text", [
    ("digits.json", '{"obstacles": [{"name": "a", "sphere": ' + "1" * 5000 + ', "xyz": [0, 0, 0]}]}'),
    ("digits.yaml", "obstacles:\n  - name: a\n    sphere: " + "1" * 5000 + "\n    xyz: [0, 0, 0]\n"),
], ids=["json", "yaml"])
def test_a_five_thousand_digit_number_is_an_input_error(tmp_path, name, text):
    _refused(tmp_path, text, name, "digits")


@pytest.mark.parametrize("text", ["obstacles:\n", "obstacles: []\n", "obstacles: null\n"])
def test_an_empty_scene_file_is_refused(tmp_path, text):
    _refused(tmp_path, text, "cell.yaml", "'obstacles' is empty")


def test_an_empty_scene_in_a_problem_is_refused_before_the_solve(mk2):
    from tocopt.problem.constraints.clearance import Clearance

    assert Clearance(mk2, Scene([])).rows == 0  # nothing for the solve to keep apart
    with pytest.raises(tocopt.InputError, match="no pair of bodies to keep apart"):
        tocopt.TimeOptimalProblem(mk2, np.zeros(5), MK2_QF, N=10, scene=Scene([]))


@pytest.mark.parametrize("field, value", [
    ("xyz", "[1e308, 0, 0]"), ("xyz", "[0, 0, -1e4]"), ("rpy", "[0, 1e300, 0]"),
    ("sphere", "1e308"), ("box", "[1e5, 1, 1]"),
])
def test_numbers_beyond_a_cell_are_refused(tmp_path, field, value):
    entry = {"xyz": "[0.5, 0, 0.2]", "sphere": "0.1"}
    if field == "box":
        entry.pop("sphere")
    entry[field] = value
    text = "obstacles:\n  - name: a\n" + "".join(f"    {k}: {v}\n" for k, v in entry.items())
    _refused(tmp_path, text, "cell.yaml", ":2:", "obstacle 'a'", field, f"{MAX_MAGNITUDE:g} cap")


def test_a_cell_at_the_cap_loads():
    o = Obstacle.sphere("far", 0.1, xyz=(MAX_MAGNITUDE, 0, 0))
    assert o.xyz == (MAX_MAGNITUDE, 0.0, 0.0)


def _spheres(count: int) -> list[dict]:
    return [{"name": f"s{i}", "sphere": 0.01, "xyz": [5 + i % 100, i // 100, 0]}
            for i in range(count)]


def test_more_obstacles_than_the_cap_are_refused_before_any_is_built(tmp_path):
    # 19,847 spheres in under 1 MB: set-up was still running after 120 s
    text = json.dumps({"obstacles": _spheres(19_847)}, separators=(",", ":"))
    assert len(text) < tocopt.problem.scene.MAX_FILE_BYTES
    _refused(tmp_path, text, "many.json", "19847 obstacles", f"cap of {MAX_OBSTACLES}")


def test_the_cap_counts_python_scenes_too():
    obstacles = [Obstacle.from_dict(e) for e in _spheres(MAX_OBSTACLES + 1)]
    assert len(Scene(obstacles[:MAX_OBSTACLES])) == MAX_OBSTACLES
    with pytest.raises(tocopt.InputError, match=f"{MAX_OBSTACLES + 1} obstacles"):
        Scene(obstacles)


@pytest.mark.parametrize("lines, words", [
    ("    sphere: true\n    xyz: [0, 0, 0]\n", ["sphere radius", "true"]),
    ("    sphere: '0.1'\n    xyz: [0, 0, 0]\n", ["sphere radius", "'0.1'"]),
    ("    sphere: 0.1\n    xyz: [0, true, 0]\n", ["xyz"]),
    ("    box: [1, '1', 1]\n    xyz: [0, 0, 0]\n", ["box"]),
    ("    cylinder: {radius: 0.1, length: false}\n    xyz: [0, 0, 0]\n", ["cylinder"]),
    ("    sphere: 0.1\n", ["xyz [m] is missing"]),
])
def test_loose_values_are_refused(tmp_path, lines, words):
    _refused(tmp_path, "obstacles:\n  - name: a\n" + lines, "cell.yaml", ":2:", *words)


def test_a_halfspace_needs_no_xyz(tmp_path):
    p = tmp_path / "floor.yaml"
    p.write_text("obstacles:\n  - name: floor\n    halfspace: {normal: [0, 0, 1], offset: 0}\n")
    assert Scene.from_file(p)["floor"].size == (0.0, 0.0, 1.0, 0.0)


@pytest.mark.parametrize("name", ["evil\x1b[2J", "two\nlines", "bidi\u202eright"])
def test_names_with_control_characters_are_refused_escaped(tmp_path, name):
    p = tmp_path / "cell.json"
    p.write_text(json.dumps({"obstacles": [{"name": name, "sphere": 0.1, "xyz": [0, 0, 0]}]}))
    with pytest.raises(tocopt.InputError) as info:
        Scene.from_file(p)
    message = str(info.value)
    assert "control characters" in message
    assert not any(c in message for c in "\x1b\n\u202e"), repr(message)
