"""The robots ship inside the package and are found through importlib.resources, from the
source tree and from an installed wheel run outside the clone."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import tocopt
from tocopt.problem.paper_cases import EXAMPLES, ROBOTS, ROBOTS_DIR, example_robot, robot_file

# The clone's root: the first folder above this file with a pyproject.toml (whatever
# sub-folder of tests/ this file sits in).
REPO = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").is_file())


def test_robot_files_come_from_the_top_level_robots_folder_of_a_checkout():
    # the tests run on a source checkout (an editable install): the URDFs' source is
    # robots/ at the top; the wheel test below finds them inside the package
    for name, file in ROBOTS.items():
        assert robot_file(name) == REPO / "robots" / file
        assert robot_file(file) == robot_file(name) and robot_file(name).is_file()
    assert ROBOTS_DIR == REPO / "robots"
    for case in EXAMPLES.values():
        assert case["urdf"] in ROBOTS.values()
    assert example_robot("mk2").urdf_path == str(robot_file("mk2").resolve())
    with pytest.raises(tocopt.InputError, match="no robot 'ur5.urdf' ships with tocopt"):
        robot_file("ur5.urdf")


def test_cli_takes_shipped_robots_by_name(tmp_path):
    from tocopt.cli import main

    code = main(["solve", "two_link", "--q0", "0", "0", "--qf", "1", "0", "-N", "8",
                 "--out", str(tmp_path / "r"), "--no-replay"])
    assert code in (0, 1)
    assert tocopt.load(tmp_path / "r" / "result.json").problem.robot.source == str(robot_file("two_link"))


@pytest.mark.slow
def test_installed_wheel_runs_outside_the_clone(tmp_path):
    """Build the wheel, install it (without dependencies: they are this environment's) into
    a folder of its own, and solve an example from a folder outside the clone."""
    dist = tmp_path / "dist"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                            "-w", str(dist), str(REPO)], capture_output=True, text=True,
                           timeout=600)
    assert build.returncode == 0, build.stderr[-3000:]
    [wheel] = dist.glob("tocopt-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {"tocopt/robots/mk2.urdf", "tocopt/robots/two_link.urdf", "tocopt/py.typed"} <= set(names)
    site = tmp_path / "site"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                              "--target", str(site), str(wheel)], capture_output=True,
                             text=True, timeout=600)
    assert install.returncode == 0, install.stderr[-3000:]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    script = (
        "import sys, tocopt\n"
        "from tocopt.problem.paper_cases import robot_file\n"
        "from tocopt.cli import main\n"
        "print(tocopt.__file__)\n"
        "print(robot_file('two_link'))\n"
        "sys.exit(main(['solve', '--example', '2dof', '-N', '10', '--out', 'out', '--no-replay']))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)  # the installed copy only, not the clone's src
    run = subprocess.run([sys.executable, "-c", script], cwd=elsewhere, env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode in (0, 1), run.stderr[-3000:]
    first, second = run.stdout.splitlines()[:2]
    assert Path(first).is_relative_to(site) and Path(second).is_relative_to(site)
    assert Path(second).is_file()
    solution = tocopt.load(elsewhere / "out" / "result.json")
    assert solution.problem.N == 10
