"""The benchmark suite's problems as data, and how one becomes a tocopt problem.

``problems.json`` (written by ``make_suite.py``, never by hand) lists the problems; see
that script for the fields. :func:`build` turns one entry into a robot, a
:class:`tocopt.TimeOptimalProblem` and the knot bounds an independent method applies when
``limits`` is true. Only tocopt's public API is used.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import tocopt

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
PROBLEMS = HERE / "problems.json"
REFERENCE = HERE / "reference.json"
#: the holdout set (``make_suite.py --holdout``): problems no change is judged on first
HOLDOUT_PROBLEMS = HERE / "holdout" / "problems.json"
HOLDOUT_REFERENCE = HERE / "holdout" / "reference.json"


def add_set_options(ap) -> None:
    """The runners' choice of problem set: ``--holdout``, or ``--set DIR`` (a fresh draw)."""
    ap.add_argument("--holdout", action="store_true", help="the holdout set instead of the suite")
    ap.add_argument("--set", metavar="DIR", default=None,
                    help="the set in DIR (problems.json, reference.json) instead of the suite")


def problem_set(holdout: bool, where: str | Path | None = None) -> tuple[Path, Path]:
    """(problems.json, reference.json) of the suite, of the holdout set, or of the set in
    the folder ``where`` (``make_suite.py --holdout --seed S --out DIR``), which wins."""
    if where is not None:
        return Path(where) / "problems.json", Path(where) / "reference.json"
    return (HOLDOUT_PROBLEMS, HOLDOUT_REFERENCE) if holdout else (PROBLEMS, REFERENCE)


def load_problems(path: Path = PROBLEMS) -> list[dict]:
    return json.loads(Path(path).read_text())["problems"]


def load_reference(path: Path = REFERENCE) -> dict:
    """{problem id: record} of the best-known optima ({} before any is computed)."""
    path = Path(path)
    return json.loads(path.read_text()).get("problems", {}) if path.is_file() else {}


def torque_bounded(args) -> tuple[list[dict], dict]:
    """(problem entries, {id: reference record}) of the set that ``args`` chose
    (:func:`add_set_options`): those with a best-known t_f and without knot bounds
    (``limits``), and only the ids of ``args.only`` where that is given."""
    problems, reference = problem_set(args.holdout, args.set)
    ref = load_reference(reference)
    only = getattr(args, "only", None)
    specs = [s for s in load_problems(problems)
             if s["id"] in ref and not s.get("limits") and (only is None or s["id"] in only)]
    return specs, ref


def make_robot(spec: dict) -> tocopt.Robot:
    """The robot of one problem, with its model changes (friction, gravity) applied."""
    r = spec["robot"]
    kw = {"friction": spec.get("friction")}
    if spec.get("limits") and spec.get("position_limits_deg") is not None:
        kw["position_limits"] = tuple(np.deg2rad(np.asarray(b, dtype=float))
                                      for b in spec["position_limits_deg"])
    if "example_robot_data" in r:
        robot = tocopt.Robot.from_example_robot_data(r["example_robot_data"], **kw)
    else:
        robot = tocopt.Robot.from_urdf(ROOT / r["urdf"], **kw)
    if spec.get("gravity") is not None:
        import pinocchio as pin

        # a model change: the robot's Pinocchio model is the one its dynamics evaluate
        robot.model.gravity = pin.Motion(np.asarray(spec["gravity"], dtype=float), np.zeros(3))
    return robot


def knot_bounds(spec: dict, robot: tocopt.Robot):
    """(q_bounds, v_limit) for a problem with ``limits``: the URDF ranges (or the
    problem's ``position_limits_deg``) and the URDF speed limits; (None, None) without."""
    if not spec.get("limits"):
        return None, None
    if spec.get("position_limits_deg") is not None:
        lo, hi = (np.deg2rad(np.asarray(b, dtype=float)) for b in spec["position_limits_deg"])
    else:
        lo, hi = np.asarray(robot.position_lower), np.asarray(robot.position_upper)
    return (lo, hi), np.asarray(robot.model.velocityLimit, dtype=float)


def build(spec: dict):
    """(robot, problem, q_bounds, v_limit) for one entry of problems.json."""
    robot = make_robot(spec)
    # tocopt enforces the URDF's joint limits by default: a problem without ``limits``
    # is the torque-bounded one its reference solved
    problem = tocopt.TimeOptimalProblem(robot, spec["q0"], spec["qf"], N=int(spec["N"]),
                                        dt_bounds=tuple(spec["dt_bounds"]),
                                        state_limits=bool(spec.get("limits")))
    q_bounds, v_limit = knot_bounds(spec, robot)
    return robot, problem, q_bounds, v_limit


def write_json(path: Path, data) -> None:
    """Write ``data`` as JSON atomically (tocopt's writer: nothing half-written)."""
    from tocopt.io.atomic import atomic_write
    from tocopt.io.json_values import plain

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda fh: fh.write(json.dumps(plain(data, nonfinite_as_none=True), indent=1) + "\n"))
