"""The torque margin: the share of each joint's torque range kept back for a feedback
controller, the motion being planned within the rest (``TimeOptimalProblem(...,
torque_margin=0.1)``, ``tocopt solve --torque-margin 0.1``).

The bounds shrink about their midpoint, so that the feedback has the same room on both
sides; for the symmetric bounds of a URDF each bound is scaled by ``1 - margin``.
"""

from __future__ import annotations

import numpy as np

from tocopt.errors import InputError

__all__ = ["check_margin", "planned_bounds"]


def check_margin(value) -> float:
    """``value`` as a float in [0, 1), else :class:`InputError`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"torque_margin must be a number in [0, 1), got {value!r}")
    margin = float(value)
    if not (0.0 <= margin < 1.0):
        raise InputError(
            f"torque_margin must be in [0, 1) (the share of the torque range kept for "
            f"feedback, e.g. 0.1), got {value!r}"
        )
    return margin


def planned_bounds(lower, upper, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Torque bounds [N m] shrunk about their midpoint to ``1 - margin`` of their width.

    Parameters
    ----------
    lower, upper : array_like, shape (m,)
        The physical bounds, ``lower < upper``.
    margin : float
        In [0, 1).

    Returns
    -------
    (ndarray, ndarray), shape (m,) each
        The planned bounds; copies of the given ones for ``margin = 0``.
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if margin == 0.0:
        return lower.copy(), upper.copy()
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower) * (1.0 - margin)
    return mid - half, mid + half
