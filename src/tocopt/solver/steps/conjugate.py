"""The conjugate direction of the paper's eq. 12.

    dp_CG = dp_new + (|dp_new| / |dp_old|) dp_old

with ``dp_new`` the clipped steepest-descent direction of this iteration and ``dp_old``
the search direction of the previous CG iteration, clipped at the current point. The
coefficient is the ratio of norms as printed (not Fletcher-Reeves' squared ratio). The
first CG iteration (and any iteration after Gauss-Newton) uses ``dp_new`` alone.
"""

from __future__ import annotations

import numpy as np


def conjugate_direction(d_new: np.ndarray, d_old: np.ndarray | None) -> np.ndarray:
    """Eq. 12; returns ``d_new`` when there is no usable previous direction."""
    if d_old is None:
        return d_new
    n_old = float(np.linalg.norm(d_old))
    if n_old == 0.0:
        return d_new
    return d_new + (float(np.linalg.norm(d_new)) / n_old) * d_old
