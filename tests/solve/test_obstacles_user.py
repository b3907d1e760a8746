"""The user side of obstacles: the command's options and the replay's drawing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import tocopt
import tocopt.viz

from fixtures import CHROMIUM, ROOT, needs_chromium
from tocopt.cli import _build_parser, _setup, main
from tocopt.problem.scene import Obstacle, Scene
from tocopt.viz.obstacles import draw_obstacles

EXAMPLES = ROOT / "examples"
UR5_Q0 = ["0", "-1.2", "1.2", "0", "0", "0"]
UR5_QF = ["1", "-2", "2", "0", "0", "0"]


def _args(*extra):
    return _build_parser().parse_args(["solve", "ur5", "--q0", *UR5_Q0, "--qf", *UR5_QF, "-N", "10",
                                       "--friction", "0.5", *extra])


def test_scene_options_build_the_problem():
    problem, _ = _setup(_args("--scene", str(EXAMPLES / "cell.yaml"), "--clearance", "0.02",
                              "--self-collision"))
    assert problem.clearance == 0.02 and problem.self_collision
    assert [o.name for o in problem.scene][:2] == ["pillar", "table"]
    kind = problem.constraints()[-1]
    assert kind.name == "clearance" and kind.excluded["srdf"] > 0  # example-robot-data's SRDF


@pytest.mark.parametrize("extra, expected", [
    (["--clearance", "0.02"], "--clearance needs --scene"),
    (["--self-collision", "--srdf", "x.srdf"], "srdf file not found"),
    (["--srdf", "x.srdf"], "--srdf is read with --self-collision only"),
    (["--scene", "nope.yaml"], "scene file not found"),
])
def test_bad_scene_arguments(extra, expected, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["solve", "ur5", "--q0", *UR5_Q0, "--qf", *UR5_QF, "-N", "10", *extra]) == 2
    err = capsys.readouterr().err
    assert expected in err
    assert list(tmp_path.iterdir()) == []


def test_bad_scene_file_names_the_line(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "cell.yaml").write_text("obstacles:\n  - name: a\n    sphere: 0.1\n    xyz: [2, 0, 0]\n"
                                        "  - name: b\n    cone: 1\n")
    assert main(["solve", "ur5", "--q0", *UR5_Q0, "--qf", *UR5_QF, "--scene", "cell.yaml"]) == 2
    assert "cell.yaml:5: obstacle 'b': unknown key" in capsys.readouterr().err


class _Node:
    """A stand-in for a meshcat viewer: records what is set where."""

    def __init__(self, log, path=""):
        self.log, self.path = log, path

    def __getitem__(self, key):
        return _Node(self.log, f"{self.path}/{key}")

    def set_object(self, geometry, material=None):
        self.log.setdefault(self.path, {})["object"] = (geometry, material)

    def set_transform(self, T):
        self.log.setdefault(self.path, {})["transform"] = np.array(T)


class _FakeSolution:
    def __init__(self, problem, report):
        self.problem, self.clearance = problem, report


def test_replay_draws_translucent_obstacles_and_the_closest_approach():
    import meshcat.geometry as mg
    from tocopt.problem.constraints import ClearanceReport

    scene = Scene([Obstacle.cylinder("pillar", 0.04, 1.2, xyz=(0.42, 0.33, 0.6)),
                   Obstacle.box("box", (0.2, 0.3, 0.4), xyz=(-0.4, 0, 0.2), rpy=(0, 0, 0.5)),
                   Obstacle.from_mesh("fixture", EXAMPLES / "fixture.obj", xyz=(-0.5, 0.5, 0))])
    problem = type("P", (), {"scene": scene})()
    report = ClearanceReport(minimum=0.02, bodies=("wrist_2_link_0", "pillar"), time=0.1,
                             p1=(0.3, 0.3, 0.5), p2=(0.38, 0.33, 0.5), clearance=0.02, within=True,
                             per_pair={}, pairs=7)
    log: dict = {}
    assert draw_obstacles(_Node(log), _FakeSolution(problem, report)) == 3
    geom, material = log["/obstacles/pillar"]["object"]
    assert isinstance(geom, mg.Cylinder) and material.opacity < 1 and material.transparent
    # meshcat's cylinder axis (y) is turned onto the obstacle's z; the centre is the pose's
    T = log["/obstacles/pillar"]["transform"]
    np.testing.assert_allclose(T[:3, 1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], [0.42, 0.33, 0.6])
    np.testing.assert_allclose(log["/obstacles/box"]["transform"][:3, :3], scene["box"].rotation)
    assert isinstance(log["/obstacles/fixture"]["object"][0], mg.TriangularMeshGeometry)
    np.testing.assert_allclose(log["/obstacles/closest/p2"]["transform"][:3, 3], report.p2)
    assert "/obstacles/closest/line" in log


def test_result_file_keeps_the_scene(tmp_path):
    """A solve with a scene, saved and loaded: the problem keeps its obstacles and the
    loaded solution reports the same closest approach."""
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([float(v) for v in UR5_Q0])
    scene = Scene([Obstacle.sphere("ball", 0.05, xyz=(0.5, -0.3, 0.4)),
                   Obstacle.from_mesh("fixture", EXAMPLES / "fixture.obj", xyz=(-0.5, 0.5, 0.1))])
    problem = tocopt.TimeOptimalProblem(robot, q0, q0 + 0.05, N=3, state_limits=False,
                                        scene=scene, clearance=0.01)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=2))
    path = sol.save(tmp_path / "result.json")
    back = tocopt.load(path)
    assert [o.name for o in back.problem.scene] == ["ball", "fixture"]
    assert back.problem.clearance == 0.01
    assert back.clearance.minimum == pytest.approx(sol.clearance.minimum, abs=1e-12)
    assert back.clearance.bodies == sol.clearance.bodies


@pytest.mark.slow
@needs_chromium
def test_replay_page_draws_the_obstacle(tmp_path):
    """replay.html of a solve with a box, rendered by headless Chromium: the box's
    translucent orange is on the page, and not on the page of the same motion without
    the scene."""
    import subprocess

    from PIL import Image

    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([float(v) for v in UR5_Q0])
    box = Scene([Obstacle.box("box", (0.25, 0.25, 0.3), xyz=(0.24, 0.14, 0.0))])
    pages = {}
    for label, kw in (("box", dict(scene=box, clearance=0.01)), ("none", {})):
        problem = tocopt.TimeOptimalProblem(robot, q0, q0 + 0.05, N=3, state_limits=False, **kw)
        sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=2))
        page = tocopt.viz.to_html(sol, tmp_path / f"{label}.html")
        png = tmp_path / f"{label}.png"
        subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu",
                        "--no-first-run", "--disable-background-networking",
                        f"--user-data-dir={tmp_path / ('profile-' + label)}", f"--screenshot={png}",
                        "--window-size=800,600", "--virtual-time-budget=2500", page.as_uri()],
                       capture_output=True, timeout=120)
        rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
        # the obstacle's orange over meshcat's blue background: red well above blue
        pages[label] = int(((rgb[..., 0] - rgb[..., 2]) > 60).sum())
    # (meshcat's red x axis gives the page without the scene a few such pixels)
    assert pages["box"] > 10 * max(pages["none"], 100), pages
