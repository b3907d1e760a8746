"""The Gauss-Newton step: J with x_N replaced by its linearisation, as a box QP.

    min_dp  N d_dt + (r + S dp)^T Q (r + S dp) + eps |dp|^2
    s.t.    lower - p <= dp <= upper - p,   |du_ik| <= du_max_i,   |d_dt| <= ddt_max

solved by proxsuite's dense QP with box constraints. S has rank n (2 m) but N m + 1
columns, so the Hessian ``2 (S^T Q S + eps I)`` spans twelve orders of magnitude when eps
is small, and proxsuite's equilibration cannot undo a low-rank-plus-tiny-diagonal matrix
(with eps = 1e-6 it stops at its iteration limit on the MK2). The QP is therefore posed in
the lifted form

    min_{dp, y}  N d_dt + y^T Q y + 2 r^T Q y + eps |dp|^2 + const
    s.t.         S dp - y = 0,   box on dp

whose Hessian is diagonal (``2 eps I`` and ``2 Q``) and whose coupling sits in n equality
rows: the same minimiser, solved in ~10x fewer iterations. One QP object is kept for the
whole solve and warm-started from the previous step.
"""

from __future__ import annotations

import numpy as np
import proxsuite

from ..settings import GaussNewtonSettings

_FREE = 1e20  # proxsuite's "no bound" for the lifted variables y


class GaussNewtonQP:
    """One proxsuite dense QP with box constraints, reused across iterations.

    Parameters
    ----------
    nvar : int
        N m + 1.
    nx : int
        State dimension n (rows of S).
    settings : GaussNewtonSettings
    """

    def __init__(self, nvar: int, nx: int, settings: GaussNewtonSettings) -> None:
        self.nvar = nvar
        self.nx = nx
        self.settings = settings
        self.qp = proxsuite.proxqp.dense.QP(nvar + nx, nx, 0, True)
        self.qp.settings.eps_abs = settings.qp_eps_abs
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = settings.qp_max_iter
        self.qp.settings.verbose = False
        self._initialised = False
        self.last_status = None
        self.last_iterations = 0
        self._A = np.zeros((nx, nvar + nx))
        self._A[:, nvar:] = -np.eye(nx)
        self._b = np.zeros(nx)
        self._free = np.full(nx, _FREE)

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
            # proxsuite reports such a box as solved: refuse it here
            raise ValueError("Gauss-Newton box has lower > upper")
        nv, nx = self.nvar, self.nx
        H = np.zeros((nv + nx, nv + nx))
        H[np.arange(nv), np.arange(nv)] = 2.0 * self.settings.eps
        H[np.arange(nv, nv + nx), np.arange(nv, nv + nx)] = 2.0 * weights
        g = np.zeros(nv + nx)
        g[nv - 1] = N
        g[nv:] = 2.0 * weights * residual
        self._A[:, :nv] = S
        lb = np.concatenate((lower, -self._free))
        ub = np.concatenate((upper, self._free))
        if not self._initialised:
            self.qp.init(H, g, self._A, self._b, None, None, None, lb, ub)
            self.qp.solve()
            # Warm starts need a previous result: asking for one before the first solve
            # crashes proxsuite 0.8.
            self.qp.settings.initial_guess = (
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            )
            self._initialised = True
        else:
            self.qp.update(H=H, g=g, A=self._A, b=self._b, l_box=lb, u_box=ub)
            self.qp.solve()
        self.last_status = self.qp.results.info.status
        self.last_iterations = int(self.qp.results.info.iter)
        # proxsuite may overshoot the box by about eps_abs
        return np.clip(self.qp.results.x[:nv], lower, upper)
