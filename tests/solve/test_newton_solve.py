"""The Newton step on the Lagrangian in whole solves (tocopt.solver.steps.newton).

- A random MK2 move of the benchmark suite (``mk2-random-03``) on which Gauss-Newton
  steps are cut to alpha ~ 0.005 for hundreds of iterations: its best-known t_f comes
  from CasADi + IPOPT (``benchmarks/suite/reference.json``, best of four starts), an
  independent method. With the Newton step the default solve converges to it; without
  (``newton_wait = 0``) the same budget ends at the iteration limit.
- A random UR5 move of the suite (``ur5-random-04``) where the whole Newton step misses
  the goal by x_N's second-order term and the penalty rejects it (the Maratos effect):
  with its second-order correction the step lands and the solve reaches the IPOPT
  optimum in far fewer iterations than with halved steps.
- The MK2 paper move without friction (``mk2-nofriction``), where the goal is met while
  the Newton step holds bound variables that should leave their bounds: released by
  their multipliers' sign, the solve converges to a point whose first-order conditions
  hold on the problem's own S.
- A random chain of the suite (``chain-09``) whose residual hovers just outside the
  Newton step's reach for hundreds of iterations: after ``NEWTON_FAR_AFTER`` iterations
  the step is tried there too, and the solve converges well inside the budget that it
  exhausts without.
- The UR5 move with its URDF joint limits, where the step carries the constraint rows:
  against CasADi + IPOPT with the same bounds at every RK4 substep
  (``benchmarks/results/limits_ipopt.json``, case ``ur5-substeps``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import tocopt
from tocopt.solver.settings import GaussNewtonSettings

from fixtures import ROOT, resimulated_error

pytestmark = pytest.mark.slow

SUITE = ROOT / "benchmarks" / "suite"


def _suite_move(pid: str):
    """The suite's move ``pid`` (read from its data, benchmarks/suite/problems.json) as a
    torque-bounded problem, and its best-known t_f (reference.json)."""
    spec = next(p for p in json.loads((SUITE / "problems.json").read_text())["problems"]
                if p["id"] == pid)
    assert spec.get("gravity") is None and not spec.get("limits")  # the kind of move read here
    r, friction = spec["robot"], spec.get("friction")
    robot = (tocopt.Robot.from_example_robot_data(r["example_robot_data"], friction=friction)
             if "example_robot_data" in r else tocopt.Robot.from_urdf(ROOT / r["urdf"],
                                                                      friction=friction))
    problem = tocopt.TimeOptimalProblem(robot, spec["q0"], spec["qf"], N=int(spec["N"]),
                                        dt_bounds=tuple(spec["dt_bounds"]), state_limits=False)
    best = json.loads((SUITE / "reference.json").read_text())
    best = best.get("problems", best)[pid]["t_final"]
    return problem, best


@pytest.fixture(scope="module")
def move():
    return _suite_move("mk2-random-03")


def test_newton_steps_take_a_creeping_move_to_the_independent_optimum(move):
    problem, best = move
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=150))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert "NT" in {r.method for r in sol.history}
    assert abs(sol.t_final / best - 1) < 1e-3
    ep, ev = resimulated_error(sol)
    assert ep <= 1e-4 and ev <= 1e-4  # the default tolerances

    off = tocopt.solve(problem, tocopt.SolverSettings(
        max_iterations=150, gauss_newton=GaussNewtonSettings(newton_wait=0)))
    assert off.status is tocopt.Status.MAX_ITERATIONS
    assert "NT" not in {r.method for r in off.history}


def test_newton_steps_are_tried_where_the_cut_alphas_alternate():
    """``mk2-random-05``: from about iteration 27 the goal is met within its tolerance
    and the Gauss-Newton line search, starting from twice the last alpha, accepts 0.06,
    0.11, 0.06, ...; with the cut at 0.1 two in a row below it came only at iteration 51.
    At the default cut the Newton step comes as soon as the steps are cut, at the same
    optimum: IPOPT's, to the suite's 0.1 %, the final state checked by DOP853."""
    problem, best = _suite_move("mk2-random-05")
    sol = tocopt.solve(problem)
    late = tocopt.solve(problem, tocopt.SolverSettings(
        gauss_newton=GaussNewtonSettings(newton_cut=0.1)))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert late.status is tocopt.Status.CONVERGED, late.message
    assert abs(sol.t_final / best - 1) < 1e-3
    ep, ev = resimulated_error(sol)
    assert ep <= 1e-4 and ev <= 1e-4
    assert sol.t_final == pytest.approx(late.t_final, rel=1e-5)
    assert sol.iterations <= 0.75 * late.iterations
    # with the cut at 0.1 the creep is there: Gauss-Newton steps cut below alpha 0.3
    # with the goal already met, before the first Newton step
    first_nt = next(r.iteration for r in late.history if r.method == "NT")
    creep = [r for r in late.history[:first_nt - 1]
             if r.method == "GN" and r.alpha < 0.3 and r.residual <= 1e-4]
    assert len(creep) >= 10


def test_the_corrected_newton_step_lands_where_halved_steps_creep():
    problem, best = _suite_move("ur5-random-04")
    sol = tocopt.solve(problem)
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert abs(sol.t_final / best - 1) < 1e-3  # the IPOPT optimum, to the suite's 0.1 %
    ep, ev = resimulated_error(sol)
    assert ep <= 1e-4 and ev <= 1e-4
    # the stage ends on a whole Newton step that met the goal
    last = sol.history[-1]
    assert last.method == "NT" and last.alpha == 1.0 and last.residual <= 1e-4

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tocopt.solver.loop, "NEWTON_CORRECTION", False)
        halved = tocopt.solve(problem)
    assert halved.status is tocopt.Status.CONVERGED
    cut = [r.alpha for r in halved.history if r.method == "NT"]
    assert len(cut) > 10 and np.median(cut) < 1.0  # kept only halved, again and again
    assert sol.iterations < 0.6 * halved.iterations


def test_newton_steps_with_joint_limit_rows_reach_the_independent_optimum():
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])  # examples/ur5_move.py
    problem = tocopt.TimeOptimalProblem(robot, q0, q0 + [1.0, -0.8, 0.8, 0.0, 0.0, 0.0], N=10,
                                        dt_bounds=(0.005, 0.25))
    rec = json.loads((ROOT / "benchmarks" / "results" / "limits_ipopt.json").read_text())
    rec = rec["cases"]["ur5-substeps"]
    assert rec["status"] == "Solve_Succeeded" and rec["N"] == problem.N
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=65))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    assert "NT" in {r.method for r in sol.history}
    assert sol.limits.within
    assert sol.t_final == pytest.approx(rec["t_final"], rel=1e-3)

    off = tocopt.solve(problem, tocopt.SolverSettings(
        max_iterations=65, gauss_newton=GaussNewtonSettings(newton_wait=0)))
    assert off.status is tocopt.Status.MAX_ITERATIONS


def _local_optimum(pid: str, max_iterations: int, above: float):
    """Solve a suite move with the default settings but the ``bang-bang`` restart alone
    within ``max_iterations``: it must converge, DOP853 must confirm its final state, and
    its t_f must lie above the best-known (IPOPT's best of four starts) by less than the
    share ``above``: a local optimum. The paper start's own run is what these tests
    follow; the default's second restart (``projected``, from the goal) takes both moves
    elsewhere (``mk2-nofriction`` +1.10 % in 76 iterations, ``chain-09`` +2.26 %)."""
    problem, best = _suite_move(pid)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=max_iterations,
                                                      restarts=("bang-bang",)))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    ep, ev = resimulated_error(sol)
    assert ep <= 1e-4 and ev <= 1e-4
    assert best < sol.t_final < (1.0 + above) * best
    return problem, sol


def _first_order_conditions(problem, sol) -> tuple[float, np.ndarray]:
    """At the answer, from the problem's own S: the largest Lagrangian gradient on the
    free variables (in units of N) and the bound variables whose multiplier has the
    wrong sign by more than 1e-4 N."""
    from tocopt.solver.steps.newton import free_variables, released_variables, terminal_multipliers

    p = np.concatenate((sol.controls.ravel(), [sol.dt]))
    lo = np.concatenate((np.tile(problem.u_lower, problem.N), [problem.dt_bounds[0]]))
    hi = np.concatenate((np.tile(problem.u_upper, problem.N), [problem.dt_bounds[1]]))
    S = sol.problem.final_state_jacobian(sol.controls, sol.dt)[1]
    free = free_variables(p, lo, hi, 1e-6)
    gradient = S.T @ terminal_multipliers(S, problem.N, free)
    gradient[-1] += problem.N
    return (float(np.abs(gradient[free]).max()) / problem.N,
            released_variables(p, lo, hi, free, gradient, 1e-4 * problem.N))


def test_bound_variables_released_by_their_multipliers_end_a_stalled_move():
    # mk2-nofriction met its goal, then crept for 210 Gauss-Newton iterations (alpha
    # ~1e-4) to a `stalled` end while the Newton step held its bound variables fixed; with
    # the release (the default) it converges, at a local optimum 1.0 % above IPOPT's best
    problem, sol = _local_optimum("mk2-nofriction", 300, 0.011)
    # measured: 1e-8 N and no wrong sign; the creeping end without the release (300
    # iterations) had 3e-5 N and six joint-1 torques held at a bound against 743 N
    stationarity, wrong_sign = _first_order_conditions(problem, sol)
    assert stationarity < 1e-6 and wrong_sign.size == 0


def test_a_start_creeping_outside_the_reach_gets_the_newton_step_after_far_after():
    # chain-09's residual hovers at 1.0-1.1e-2, just outside the Newton step's reach
    # (1e-2), for some 300 iterations: without the far tries it converged at 475-500
    # iterations or hit the limit in every run measured; with them (after 100
    # iterations) it converges in about 120, at a local optimum 0.85 % above IPOPT's best
    problem, sol = _local_optimum("chain-09", 250, 0.01)
    stationarity, wrong_sign = _first_order_conditions(problem, sol)
    assert stationarity < 1e-6 and wrong_sign.size == 0
    # a Newton step kept from a point outside the reach (measured: from 3.6e-2 to 7.9e-3)
    H = sol.history
    assert any(b.method == "NT" and a.residual > 1e-2 for a, b in zip(H, H[1:]))

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tocopt.solver.loop, "NEWTON_FAR_AFTER", None)
        off = tocopt.solve(problem, tocopt.SolverSettings(
            max_iterations=250, restarts=("bang-bang",)))
    assert off.status is tocopt.Status.MAX_ITERATIONS


def test_a_newton_step_rejected_on_a_flat_null_space_is_retried_in_smaller_boxes():
    # a planar three-link move without friction from a fresh draw (make_suite.py
    # --holdout --seed 2031, holdout-planar3-nofriction-01): the paper start is within
    # reach by iteration 31, then the Lagrangian's Hessian is flat on the free set's
    # null space, each Newton step moves the torques by 13-25 N m for ~1e-6 s and is
    # rejected at every halving, and the Gauss-Newton steps creep to the iteration limit.
    # In smaller boxes (NEWTON_BOX_RETRIES) the Newton steps land: measured 40 iterations
    robot = tocopt.Robot.from_urdf(SUITE / "robots" / "planar3.urdf", friction=0.0)
    problem = tocopt.TimeOptimalProblem(robot, [-1.9254, -0.4215, 0.2322],
                                        [-2.4, 0.6993, -1.3829], N=16,
                                        dt_bounds=(0.005, 0.25), state_limits=False)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=150))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    ep, ev = resimulated_error(sol)
    assert ep <= 1e-4 and ev <= 1e-4
    stationarity, wrong_sign = _first_order_conditions(problem, sol)
    assert stationarity < 1e-6 and wrong_sign.size == 0
    # a local optimum: IPOPT's best of four starts on this move (make_reference.py) is
    # 0.130971 s, which the random:1 and bang-bang starts reach from another basin
    assert 0.13097 < sol.t_final < 1.05 * 0.13097

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tocopt.solver.loop, "NEWTON_BOX_RETRIES", 0)
        off = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=150))
    assert off.status is tocopt.Status.MAX_ITERATIONS
