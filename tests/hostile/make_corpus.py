"""The hostile-input corpus: the cases of ``corpus.jsonl`` turned into files.

Each line of ``corpus.jsonl`` is one case::

    {"id": "urdf-izz-1e308", "surface": "urdf",
     "files": {"arm.urdf": {"make": "two_link", "edits": [["izz=\\"0.0133333333\\"", "izz=\\"1e308\\""]]}},
     "argv": ["solve", "{dir}/arm.urdf", "--q0", "0", "0", "--qf", "1", "0", "--no-replay", "--out", "{dir}/out"],
     "exit": 2, "says": ["link 'link1'", "izz"]}

- ``surface``: the entry point (urdf, scene, result, cli, task table, replay).
- ``files``: the files the case needs, by name, each a text (written as is) or
  ``{"make": GENERATOR, ...arguments}`` (a function of this module, below): large
  files are made at test time, not committed.
- ``argv``: the ``tocopt`` arguments; ``{dir}`` is the case's folder.
- ``exit``: the exit code. With 2, ``says`` lists words of the one line
  ``tocopt: error: ...``. With ``status``, ``{dir}/out/result.json`` records that status.
- ``slow`` (optional): a whole solve; the case gets the longer time limit.

Run as a script to write every case's files into a folder (to rerun a case by hand)::

    python tests/hostile/make_corpus.py /tmp/corpus
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Callable

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "corpus.jsonl"
ROBOTS = HERE.parents[1] / "robots"  # the shipped URDFs, at the top of the checkout
TWO_LINK = ROBOTS / "two_link.urdf"

#: two-link result files (N = 8) that the ``result`` generator edits, by iteration
#: limit (None: solved to convergence); each made once
BASE_RESULTS: dict = {}


def cases() -> list[dict]:
    """Every case of ``corpus.jsonl`` (blank lines and lines starting with # skipped)."""
    out = []
    for number, line in enumerate(CORPUS.read_text(encoding="utf-8").splitlines(), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            case = json.loads(line)
            case.setdefault("line", number)
            out.append(case)
    ids = [c["id"] for c in out]
    duplicates = {i for i in ids if ids.count(i) > 1}
    assert not duplicates, f"corpus ids used twice: {sorted(duplicates)}"
    return out


# ------------------------------------------------------------------ generators
def two_link(folder: Path, edits=(), append: str = "") -> str:
    """The shipped two-link URDF with text replacements [[old, new], ...] (each must
    match) and ``append`` inserted before </robot>."""
    text = TWO_LINK.read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text.replace("</robot>", append + "\n</robot>")


def fixed_chain(folder: Path, count: int) -> str:
    """The two-link arm with ``count`` massless links hung on link2 by fixed joints."""
    parts = [f'<link name="f{i}"/><joint name="fj{i}" type="fixed"><parent link='
             f'"{"link2" if i == 0 else f"f{i - 1}"}"/><child link="f{i}"/></joint>'
             for i in range(count)]
    return two_link(folder, append="\n".join(parts))


def revolute_chain(folder: Path, count: int) -> str:
    """A chain of ``count`` revolute joints, each moving a 1 kg link."""
    parts = ['<?xml version="1.0"?>', '<robot name="chain">', '<link name="l0"/>']
    for i in range(1, count + 1):
        parts += [f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                  '<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>'
                  '<limit effort="50" lower="-3" upper="3" velocity="10"/></joint>',
                  f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
                  '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>']
    return "\n".join(parts + ["</robot>"])


def repeat(folder: Path, unit: str, count: int, prefix: str = "", suffix: str = "",
           close: str = "") -> str:
    """``prefix + unit * count + close * count + suffix``: deep nesting, long digits."""
    return prefix + unit * count + close * count + suffix


def spheres(folder: Path, count: int) -> str:
    """A JSON scene of ``count`` small spheres, compact (19847 fit in under 1 MB)."""
    entries = [{"name": f"s{i}", "sphere": 0.01, "xyz": [i % 100, i // 100, 0]} for i in range(count)]
    return json.dumps({"obstacles": entries}, separators=(",", ":"))


def _base_result(max_iterations: int | None) -> dict:
    if max_iterations not in BASE_RESULTS:
        import tocopt
        from tocopt.io.writing import solution_to_dict

        robot = tocopt.Robot.from_urdf(TWO_LINK)
        settings = tocopt.SolverSettings(max_iterations=max_iterations or 500)
        sol = tocopt.solve(tocopt.TimeOptimalProblem(robot, [0, 0], [1.0, 0], N=8,
                                                     dt_bounds=(0.005, 0.15)), settings)
        assert sol.converged == (max_iterations is None), sol.status
        BASE_RESULTS[max_iterations] = json.loads(json.dumps(solution_to_dict(sol)))
    return json.loads(json.dumps(BASE_RESULTS[max_iterations]))


def result(folder: Path, edits=(), urdf: str | None = None, replace=(),
           max_iterations: int | None = None) -> str:
    """The two-link result file (of a solve stopped after ``max_iterations``, if given)
    with ``edits`` [[dotted.key, value], ...] applied, its URDF replaced by the case's
    file ``urdf`` if given, then the text replacements ``replace`` [[old, new], ...]
    (each must match: literals JSON cannot hold)."""
    data = _base_result(max_iterations)
    if urdf is not None:
        path = str(folder / urdf)
        data["problem"]["system"]["urdf_path"] = path
        data["problem"]["system"]["source"] = path
    for dotted, value in edits:
        node = data
        keys = dotted.split(".")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        node[keys[-1]] = value
    text = json.dumps(data)
    for old, new in replace:
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


GENERATORS: dict[str, Callable[..., str]] = {
    f.__name__: f for f in (two_link, fixed_chain, revolute_chain, repeat, spheres, result)
}


def build(case: dict, folder: Path) -> list[str]:
    """Write ``case``'s files into ``folder``; its argv with ``{dir}`` filled in."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, spec in case.get("files", {}).items():
        if isinstance(spec, str):
            text = spec
        else:
            spec = dict(spec)
            text = GENERATORS[spec.pop("make")](folder, **spec)
        (folder / name).write_text(text, encoding="utf-8")
    return [str(a).replace("{dir}", str(folder)) for a in case["argv"]]


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python tests/hostile/make_corpus.py FOLDER", file=sys.stderr)
        return 2
    root = Path(argv[0])
    for case in cases():
        args = build(case, root / case["id"])
        print(case["id"], "tocopt", " ".join(args))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
