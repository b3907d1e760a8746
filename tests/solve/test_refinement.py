"""Integrator refinement inside a solve, and the stopping settings that govern it.

The MK2 with a coarse RK4 substep (``step_rate = 1.5``: h lambda three times the
default) meets the tolerance with its fixed-step map while the DOP853 final state is off
by more than half of it: the solver must halve the substep and still converge, with the
finer integrator in ``Solution.problem``. With ``max_refinements = 0`` it must keep the
integrator and report a status its re-simulated final state bears out. Both are held to
an independent DOP853 integration straight from Pinocchio (``_status_check``).
"""

import numpy as np
import pytest

import tocopt
from tocopt.model.integration import Integrator
from _status_check import assert_status_consistent, resimulated_error

COARSE = Integrator(step_rate=1.5, max_substep=0.01)


@pytest.fixture(scope="module")
def coarse(mk2):
    return tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=20,
                                     integrator=COARSE)


def test_coarse_substep_is_refined_and_converges(coarse):
    settings = tocopt.SolverSettings()
    sol = tocopt.solve(coarse, settings)
    assert sol.status is tocopt.Status.CONVERGED
    # halved (step_rate and max_substep alike), at most max_refinements times
    ratio = sol.problem.integrator.step_rate / COARSE.step_rate
    assert ratio in (0.5, 0.25, 0.125)
    assert sol.problem.integrator.max_substep == pytest.approx(COARSE.max_substep * ratio)
    assert coarse.integrator == COARSE  # the caller's problem is left alone
    pos, vel, _ = resimulated_error(sol.problem, sol)
    assert pos <= 1e-4 and vel <= 1e-4
    # the fixed-step map of the returned problem is the one the solution was found on
    np.testing.assert_array_equal(sol.problem.rollout(sol.controls, sol.dt), sol.states)


def test_no_refinement_allowed_keeps_the_integrator(coarse):
    settings = tocopt.SolverSettings(stopping=tocopt.StoppingSettings(max_refinements=0),
                                     max_iterations=150)
    sol = tocopt.solve(coarse, settings)
    assert sol.problem.integrator == COARSE
    # the integration error, which no weight can reduce, keeps the DOP853 final state
    # above tolerance: the continuation runs to its largest weight and gives up
    assert sol.status is tocopt.Status.STALLED
    assert "largest penalty weight" in sol.message
    assert_status_consistent(coarse, sol, settings)
