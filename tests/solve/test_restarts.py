"""A start that stays far from the goal is abandoned for another one.

The case: the benchmark suite's `panda-random-03` (the Panda, friction 0.1, a seeded
random move; `benchmarks/suite/problems.json`). From the paper's start (u = 0,
dt = dt_min) the final state is still 1.8e-2 from the goal after 100 iterations, and the
solve then ends 0.3 % above the best-known t_f (a local optimum, or the iteration limit
where its Newton steps are only kept halved). That t_f,
0.182877 s, is CasADi + IPOPT's, best of four starts none of which is tocopt's answer
(`benchmarks/suite/reference.json`, written by `make_reference.py`).

Restarts are made only on problems without path constraints (the start generators
ignore them). The resumption of an abandoned start is checked on a frictionless planar
two-link move, with SLSQP on the same discrete problem (the terminal state a hard
equality, tests/_reference.py) as the independent optimum.
"""

from __future__ import annotations

import json
import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import ROBOTS_DIR

from _reference import direct_min_time
from _status_check import dop853_final_state
from fixtures import ROOT

SUITE = ROOT / "benchmarks" / "suite"


def _suite_problem(pid: str):
    spec = next(p for p in json.loads((SUITE / "problems.json").read_text())["problems"]
                if p["id"] == pid)
    robot = tocopt.Robot.from_example_robot_data(spec["robot"]["example_robot_data"],
                                                 friction=spec["friction"])
    problem = tocopt.TimeOptimalProblem(robot, spec["q0"], spec["qf"], N=spec["N"],
                                        dt_bounds=tuple(spec["dt_bounds"]),
                                        state_limits=False)
    best = json.loads((SUITE / "reference.json").read_text())["problems"][pid]["t_final"]
    return problem, best


@pytest.fixture(scope="module")
def panda_move():
    return _suite_problem("panda-random-03")


@pytest.fixture(scope="module")
def restarted(panda_move):
    return tocopt.solve(panda_move[0])


def test_the_paper_start_is_abandoned_and_the_restart_reaches_the_optimum(panda_move, restarted):
    problem, best = panda_move
    sol = restarted
    assert sol.converged
    # the best-known optimum, to 0.1 % (below it counts as reaching it)
    assert sol.t_final <= best * (1 + 1e-3)
    assert sol.t_final >= best * (1 - 1e-2)
    # the final state by an integrator of its own (DOP853 on Pinocchio's ABA)
    xN = dop853_final_state(problem.robot, problem.x0, sol.controls, sol.dt)
    assert np.max(np.abs(xN - problem.xf)) <= 1e-4
    first, second = sol.starts
    assert (first.name, first.abandoned, first.status) == ("paper", True, tocopt.Status.STALLED)
    assert first.iterations == tocopt.SolverSettings().abandon_after
    assert (second.name, second.abandoned, second.converged) == ("bang-bang", False, True)
    assert sol.initial_guess["start"] == "bang-bang"
    assert sol.iterations == second.iterations == len(sol.history)
    assert "paper abandoned far from the goal after 100 iterations" in sol.summary()


def test_without_abandoning_the_paper_start_does_not_get_there(panda_move, restarted):
    problem, best = panda_move
    budget = restarted.starts[0].iterations + restarted.starts[1].iterations + 20
    plain = tocopt.solve(problem, tocopt.SolverSettings(abandon_after=0,
                                                        max_iterations=budget))
    # the paper start alone ends above the optimum: at a local optimum 0.3 % high once it
    # comes near the goal after iteration 100, or at the iteration limit
    assert plain.status in (tocopt.Status.CONVERGED, tocopt.Status.MAX_ITERATIONS)
    assert plain.starts == ()
    assert plain.t_final > best * (1 + 1e-3)


@pytest.fixture(scope="module")
def two_link():
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    # torque bounds only: on a problem with path constraints no restart is made
    return tocopt.TimeOptimalProblem(arm, [0, 0], [1.0, -0.5], N=20, dt_bounds=(0.005, 0.15),
                                     state_limits=False)


def test_when_every_start_is_abandoned_the_nearest_is_resumed(two_link, monkeypatch):
    # abandoned after 2 iterations, both starts are still far from the goal there; only
    # the nearest is resumed (RESUME_BELOW = 0: not the other after it converged)
    monkeypatch.setattr(tocopt.multistart.portfolio, "RESUME_BELOW", 0.0)
    settings = tocopt.SolverSettings(abandon_after=2, restarts=("random:1",))
    sol = tocopt.solve(two_link, settings)
    assert sol.converged
    assert [r.name for r in sol.starts] == ["paper", "random:1"]
    gone = [r for r in sol.starts if r.abandoned]
    kept = [r for r in sol.starts if not r.abandoned]
    assert len(gone) == 1 and gone[0].iterations == 2 and gone[0].status is tocopt.Status.STALLED
    # the resumed start goes on counting from its abandoned iterate
    assert len(kept) == 1 and kept[0].converged and kept[0].iterations == sol.iterations
    assert [r.iteration for r in sol.history] == list(range(1, sol.iterations + 1))
    assert sol.initial_guess["start"] == kept[0].name
    # a local optimum of the exact problem: SLSQP started from it stays there
    ref = direct_min_time(two_link, sol.controls, sol.dt)
    assert ref.constraint_violation < 1e-8
    assert ref.t_final == pytest.approx(sol.t_final, rel=1e-3)


