"""Steepest descent with clipping (the paper's eqs. 9 and 10).

The descent direction is minus the costate gradient of J. "Clipping" keeps every
iterate inside the bounds: a trial point is ``min(upper, max(lower, p + alpha d))``, and
the components of ``d`` that push a variable already at a bound further out are dropped
(the direction that survives the clip), which is what Pontryagin's principle asks of a
control at its limit.
"""

from __future__ import annotations

import numpy as np


def clip(p: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Eq. 10: ``min(upper, max(lower, p))`` elementwise."""
    return np.minimum(upper, np.maximum(lower, p))


def projected_direction(
    p: np.ndarray, d: np.ndarray, lower: np.ndarray, upper: np.ndarray, rel_tol: float = 1e-12
) -> np.ndarray:
    """``d`` with the components that point out of an active bound set to zero.

    Parameters
    ----------
    p : ndarray, shape (N m + 1,)
        Current point, inside [lower, upper].
    d : ndarray, same shape
        Direction (e.g. minus the gradient).
    """
    span = upper - lower
    at_lo = p <= lower + rel_tol * span
    at_hi = p >= upper - rel_tol * span
    out = d.copy()
    out[(at_lo & (d < 0)) | (at_hi & (d > 0))] = 0.0
    return out
