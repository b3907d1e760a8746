"""Several starts: the best converged one is kept and every start is reported.

The case: a frictionless planar two-link arm moving from rest at (0, 0) to rest at
qf = (1.459, 1.421) rad (a seeded goal). From the paper's start (u = 0, dt = dt_min) the
solver converges to a local optimum (0.4522 s) 9.6 % slower than the one the seeded
random start reaches (0.4127 s). Both are checked with SLSQP on the same
discrete problem with the terminal state as a hard equality (tests/_reference.py): from
each tocopt answer SLSQP stays at it (both are local optima of the exact problem, not
artefacts of the penalty), and from the cubic-path start it finds the faster one.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.multistart import starts
from tocopt.problem.paper_cases import ROBOTS_DIR

from _reference import direct_min_time
from fixtures import ROOT


@pytest.fixture(scope="module")
def problem():
    arm = tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)
    # a frictionless move on which the paper start converges 9.6 % above the optimum
    # (of 18 seeded moves, 3 are such; the default's Newton steps took the earlier case,
    # seed 12's fifth move, to the better optimum from the paper start as well)
    qf = np.random.default_rng(13).uniform(-2.0, 2.0, size=2)
    return tocopt.TimeOptimalProblem(arm, [0, 0], qf, N=20, dt_bounds=(0.005, 0.15))


@pytest.fixture(scope="module")
def paper_solution(problem):
    return tocopt.solve(problem)


@pytest.fixture(scope="module")
def portfolio(problem):
    return tocopt.solve(problem, starts=("paper", "random:1"))


def test_the_paper_start_ends_at_a_worse_local_optimum(problem, paper_solution):
    assert paper_solution.converged
    assert paper_solution.starts == ()  # a single start reports nothing extra
    ref = direct_min_time(problem, paper_solution.controls, paper_solution.dt)
    assert ref.constraint_violation < 1e-8
    # SLSQP started at it stays there: a local optimum of the exact problem too
    assert ref.t_final == pytest.approx(paper_solution.t_final, rel=1e-3)


def test_the_portfolio_finds_the_better_optimum(problem, paper_solution, portfolio):
    assert portfolio.converged
    independent = direct_min_time(problem, *starts.interpolated_start(problem))
    assert independent.constraint_violation < 1e-8
    # the better optimum: SLSQP's from an independent start, to 1e-4 relative (the
    # penalty leaves a residual within 1e-4 rad, which may put tocopt just below it)
    assert portfolio.t_final == pytest.approx(independent.t_final, rel=1e-4)
    assert paper_solution.t_final > 1.05 * portfolio.t_final
    polished = direct_min_time(problem, portfolio.controls, portfolio.dt)
    assert polished.t_final == pytest.approx(portfolio.t_final, rel=1e-4)


def test_the_portfolio_reports_every_start(paper_solution, portfolio):
    assert portfolio.starts_run == 2
    names = [r.name for r in portfolio.starts]
    assert names == ["paper", "random:1"]
    assert all(r.converged for r in portfolio.starts)
    # the paper start's record is that solve's outcome
    assert portfolio.starts[0].t_final == pytest.approx(paper_solution.t_final, rel=1e-12)
    optima = portfolio.local_optima
    assert len(optima) == 2
    assert optima[0] == pytest.approx(portfolio.t_final, rel=1e-12)
    assert optima[1] == pytest.approx(paper_solution.t_final, rel=1e-12)
    assert portfolio.starts_agreed == 1
    assert portfolio.initial_guess["start"] == "random:1"
    assert portfolio.iterations == portfolio.starts[1].iterations == len(portfolio.history)
    assert portfolio.wall_time >= sum(r.wall_time for r in portfolio.starts)
    text = portfolio.summary()
    assert (f"best of 2 starts; 2 distinct local optima: {optima[0]:.4f} s, "
            f"{optima[1]:.4f} s") in text
    assert "1 of 2 starts agree on the best (kept: random:1)" in text


def test_a_lone_start_s_summary_says_its_optimum_is_local(paper_solution, portfolio):
    # the paper start alone converges 9.6 % above what a second start finds (above):
    # its summary must not read as the optimum
    assert paper_solution.converged and not paper_solution.starts
    assert "a local optimum of one start" in paper_solution.summary()
    assert "a local optimum of one start" not in portfolio.summary()


def test_the_report_survives_save_and_load(portfolio, tmp_path):
    path = portfolio.save(tmp_path / "result.json")
    back = tocopt.load(path)
    assert back.starts == portfolio.starts
    assert back.local_optima == portfolio.local_optima
    assert back.starts_agreed == 1
    assert back.initial_guess["start"] == "random:1"
    assert back.summary() == portfolio.summary()


def test_starts_from_the_settings_and_a_given_guess(problem, paper_solution):
    sol = tocopt.solve(problem, tocopt.SolverSettings(starts=("paper", "bang-bang")),
                       initial_guess=paper_solution)
    # the given guess runs in place of the paper start
    assert [r.name for r in sol.starts] == ["given", "bang-bang"]
    assert sol.starts[0].t_final == pytest.approx(paper_solution.t_final, rel=1e-6)
    assert sol.t_final <= min(r.t_final for r in sol.starts if r.converged) * (1 + 1e-12)


def test_bad_starts_are_refused_before_any_work(problem):
    with pytest.raises(tocopt.InputError, match="unknown start"):
        tocopt.solve(problem, starts=("paper", "interpolate"))
    with pytest.raises(tocopt.InputError, match="starts must be"):
        tocopt.solve(problem, starts=0)


def test_a_second_start_finds_the_better_optimum_of_a_quick_solve():
    # the suite's frictionless horizontal two-link move `two-link-nofriction-01`: the
    # paper's start converges in ~15 iterations at a local optimum 5.9 % slower than the
    # best-known t_f (CasADi + IPOPT, best of four starts, benchmarks/suite/reference.json);
    # with two starts (paper, bang-bang) the better optimum is kept
    import sys

    suite_dir = ROOT / "benchmarks" / "suite"
    sys.path.insert(0, str(suite_dir))
    try:
        from suite import build, load_problems, load_reference
    finally:
        sys.path.remove(str(suite_dir))
    spec = next(s for s in load_problems() if s["id"] == "two-link-nofriction-01")
    move, best = build(spec)[1], load_reference()[spec["id"]]["t_final"]

    sol = tocopt.solve(move, tocopt.SolverSettings(starts=2))
    assert sol.converged
    assert [r.name for r in sol.starts] == ["paper", "bang-bang"]
    assert sol.initial_guess["start"] == "bang-bang"
    assert sol.t_final == pytest.approx(best, rel=1e-3)
    # independently: SLSQP on the same discrete problem, started at the answer, stays
    ref = direct_min_time(move, sol.controls, sol.dt)
    assert ref.constraint_violation < 1e-8
    assert ref.t_final == pytest.approx(sol.t_final, rel=1e-3)

    alone = tocopt.solve(move)  # the default: one start
    assert alone.converged and alone.starts == ()
    assert alone.t_final > 1.05 * best
    paper_record = sol.starts[0]
    assert paper_record.t_final == pytest.approx(alone.t_final, rel=1e-6)
