"""The continuation on the final-state penalty weights Q.

The penalty ``|x_N - x_f|_Q^2`` leaves a residual of about ``lambda / (2 Q)`` (lambda:
the sensitivity of the optimal t_f to the goal), so the goal is reached to a tolerance by
growing Q: each time a stage ends with a residual above tolerance, each state's weight is
multiplied by ``|r_i| / (target * tol_i)``, clipped to ``[growth_min, growth_max]``
(1 for the states already within ``target * tol_i``), and capped at ``q_max``; the next
stage starts from the current iterate (see :class:`tocopt.solver.settings.PenaltySettings`).
"""

from __future__ import annotations

import numpy as np

from tocopt.solver.settings import PenaltySettings

__all__ = ["PenaltyContinuation", "grown_weights"]


def grown_weights(weights: np.ndarray, residual: np.ndarray, tol: np.ndarray,
                  settings: PenaltySettings) -> np.ndarray:
    """The weights of the next stage, shape (n,).

    Parameters
    ----------
    weights : ndarray, shape (n,)
        Diagonal of Q in force.
    residual : ndarray, shape (n,)
        ``|x_N - x_f|`` that the stage ended with (the larger of the fixed-step and the
        re-simulated one).
    tol : ndarray, shape (n,)
        Tolerance on each final state.
    settings : PenaltySettings
    """
    aim = settings.target * tol
    growth = np.clip(residual / aim, settings.growth_min, settings.growth_max)
    growth[residual <= aim] = 1.0
    return np.minimum(weights * growth, settings.q_max)


class PenaltyContinuation:
    """The penalty weights of one solve and their growth from stage to stage.

    Parameters
    ----------
    settings : PenaltySettings
    n : int
        State dimension.
    """

    def __init__(self, settings: PenaltySettings, n: int) -> None:
        self.settings = settings
        #: diagonal of Q in force, shape (n,)
        self.weights = settings.initial_weights(n)

    @property
    def largest(self) -> float:
        """The largest weight in force."""
        return float(self.weights.max())

    def grow(self, residual: np.ndarray, tol: np.ndarray) -> np.ndarray:
        """Grow the weights after a stage that ended with ``|x_N - x_f| = residual``
        (see :func:`grown_weights`); returns the new weights."""
        self.weights = grown_weights(self.weights, residual, tol, self.settings)
        return self.weights
