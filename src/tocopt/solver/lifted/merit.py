"""Globalisation of the lifted step: the exact L1-penalty merit and Armijo backtracking.

    phi(w) = N dt + nu (sum_k |d_k|_1 + |r|_1)

over the lifted point w = (controls, dt, nodes). Along a step that satisfies the
linearised defects and leaves the linearised goal residual s, its directional derivative
is ``N ddt + nu (|s|_1 - violation)``, negative wherever nu exceeds the QP's
multipliers (max-norm) and the step is not zero.
A trial costs N one-interval integrations from the trial nodes (one rollout's worth).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from tocopt.solver.lifted.iterate import LiftedIterate

__all__ = ["merit", "penalty_parameter", "Backtrack", "backtrack"]

#: Armijo's sufficient-decrease fraction of the directional derivative
ARMIJO = 1e-4
#: the step is halved at each rejected trial
SHRINK = 0.5
#: the penalty parameter is this factor above the largest multiplier
NU_MARGIN = 1.5


def merit(it: LiftedIterate, nu: float) -> float:
    """``N dt + nu (|defects|_1 + |r|_1)`` [s]."""
    return it.ends.shape[0] * it.dt + nu * it.violation


def penalty_parameter(nu: float, multipliers: np.ndarray) -> float:
    """The merit's weight: never lowered, raised to ``NU_MARGIN`` times the largest
    multiplier (max-norm) where it falls short of that (the exactness condition)."""
    need = float(np.max(np.abs(multipliers), initial=0.0))
    return max(nu, NU_MARGIN * need) if nu < need * 1.01 else nu


@dataclass(frozen=True)
class Backtrack:
    """The line search's outcome: the step size (0: none found), the accepted point
    (the current one if none), and how many trials were evaluated."""

    alpha: float
    point: LiftedIterate
    trials: int


def backtrack(current: LiftedIterate, ddt: float, goal_gap: np.ndarray, nu: float,
              trial: Callable[[float], LiftedIterate], max_trials: int,
              alpha: float = 1.0) -> Backtrack:
    """Armijo backtracking on :func:`merit` from alpha = 1; ``trial(alpha)`` evaluates
    the lifted point ``w + alpha dw``, from ``alpha`` down. ``goal_gap`` (n,): the linearised goal residual
    after the full step (the elastic QP's slack; the linearised defects are zero)."""
    N = current.ends.shape[0]
    phi0 = merit(current, nu)
    slope = N * ddt + nu * (float(np.abs(goal_gap).sum()) - current.violation)
    for j in range(1, max_trials + 1):
        point = trial(alpha)
        if merit(point, nu) <= phi0 + ARMIJO * alpha * min(slope, 0.0):
            return Backtrack(alpha, point, j)
        alpha *= SHRINK
    return Backtrack(0.0, current, max_trials)
