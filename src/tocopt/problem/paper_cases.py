"""The example cases of section 4 of the paper, in machine-readable form.

``EXAMPLES`` maps a case name to the robot's URDF (one of the robots tocopt ships:
:mod:`tocopt.model.catalog`), the rest-to-rest start and goal configurations [deg], the
number of control intervals N and the bounds on the interval width dt [s]. :func:`example_problem` turns a
case into a :class:`tocopt.TimeOptimalProblem`.

- ``"mk2"``: the 5-DOF Eshed MK2 of Tables 1-3 (readings in ``robots/mk2.urdf``), from
  q = 0 to (90, -90, 90, 0, 0) deg, N = 20, dt in [0.005, 0.25] s. Paper: t_f = 0.56 s.
- ``"mk2-narrow"``: the same with the paper's narrow dt bounds [0.0275, 0.0285] s (its
  4-minute run).
- ``"2dof"``: a planar two-link arm (``robots/two_link.urdf``; the paper does not print
  its 2-DOF parameters, the URDF documents the stand-in), from (0, 0) to (90, 0) deg,
  N = 20, dt in [0.005, 0.15] s (the paper's bounds). Paper: t_f = 0.389 s.
- ``"2dof-narrow"``: the same with the paper's narrow dt bounds [0.0385, 0.04] s (its
  32-second run). These bounds were chosen for the paper's arm: on the stand-in arm
  (t_f ~ 0.41 s, dt ~ 0.0205 s) the goal is reached only with dt > 0.0385 s, i.e. with
  t_f >= 0.77 s, so this case measures the cost of the solve, not a minimum time.

``paper`` gives the figures the paper reports for each case (None where it reports none).
"""

from __future__ import annotations

import numpy as np

from tocopt.model.catalog import ROBOTS, ROBOTS_DIR, robot_file

__all__ = ["EXAMPLES", "ROBOTS", "ROBOTS_DIR", "example_problem", "example_robot", "robot_file"]

EXAMPLES: dict[str, dict] = {
    "mk2": dict(
        urdf="mk2.urdf",
        q0_deg=(0.0, 0.0, 0.0, 0.0, 0.0),
        qf_deg=(90.0, -90.0, 90.0, 0.0, 0.0),
        N=20,
        dt_bounds=(0.005, 0.25),
        paper=dict(t_final=0.56, dt=0.028, wall_time=21 * 60.0),
        description="Eshed MK2, 5-DOF, gravity and viscous friction (paper section 4)",
    ),
    "mk2-narrow": dict(
        urdf="mk2.urdf",
        q0_deg=(0.0, 0.0, 0.0, 0.0, 0.0),
        qf_deg=(90.0, -90.0, 90.0, 0.0, 0.0),
        N=20,
        dt_bounds=(0.0275, 0.0285),
        paper=dict(t_final=None, dt=None, wall_time=4 * 60.0),
        description="Eshed MK2 with the paper's narrow dt bounds [0.0275, 0.0285] s",
    ),
    "2dof": dict(
        urdf="two_link.urdf",
        q0_deg=(0.0, 0.0),
        qf_deg=(90.0, 0.0),
        N=20,
        dt_bounds=(0.005, 0.15),
        paper=dict(t_final=0.389, dt=None, wall_time=None),
        description="planar two-link arm, horizontal plane (paper section 4, 2-DOF)",
    ),
    "2dof-narrow": dict(
        urdf="two_link.urdf",
        q0_deg=(0.0, 0.0),
        qf_deg=(90.0, 0.0),
        N=20,
        dt_bounds=(0.0385, 0.04),
        paper=dict(t_final=None, dt=None, wall_time=32.0),
        description="planar two-link arm with the paper's narrow dt bounds [0.0385, 0.04] s",
    ),
}


def _case(name: str) -> dict:
    from tocopt.errors import InputError

    try:
        return EXAMPLES[name]
    except KeyError:
        raise InputError(f"unknown example {name!r}; choose one of {sorted(EXAMPLES)}") from None


def example_robot(name: str):
    """The :class:`tocopt.Robot` of example ``name``."""
    from tocopt.model.robot import Robot

    return Robot.from_urdf(robot_file(_case(name)["urdf"]))


def example_problem(name: str, N: int | None = None, dt_bounds=None, robot=None):
    """The :class:`tocopt.TimeOptimalProblem` of example ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`EXAMPLES`.
    N : int, optional
        Number of control intervals; default the case's (20).
    dt_bounds : (float, float), optional
        Bounds on the interval width [s]; default the case's.
    robot : tocopt.Robot, optional
        A robot already loaded from the case's URDF (saves reloading it).
    """
    from tocopt.problem.time_optimal import TimeOptimalProblem

    case = _case(name)
    if robot is None:
        robot = example_robot(name)
    return TimeOptimalProblem(
        robot,
        np.radians(case["q0_deg"]),
        np.radians(case["qf_deg"]),
        N=case["N"] if N is None else N,
        dt_bounds=case["dt_bounds"] if dt_bounds is None else dt_bounds,
    )
