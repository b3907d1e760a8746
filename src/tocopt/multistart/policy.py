"""The decisions of a multi-start solve, each a pure function: when a start is given up
for another, and which abandoned start goes on where it stopped.

The portfolio (:mod:`tocopt.multistart.portfolio`) makes these decisions alike whether its starts run
one after another or at once (:mod:`tocopt.multistart.pool`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["far_from_goal", "resume_choice", "RESUME_BELOW"]

#: An abandoned start also goes on where it stopped when another converged, if its iterate's
#: t_f was more than this share under the best converged t_f (:func:`resume_choice`).
RESUME_BELOW = 0.01


def far_from_goal(iteration: int, stage: int, residual: np.ndarray, reach: np.ndarray,
                  after: int) -> bool:
    """Abandon this start for another one?

    True at iteration ``after`` of the first penalty stage (``stage == 0``) when the
    fixed-step final state is still farther than ``reach`` (per state) from the goal in
    some state. Such starts stall: at Q = 1e4 the Gauss-Newton steps are cut to alpha ~
    1e-3 for hundreds of iterations while the residual stays at 1e-2-0.5 (a point where
    the linearised final state promises what the arm cannot give), whereas every
    converged solve of the benchmark suite came that close within 78 iterations (the
    solver resumes the best abandoned start if no other converges, so a late one is not
    lost). ``after = 0``: never.
    """
    if after <= 0 or stage != 0 or iteration != after:
        return False
    return not bool(np.all(np.abs(residual) <= reach))


def resume_choice(runs, below: float, resumed: bool = False):
    """Which abandoned start to resume where it stopped, if any.

    ``runs``: one ``(abandoned, converged, t_final, J)`` per start that ran (t_final [s]);
    ``resumed``: whether a start was resumed already. With no converged start and none
    resumed: the abandoned one with the smallest J, the best hope of any answer (one
    only: if it does not converge, the others, farther, would cost as much for less).
    With a converged one: an abandoned start whose iterate's t_f was more than ``below``
    (relative) under the best converged t_f, the smallest J of those. A start is
    abandoned for being slow to reach the goal, not for heading to a worse optimum; a
    restart that converged well above where it stood may have found a worse one.
    ``below`` = 0: only the first case. Returns the index into ``runs``, or None.
    """
    gone = [i for i, (abandoned, *_rest) in enumerate(runs) if abandoned]
    done = [t for _, converged, t, _ in runs if converged]
    if done:
        gone = [i for i in gone if below > 0 and runs[i][2] < (1.0 - below) * min(done)]
    elif resumed:
        return None
    return min(gone, key=lambda i: runs[i][3]) if gone else None

