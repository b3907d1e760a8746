"""Writing result files: a JSON file that reproduces the solve, and a CSV of the motion.

A result file holds every input of the solve (the problem's description with the robot's
source and overrides, the solver settings, the initial guess) and every output (t_f, dt,
controls, states, status, final-state error, history, counters), so that
:func:`tocopt.load` (:mod:`tocopt.io.reading`) gives back a :class:`tocopt.Solution` equal
to the saved one, array for array: float64 values are written with ``repr`` precision.

Every write is atomic: the data go to a temporary file in the target's folder, which is
flushed, ``fsync``-ed and renamed over the target with :func:`os.replace`. An exception
part-way leaves the target as it was (absent, or the previous version) and no temporary
file behind.

This module reads a solution's attributes and imports no solution class, so that
``Solution.save`` can hand over to it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from tocopt.errors import InputError
from tocopt.io.atomic import atomic_write
from tocopt.io.json_values import plain

__all__ = ["FORMAT", "FORMAT_VERSION", "save", "save_csv", "solution_to_dict"]

FORMAT = "tocopt-result"
"""The value of the ``"format"`` key that marks a tocopt result file."""


FORMAT_VERSION = 1
"""The result-file layout this version writes; files of a higher version are refused."""


def solution_to_dict(solution) -> dict:
    """The JSON-ready content of a result file.

    Parameters
    ----------
    solution : tocopt.Solution
        A solution of a robot problem (an :class:`tocopt.ODESystem` cannot be rebuilt
        from a file, so it is refused).

    Returns
    -------
    dict
        ``format``, ``format_version``, ``tocopt_version``, ``problem``
        (:meth:`TimeOptimalProblem.describe`), ``settings``, ``initial_guess`` and
        ``result`` (status, message, t_final [s], dt [s], controls (N, m) [N m], states
        (N + 1, 2 m) [rad, rad/s], final_state_error, iterations, rollouts,
        linearizations, qp_counts, wall_time [s], weights (2 m,), history).

    Raises
    ------
    InputError
        The solution is not of a robot problem.
    """
    from tocopt._version import __version__

    problem = solution.problem
    if not getattr(problem, "is_robot", False):
        raise InputError(
            "only solutions of robot problems can be saved: an ODESystem's functions cannot "
            "be written to a file and rebuilt"
        )
    return plain(
        {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "tocopt_version": __version__,
            "problem": problem.describe(),
            "settings": solution.settings,
            "initial_guess": solution.initial_guess,
            "result": {
                "status": solution.status.value,
                "message": solution.message,
                "t_final": solution.t_final,
                "dt": float(solution.dt),
                "controls": np.asarray(solution.controls, dtype=float),
                "states": np.asarray(solution.states, dtype=float),
                "final_state_error": solution.final_state_error.to_dict(),
                "iterations": int(solution.iterations),
                "rollouts": int(solution.rollouts),
                "linearizations": int(solution.linearizations),
                "qp_counts": {k: int(v) for k, v in solution.qp_counts.items()},
                "wall_time": float(solution.wall_time),
                "weights": np.asarray(solution.weights, dtype=float),
                "history": [rec.to_dict() for rec in solution.history],
                "limits": None if solution.limits is None else solution.limits.to_dict(),
                "starts": [rec.to_dict() for rec in solution.starts],
                "clearance": None if getattr(solution, "clearance", None) is None
                else solution.clearance.to_dict(),
                "gains": None if getattr(solution, "gains", None) is None
                else solution.gains.to_dict(),
            },
        }
    )


# --------------------------------------------------------------------------- files
def save(solution, path: str | os.PathLike) -> Path:
    """Write a solution to a JSON result file, atomically.

    Parameters
    ----------
    solution : tocopt.Solution
    path : str or PathLike
        The file (conventionally ``*.json``); its folder is created if missing.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    InputError
        The solution is not of a robot problem.
    """
    for label in ("controls", "states"):
        if not np.all(np.isfinite(np.asarray(getattr(solution, label), dtype=float))):
            raise InputError(
                f"the solution's {label} hold non-finite numbers (the integration diverged); "
                "nothing is written. Check the problem's bounds and velocities"
            )
    data = solution_to_dict(solution)
    return atomic_write(path, lambda f: json.dump(data, f, indent=1, allow_nan=False))


def save_csv(solution, path: str | os.PathLike) -> Path:
    """Write the motion sampled at the control rate as CSV, atomically.

    Columns ``t, u_1..u_m, q_1..q_m, v_1..v_m`` [s, N m, rad, rad/s]; one header row,
    then N + 1 rows at ``t_k = k dt``: row k holds the torque applied on
    ``[t_k, t_{k+1})`` and the state at ``t_k`` (fixed-step integration, as
    ``solution.states``). The last row holds the final state; its torque cells are
    empty. Numbers are written with ``repr`` precision.

    Parameters
    ----------
    solution : tocopt.Solution
    path : str or PathLike

    Returns
    -------
    Path
    """
    U = np.asarray(solution.controls, dtype=float)
    X = np.asarray(solution.states, dtype=float)
    t = np.asarray(solution.times, dtype=float)
    N, m = U.shape
    header = (["t"] + [f"u_{i + 1}" for i in range(m)] + [f"q_{i + 1}" for i in range(m)]
              + [f"v_{i + 1}" for i in range(m)])

    def write(f):
        f.write(",".join(header) + "\n")
        for k in range(N + 1):
            u = [repr(float(x)) for x in U[k]] if k < N else [""] * m
            row = [repr(float(t[k]))] + u + [repr(float(x)) for x in X[k]]
            f.write(",".join(row) + "\n")

    return atomic_write(path, write)