def test_a_lone_start_is_never_abandoned(two_link):
    sol = tocopt.solve(two_link, tocopt.SolverSettings(abandon_after=2, restarts=()))
    assert sol.converged and sol.starts == ()
    assert sol.iterations > 2


def test_no_restart_where_path_constraints_hold():
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    held = tocopt.TimeOptimalProblem(arm, [0, 0], [1.0, -0.5], N=20, dt_bounds=(0.005, 0.15))
    assert held.constraints()
    sol = tocopt.solve(held, tocopt.SolverSettings(abandon_after=2))
    assert sol.starts == () and sol.iterations > 2


@pytest.fixture(scope="module")
def two_optima():
    # the frictionless two-link move of tests/solve/test_portfolio.py: the paper start
    # converges at 0.4522 s, the random:1 start at 0.4127 s (SLSQP's optimum there)
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    qf = np.random.default_rng(13).uniform(-2.0, 2.0, size=2)
    return tocopt.TimeOptimalProblem(arm, [0, 0], qf, N=20, dt_bounds=(0.005, 0.15),
                                     state_limits=False)


def test_a_resumed_start_goes_on_exactly_where_it_was_abandoned(two_optima):
    # both starts abandoned after 5 iterations, both resumed (see the next test)
    sol = tocopt.solve(two_optima, tocopt.SolverSettings(abandon_after=5,
                                                         restarts=("random:1",)))
    assert sol.initial_guess["start"] == "random:1"
    # the same start run without a stop: the same iterates, iteration by iteration
    alone = tocopt.solve(two_optima, tocopt.SolverSettings(starts=("random:1",)))
    assert alone.starts == () and alone.converged
    assert sol.iterations == alone.iterations
    assert [r.method for r in sol.history] == [r.method for r in alone.history]
    np.testing.assert_allclose([r.J for r in sol.history], [r.J for r in alone.history],
                               rtol=1e-9)
    assert sol.t_final == pytest.approx(alone.t_final, rel=1e-12)


def test_an_abandoned_start_well_under_the_converged_t_f_is_resumed(two_optima):
    settings = tocopt.SolverSettings(abandon_after=5, restarts=("random:1",))
    sol = tocopt.solve(two_optima, settings)
    # random:1 was abandoned at t_f 0.20 s, under the paper start's converged 0.4522 s
    assert [(r.name, r.converged, r.abandoned) for r in sol.starts] == [
        ("paper", True, False), ("random:1", True, False)]
    independent = direct_min_time(two_optima, *tocopt.multistart.starts.interpolated_start(two_optima))
    assert independent.constraint_violation < 1e-8
    assert sol.t_final == pytest.approx(independent.t_final, rel=1e-4)
    paper = next(r for r in sol.starts if r.name == "paper")
    assert paper.t_final > 1.05 * independent.t_final
    # RESUME_BELOW = 0: the converged paper start ends it, the better optimum is not found
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tocopt.multistart.portfolio, "RESUME_BELOW", 0.0)
        only = tocopt.solve(two_optima, tocopt.SolverSettings(
            abandon_after=5, restarts=("random:1",)))
    assert [(r.name, r.abandoned) for r in only.starts] == [("paper", False),
                                                           ("random:1", True)]
    assert only.t_final == pytest.approx(paper.t_final, rel=1e-9)


@pytest.mark.parametrize("pid", ["ur5-random-01", "ur5-random-03"])
def test_from_the_projected_start_restored_newton_steps_reach_the_optimum(pid):
    """UR5 moves from the projected start (the interpolated start moved onto the goal at
    its dt): every rejected Newton trial is restored onto the goal
    (``tocopt.solver.steps.newton.NEWTON_RESTORATION``) and the move converges within 0.1 % of
    CasADi + IPOPT's best-known t_f. Without the restoration the penalty rejects every
    useful step from there: the same 100 iterations end well above it. On
    ``ur5-random-03`` a restored whole Newton step lands on the goal at 0.2051 s
    (+11.5 %), where the optimality QP finds no decrease but SLSQP started there goes on
    to 0.1839 s: a run from the goal does not end its stage on such a landing, and goes
    on to the optimum."""
    problem, best = _suite_problem(pid)
    sol = tocopt.solve(problem, starts=("projected",))
    assert sol.converged and sol.iterations <= 150
    U0, dt0 = tocopt.multistart.starts.make_start(problem, "projected")
    np.testing.assert_array_equal(sol.initial_guess["controls"], U0)
    assert sol.initial_guess["dt"] == dt0
    assert best * (1 - 1e-2) <= sol.t_final <= best * (1 + 1e-3)
    assert "NT" in {r.method for r in sol.history}
    xN = dop853_final_state(problem.robot, problem.x0, sol.controls, sol.dt)
    assert np.max(np.abs(xN - problem.xf)) <= 1e-4
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tocopt.solver.loop, "NEWTON_RESTORATION", 0)
        plain = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=100),
                             starts=("projected",))
    assert plain.status is tocopt.Status.MAX_ITERATIONS
    assert plain.t_final > best * 1.02
