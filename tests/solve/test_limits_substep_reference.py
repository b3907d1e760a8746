"""Joint-limit optima against an independent method holding the same bounds at the same samples.

tocopt holds the joint ranges and speed limits at every RK4 substep. The reference is
CasADi + IPOPT on tocopt's discrete problem (multiple shooting, same N, dt bounds, torque
bounds, RK4 with tocopt's substep count M at the optimum) with the same bounds on the
state after every RK4 substep, best of two starts: ``python benchmarks/ipopt_baseline.py
--limits --samples substeps`` writes it to ``benchmarks/results/limits_ipopt.json``
(cases ``<name>-substeps``). Against the knot-bounded IPOPT optimum (cases ``<name>``)
tocopt is slower by the time the substep bounds cost; against this one it must agree.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import tocopt

RESULTS = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "limits_ipopt.json"


def _ur5():
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])  # examples/ur5_move.py
    qf = q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
    return tocopt.TimeOptimalProblem(robot, q0, qf, N=10, dt_bounds=(0.005, 0.25))


def _panda():
    robot = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])  # benchmarks/limits.py
    qf = np.array([1.0, 0.3, 0.2, -1.5, 0.3, 2.4, 0.5])
    return tocopt.TimeOptimalProblem(robot, q0, qf, N=20, dt_bounds=(0.005, 0.25))


CASES = {"ur5": _ur5, "panda": _panda}


def _record(name, problem):
    rec = json.loads(RESULTS.read_text())["cases"][f"{name}-substeps"]
    robot = problem.robot
    # the recorded optimum is of this very problem, bounded at the substeps
    assert rec["samples"] == "substeps"
    # IPOPT converged (the Panda's limited-memory re-solve to its acceptable level, 1e-6)
    assert rec["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # and its motion keeps the bounds between the substeps too (DOP853, 20 per interval)
    assert max(rec["dop853"]["range_violation_rad"]) <= 1e-4
    assert max(rec["dop853"]["peak_speed_over_limit"]) <= 1 + 1e-3
    assert rec["N"] == problem.N
    np.testing.assert_allclose(rec["dt_bounds"], problem.dt_bounds, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["friction"], robot.friction, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["q0"], problem.x0[: problem.m], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["qf"], problem.xf[: problem.m], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["q_lower"], robot.position_lower, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["q_upper"], robot.position_upper, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rec["v_limit"], robot.velocity_limit, rtol=0, atol=1e-15)
    return rec


@pytest.mark.parametrize("name", sorted(CASES))
def test_tf_matches_ipopt_with_the_bounds_at_every_substep(name):
    problem = CASES[name]()
    rec = _record(name, problem)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=400))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    # the same discrete problem: IPOPT's M is tocopt's rule at tocopt's dt
    assert rec["M"] == problem.substeps(sol.dt)
    assert sol.t_final == pytest.approx(rec["t_final"], rel=1e-3)
    # and the knot-bounded optimum is no slower than either (fewer constraints)
    knots = json.loads(RESULTS.read_text())["cases"][name]["t_final"]
    assert knots <= rec["t_final"] * (1 + 1e-6)
