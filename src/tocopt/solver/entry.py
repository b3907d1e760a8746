"""``tocopt.solve``: the entry point of the optimiser.

It checks the problem, the settings and the initial guess before any work, then runs one
start (:class:`tocopt.solver.loop.SolverRun`) or several (:func:`tocopt.multistart.portfolio.run_portfolio`)
with the BLAS pools limited (:mod:`tocopt.solver.thread_limits`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tocopt.multistart import starts as _starts
from tocopt.errors import InputError
from tocopt.multistart.portfolio import run_portfolio
from tocopt.problem.time_optimal import TimeOptimalProblem
from tocopt.solver.settings import SolverSettings
from tocopt.solver.solution import Solution
from tocopt.solver.loop import SolverRun
from tocopt.solver.thread_limits import thread_pools

__all__ = ["solve", "initial_guess"]


def initial_guess(problem: TimeOptimalProblem) -> tuple[np.ndarray, float]:
    """The paper's start: ``u = 0`` (clipped into the bounds) and ``dt = dt_min``."""
    return _starts.paper_start(problem)


def solve(
    problem: TimeOptimalProblem,
    settings: SolverSettings | str | None = None,
    initial_guess: Any = None,
    starts: Any = None,
) -> Solution:
    """Find the time-optimal piecewise-constant controls of ``problem``.

    Parameters
    ----------
    problem : TimeOptimalProblem
    settings : SolverSettings or {'default', 'paper'}, optional
        ``'paper'`` reproduces section 3 of the paper exactly.
    initial_guess : (controls (N, m), dt) or Solution, optional
        Default: the paper's ``u = 0``, ``dt = dt_min``. With several starts it runs
        first (as ``'given'``), in place of the ``'paper'`` start.
    starts : int or sequence of str, optional
        Overrides ``settings.starts``: how many starts, or which (:mod:`tocopt.multistart.starts`:
        ``'paper'``, ``'interpolated'``, ``'bang-bang'``, ``'random:SEED'``). Each runs
        the whole solve; the converged one with the smallest t_f is returned, and
        ``Solution.starts`` records every start's outcome.

    Returns
    -------
    Solution
        Always returned, also when the solve does not converge or is interrupted: its
        ``status`` says how it ended and it holds the best iterate.

    Raises
    ------
    InputError
        Bad problem, settings or initial guess (before any work).
    """
    if not isinstance(problem, TimeOptimalProblem):
        raise InputError(f"problem must be a tocopt.TimeOptimalProblem, got {type(problem).__name__}")
    if settings is None:
        settings = SolverSettings()
    elif isinstance(settings, str):
        settings = SolverSettings.preset(settings)
    elif not isinstance(settings, SolverSettings):
        raise InputError("settings must be a tocopt.SolverSettings or 'default' / 'paper'")
    settings.validate(problem.n)
    spec = settings.starts if starts is None else starts
    names = _starts.resolve(spec, problem)
    restarts = _starts.restart_names(settings.restarts, problem, exclude=names)
    if len(names) == 1 and (names[0] == "paper" or initial_guess is not None) and (
            not restarts or settings.abandon_after == 0):
        U0, dt0 = _starts.check_guess(problem, initial_guess)
        with thread_pools(settings.blas_threads):
            return SolverRun(problem, settings).run(U0, dt0)
    # every start built before any work, so that a bad one is refused up front
    guesses = []
    if initial_guess is not None:
        guesses.append(("given", _starts.check_guess(problem, initial_guess)))
        names = tuple(n for n in names if n != "paper") or names[1:]
    guesses += [(name, _starts.check_guess(problem, _starts.make_start(problem, name)))
                for name in names]
    # the restarts (none of them due already) are built only when one is needed
    with thread_pools(settings.blas_threads):
        return run_portfolio(problem, settings, guesses, restarts)
