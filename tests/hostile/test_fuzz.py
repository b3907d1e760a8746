"""Property-based fuzzing of the parsers a user's files and arguments reach: the scene
reader, the result-file loader (``tocopt.load``) and the command's number arguments.
Whatever the input, it parses to valid values or raises InputError; nothing else.

The number of examples is a Hypothesis profile: ``fuzz`` (short, the default loop) or
``fuzz-ci`` (long), chosen by the environment variable ``HYPOTHESIS_PROFILE``::

    HYPOTHESIS_PROFILE=fuzz-ci python -m pytest -q tests/hostile/test_fuzz.py
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tocopt
from tocopt.cli import main
from tocopt.problem.scene import MAX_MAGNITUDE, SHAPES, Scene

import make_corpus

settings.register_profile("fuzz", max_examples=40, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
settings.register_profile("fuzz-ci", max_examples=1000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
_NAME = os.environ.get("HYPOTHESIS_PROFILE", "fuzz")
FUZZ = settings.get_profile(_NAME if _NAME in ("fuzz", "fuzz-ci") else "fuzz")
#: fewer examples where each one re-simulates a result or sets up a problem
FUZZ_SLOW = settings(FUZZ, max_examples=max(10, FUZZ.max_examples // 4))

# ------------------------------------------------------------------ values
_KEYS = st.sampled_from(["name", *SHAPES, "plane", "xyz", "rpy", "quat", "scale", "color",
                         "radius", "length", "normal", "offset", "obstacles"])
_NUMBERS = (st.integers(-10**30, 10**30) | st.floats(allow_nan=True, allow_infinity=True)
            | st.sampled_from([0, 1, -1, 0.1, 1e308, -1e308, 1e-300, 5e-324]))
_LEAVES = (st.none() | st.booleans() | _NUMBERS
           | st.text(max_size=12) | st.sampled_from(["0.1", "a\x1bb", "a\nb", "", " "]))
_JSON = st.recursive(
    _LEAVES,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(_KEYS | st.text(max_size=5), inner, max_size=6),
    max_leaves=25)


def _entry():
    """Obstacle entries near the valid ones: a name, one or two shapes, a pose."""
    return st.fixed_dictionaries(
        {"name": st.text(min_size=1, max_size=8) | _LEAVES},
        optional={
            "sphere": _NUMBERS | _JSON, "box": st.lists(_NUMBERS, max_size=4) | _JSON,
            "cylinder": st.fixed_dictionaries({"radius": _NUMBERS, "length": _NUMBERS}) | _JSON,
            "halfspace": st.fixed_dictionaries({"normal": st.lists(_NUMBERS, max_size=4), "offset": _NUMBERS}),
            "xyz": st.lists(_NUMBERS, min_size=2, max_size=4) | _JSON,
            "rpy": st.lists(_NUMBERS, min_size=3, max_size=3),
            "quat": st.lists(_NUMBERS, min_size=4, max_size=4),
        })


def _valid_scene(scene: Scene) -> None:
    """What a parsed scene promises: named shapes of finite sizes and poses in range."""
    for o in scene:
        assert isinstance(o.name, str) and o.name.strip()
        assert o.shape in SHAPES
        values = np.array([*o.size, *o.xyz], float)
        assert np.all(np.isfinite(values)) and np.all(np.abs(values) <= MAX_MAGNITUDE), o
        R = np.asarray(o.rotation, float)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6), o
        if o.shape not in ("halfspace", "mesh"):
            assert min(o.size) > 0, o


# ------------------------------------------------------------------ scene
@FUZZ
@given(data=st.fixed_dictionaries({"obstacles": st.lists(_entry(), max_size=4)}) | _JSON)
def test_scene_from_dict(data):
    try:
        scene = Scene.from_dict(data)
    except tocopt.InputError:
        return
    _valid_scene(scene)


_YAML_TEXT = st.text(alphabet=st.sampled_from(list("obstacles:-name sphere box xyz[]{},&*!#'\"\n 0123456789.eE+-a\x1b")),
                     max_size=200)


@FUZZ
@given(text=_YAML_TEXT | st.text(max_size=200),
       kind=st.sampled_from(["yaml", "json"]))
def test_scene_files(tmp_path_factory, text, kind):
    path = tmp_path_factory.mktemp("scene") / f"cell.{kind}"
    path.write_text(text, encoding="utf-8")
    try:
        scene = Scene.from_file(path)
    except tocopt.InputError:
        return
    _valid_scene(scene)


@FUZZ
@given(data=st.fixed_dictionaries({"obstacles": st.lists(_entry(), min_size=1, max_size=3)}))
def test_scene_files_written_as_json_and_yaml(tmp_path_factory, data):
    """The same structures through the file readers (JSON text, and YAML via JSON text,
    which YAML reads too)."""
    try:
        text = json.dumps(data)
    except ValueError:
        return
    folder = tmp_path_factory.mktemp("scene")
    for name in ("cell.json", "cell.yaml"):
        (folder / name).write_text(text, encoding="utf-8")
        try:
            scene = Scene.from_file(folder / name)
        except tocopt.InputError:
            continue
        _valid_scene(scene)


# ------------------------------------------------------------------ result files
@pytest.fixture(scope="module")
def base_result() -> dict:
    return json.loads(make_corpus.result(Path(".")))


def _paths(node, prefix=()):
    """Every (path, value) of a JSON tree, lists cut to their first 3 items."""
    yield prefix, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):
            yield from _paths(v, prefix + (i,))


@FUZZ_SLOW
@given(choice=st.data())
def test_result_files_with_one_value_changed(tmp_path_factory, base_result, choice):
    paths = [p for p, _ in _paths(base_result) if p]
    path = choice.draw(st.sampled_from(paths))
    value = choice.draw(_JSON)
    data = json.loads(json.dumps(base_result))
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    file = tmp_path_factory.mktemp("result") / "result.json"
    file.write_text(json.dumps(data), encoding="utf-8")  # NaN and Infinity written as such
    try:
        sol = tocopt.load(file)
    except tocopt.InputError:
        return
    assert np.all(np.isfinite(sol.controls)) and np.all(np.isfinite(sol.states))
    assert sol.t_final > 0 and math.isfinite(sol.t_final)


@FUZZ
@given(text=st.text(max_size=300) | st.binary(max_size=300).map(lambda b: b.decode("latin-1")))
def test_result_files_of_any_text(tmp_path_factory, text):
    file = tmp_path_factory.mktemp("result") / "result.json"
    file.write_text(text, encoding="utf-8")
    with pytest.raises(tocopt.InputError):
        tocopt.load(file)


# ------------------------------------------------------------------ command-line numbers
_WORDS = (st.text(max_size=8) | st.sampled_from(["²", "٣", "1e400", "nan", "-inf", "0x10", "1_0",
                                                 "9" * 5000, "1e-300", "-0", "+3", " 7 "])
          | st.integers(-10**6, 10**6).map(str) | st.floats().map(repr))
_OPTIONS = st.sampled_from([("-N", 1), ("--starts", 1), ("--workers", 1), ("--max-iterations", 1),
                            ("--abandon-after", 1), ("--second-opinion", 1), ("--resume-below", 1),
                            ("--dt-bounds", 2), ("--friction", 1), ("--velocity-limits", 1),
                            ("--clearance", 1), ("--q0", 2)])


@FUZZ_SLOW
@given(option=_OPTIONS, choice=st.data())
def test_command_line_numbers(tmp_path_factory, capsys, option, choice):
    """Each number argument, as any text, ends in the one-line answer of exit code 2:
    about the argument when it is wrong, else about the output folder (a file, refused
    before any solve), so that no solve runs."""
    name, count = option
    words = [choice.draw(_WORDS.filter(lambda w: not w.startswith("-") or w[1:2].isdigit()))
             for _ in range(count)]
    out = tmp_path_factory.mktemp("cli") / "a-file"
    out.write_text("")
    argv = ["solve", "two_link", "--q0", "0", "0", "--qf", "1", "0", "--no-replay", "--out",
            str(out), name, *words]
    if name == "--q0":
        argv = ["solve", "two_link", "--qf", "1", "0", "--no-replay", "--out", str(out), "--q0", *words]
    if name == "--clearance":
        argv += ["--self-collision"]
    code = main(argv)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if not line.startswith("tocopt: warning:")]
    assert code == 2, (argv, err)
    assert len(lines) == 1 and lines[0].startswith("tocopt: error: "), (argv, err)
