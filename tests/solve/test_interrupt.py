"""Ctrl-C during ``tocopt.solve`` (a KeyboardInterrupt raised while it runs) ends the solve
with status INTERRUPTED and the best iterate so far: controls within their bounds, dt
within its bounds, and J = N dt + |x_N - x_f|_Q^2 (evaluated here from a rollout) no worse
than at the start.
"""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from _status_check import dop853_final_state, objective

Q0 = np.zeros(5)
QF = np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def problem(mk2):
    return tocopt.TimeOptimalProblem(mk2, Q0, QF, N=10, dt_bounds=(0.005, 0.25))


def interrupt_after(k):
    seen = []

    def callback(record):
        seen.append(record)
        if len(seen) >= k:
            raise KeyboardInterrupt

    return callback, seen


@pytest.mark.parametrize("after", [1, 4, 9])
def test_interrupt_returns_the_best_iterate(problem, after):
    callback, seen = interrupt_after(after)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=200, callback=callback))
    assert sol.status is tocopt.Status.INTERRUPTED
    assert len(seen) == after and sol.iterations == after
    assert "interrupt" in sol.message

    U, dt = sol.controls, sol.dt
    assert U.shape == (problem.N, problem.m)
    assert np.all(U >= problem.u_lower) and np.all(U <= problem.u_upper)
    assert problem.dt_bounds[0] <= dt <= problem.dt_bounds[1]

    # J of the returned iterate against J of the paper's start (u = 0, dt = dt_min), both
    # with the weights in force when the solve stopped
    U0 = np.clip(np.zeros((problem.N, problem.m)), problem.u_lower, problem.u_upper)
    dt0 = problem.dt_bounds[0]
    J_start = objective(problem, U0, dt0, sol.weights)
    J_end = objective(problem, U, dt, sol.weights)
    assert J_end <= J_start

    # the reported final state is that of the returned controls (independent DOP853)
    x = dop853_final_state(problem.robot, problem.x0, U, dt)
    r = x - np.array(problem.xf)
    assert sol.final_state_error.position == pytest.approx(np.max(np.abs(r[:5])), rel=1e-6)
    assert sol.status is not tocopt.Status.CONVERGED


def test_interrupt_from_a_warm_start_is_no_worse_than_the_warm_start(problem):
    rng = np.random.default_rng(3)
    U0 = rng.uniform(problem.u_lower, problem.u_upper, size=(problem.N, problem.m))
    dt0 = 0.05
    callback, _ = interrupt_after(3)
    settings = tocopt.SolverSettings(max_iterations=200, callback=callback)
    sol = tocopt.solve(problem, settings, initial_guess=(U0, dt0))
    assert sol.status is tocopt.Status.INTERRUPTED
    assert np.all(sol.controls >= problem.u_lower) and np.all(sol.controls <= problem.u_upper)
    assert objective(problem, sol.controls, sol.dt, sol.weights) <= objective(
        problem, U0, dt0, sol.weights
    )
    np.testing.assert_array_equal(np.array(sol.initial_guess["controls"]), U0)


def test_interrupted_solution_can_warm_start_the_next_solve(problem):
    callback, _ = interrupt_after(2)
    first = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=50, callback=callback))
    assert first.status is tocopt.Status.INTERRUPTED
    callback, _ = interrupt_after(2)
    second = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=50, callback=callback),
                          initial_guess=first)
    assert second.status is tocopt.Status.INTERRUPTED
    w = first.weights
    assert objective(problem, second.controls, second.dt, w) <= objective(
        problem, first.controls, first.dt, w
    )


@pytest.mark.parametrize("after", [4, 9])
def test_interrupt_keeps_the_progress_of_the_current_stage(problem, after):
    callback, seen = interrupt_after(after)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=200, callback=callback))
    assert sol.status is tocopt.Status.INTERRUPTED
    J_end = objective(problem, sol.controls, sol.dt, sol.weights)
    # every accepted step lowers J: the best iterate is the last one the callback saw
    assert seen[-1].J < seen[0].J
    assert J_end == pytest.approx(seen[-1].J, rel=1e-9)


def test_interrupt_during_the_wrap_up_keeps_the_iterate(problem, monkeypatch):
    """Ctrl-C that lands after the last iteration, in the final rollout and DOP853 check,
    returns the same iterate as the uninterrupted solve, with status INTERRUPTED."""
    from tocopt.solver import loop as solver_module

    plain = tocopt.solve(problem)
    real = solver_module.SolverRun._solution
    calls = []

    def interrupted_once(self, current, decision):
        calls.append(decision.status)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(self, current, decision)

    monkeypatch.setattr(solver_module.SolverRun, "_solution", interrupted_once)
    sol = tocopt.solve(problem)
    assert calls == [plain.status, tocopt.Status.INTERRUPTED]
    assert sol.status is tocopt.Status.INTERRUPTED
    np.testing.assert_array_equal(sol.controls, plain.controls)
    assert sol.dt == plain.dt and sol.iterations == plain.iterations
    x = dop853_final_state(problem.robot, problem.x0, sol.controls, sol.dt)
    r = x - np.array(problem.xf)
    assert sol.final_state_error.position == pytest.approx(np.max(np.abs(r[:5])), rel=1e-6)
