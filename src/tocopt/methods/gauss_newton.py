"""The Gauss-Newton step: J with x_N replaced by its linearisation, as a box QP.

    min_dp  N d_dt + (r + S dp)^T Q (r + S dp) + eps |dp|^2
    s.t.    lower - p <= dp <= upper - p,   |du_ik| <= du_max_i,   |d_dt| <= ddt_max

a dense QP in N m + 1 variables with box constraints only, solved by proxsuite's
``proxqp.dense.QP``. One QP object is kept for the whole solve and warm-started from the
previous step.
"""

from __future__ import annotations

import numpy as np
import proxsuite

from ..settings import GaussNewtonSettings


class GaussNewtonQP:
    """One proxsuite dense QP with box constraints, reused across iterations.

    Parameters
    ----------
    nvar : int
        N m + 1.
    settings : GaussNewtonSettings
    """

    def __init__(self, nvar: int, settings: GaussNewtonSettings) -> None:
        self.nvar = nvar
        self.settings = settings
        self.qp = proxsuite.proxqp.dense.QP(nvar, 0, 0, True)
        self.qp.settings.eps_abs = settings.qp_eps_abs
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = settings.qp_max_iter
        self.qp.settings.verbose = False
        self._initialised = False
        self.last_status = None

    def step(
        self,
        S: np.ndarray,
        residual: np.ndarray,
        weights: np.ndarray,
        N: int,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> np.ndarray:
        """The Gauss-Newton step dp, shape (N m + 1,).

        Parameters
        ----------
        S : ndarray, shape (n, N m + 1)
            Final-state Jacobian.
        residual : ndarray, shape (n,)
            ``x_N - x_f``.
        weights : ndarray, shape (n,)
            Diagonal of Q.
        N : int
            Number of intervals (the gradient of t_f = N dt).
        lower, upper : ndarray, shape (N m + 1,)
            Box on dp (bounds and trust region combined); lower <= upper.
        """
        if np.any(lower > upper):
            raise ValueError("Gauss-Newton box has lower > upper")  # proxsuite would not say
        QS = weights[:, None] * S
        H = 2.0 * (S.T @ QS)
        H[np.diag_indices_from(H)] += 2.0 * self.settings.eps
        g = 2.0 * (QS.T @ residual)
        g[-1] += N
        if not self._initialised:
            self.qp.init(H, g, None, None, None, None, None, lower, upper)
            self.qp.solve()
            # Warm starts need a previous result: asking for one before the first solve
            # crashes proxsuite 0.8.
            self.qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._initialised = True
        else:
            self.qp.update(H=H, g=g, l_box=lower, u_box=upper)
            self.qp.solve()
        self.last_status = self.qp.results.info.status
        # proxsuite may overshoot the box by about eps_abs
        return np.clip(self.qp.results.x, lower, upper)
