"""``tocopt solve --starts``: several initial guesses from the command line."""

from __future__ import annotations

import json
import re

import pytest

import tocopt
from tocopt.cli import main

from fixtures import run, tocopt_command


def test_two_starts_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["solve", "--example", "2dof", "--starts", "paper", "bang-bang",
                 "--out", str(out), "--no-replay"])
    printed = capsys.readouterr().out
    assert code == 0
    assert "best of 2 starts" in printed
    data = json.loads((out / "result.json").read_text())
    assert [r["name"] for r in data["result"]["starts"]] == ["paper", "bang-bang"]
    assert data["settings"]["starts"] == ["paper", "bang-bang"]
    back = tocopt.load(out / "result.json")
    assert back.starts_run == 2
    assert back.t_final == pytest.approx(min(r["t_final"] for r in data["result"]["starts"]
                                             if r["status"] == "converged"), rel=1e-12)


@pytest.mark.parametrize("bad", [["0"], ["paper", "nope"], ["random:x"]])
def test_bad_starts_exit_2_before_solving(tmp_path, capsys, bad):
    code = main(["solve", "--example", "2dof", "--starts", *bad, "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err
    assert "start" in err
    assert not (tmp_path / "x").exists()


def test_restart_options_reach_the_settings(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["solve", "--example", "2dof", "--restarts", "none", "--abandon-after", "0",
                 "--out", str(out), "--no-replay"])
    assert code == 0
    data = json.loads((out / "result.json").read_text())
    assert data["settings"]["restarts"] == [] and data["settings"]["abandon_after"] == 0
    out2 = tmp_path / "run2"
    assert main(["solve", "--example", "2dof", "--restarts", "random:3", "bang-bang",
                 "--out", str(out2), "--no-replay"]) == 0
    data = json.loads((out2 / "result.json").read_text())
    assert data["settings"]["restarts"] == ["random:3", "bang-bang"]
    assert data["settings"]["abandon_after"] == 100


def test_workers_reach_the_settings_and_change_no_answer(tmp_path):
    runs = {}
    for k in (1, 2):
        out = tmp_path / f"w{k}"
        assert main(["solve", "--example", "2dof", "--starts", "paper", "random:1",
                     "--workers", str(k), "--out", str(out), "--no-replay"]) == 0
        runs[k] = json.loads((out / "result.json").read_text())
    assert runs[1]["settings"]["workers"] == 1 and runs[2]["settings"]["workers"] == 2
    one, two = runs[1]["result"], runs[2]["result"]
    assert two["t_final"] == one["t_final"] and two["controls"] == one["controls"]
    assert [s["name"] for s in two["starts"]] == [s["name"] for s in one["starts"]] == [
        "paper", "random:1"]


def test_progress_lines_of_starts_at_once_name_their_start(tmp_path):
    # the starts' processes print at once: each start's lines, told apart by their tag,
    # count its iterations 1, 2, ... as result.json records them
    out = tmp_path / "run"
    proc = run(tocopt_command() + ["solve", "--example", "2dof", "--starts", "paper", "random:1",
                                   "--workers", "2", "--out", str(out), "--no-replay"])
    assert proc.returncode == 0, proc.stderr
    seen: dict[str, list[int]] = {}
    for line in proc.stderr.splitlines():
        m = re.match(r"\[(.+?)\] iter +(\d+) ", line)
        if m:
            seen.setdefault(m.group(1), []).append(int(m.group(2)))
        else:
            assert not re.search(r"\biter +\d", line), line  # no untagged progress line
    data = json.loads((out / "result.json").read_text())["result"]
    recorded = {r["name"]: r["iterations"] for r in data["starts"]}
    assert set(seen) == set(recorded) == {"paper", "random:1"}
    for name, its in seen.items():
        assert its == list(range(1, recorded[name] + 1)), name
    kept = data["history"]
    best = min((r for r in data["starts"] if r["status"] == "converged"),
               key=lambda r: r["t_final"])
    assert {r["start"] for r in kept} == {best["name"]}


def test_a_lone_solve_s_progress_lines_carry_no_tag(tmp_path, capsys):
    assert main(["solve", "--example", "2dof", "--restarts", "none", "--out",
                 str(tmp_path / "one"), "--no-replay"]) == 0
    lines = [l for l in capsys.readouterr().err.splitlines() if "iter" in l]
    assert lines and all(l.startswith("iter ") for l in lines)
    history = json.loads((tmp_path / "one" / "result.json").read_text())["result"]["history"]
    assert {r["start"] for r in history} == {""}


@pytest.mark.parametrize("bad, text", [(["--workers", "0"], "--workers must be >= 1"),
                                       (["--abandon-after", "-1"], "--abandon-after must be >= 0"),
                                       (["--second-opinion", "30"],
                                        "--second-opinion is no longer an option"),
                                       (["--resume-below", "0.05"],
                                        "--resume-below is no longer an option"),
                                       (["--restarts", "zigzag"], "unknown start 'zigzag'")])
def test_bad_restart_options_exit_2_before_solving(tmp_path, capsys, bad, text):
    code = main(["solve", "--example", "2dof", *bad, "--out", str(tmp_path / "x")])
    assert code == 2
    assert text in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
