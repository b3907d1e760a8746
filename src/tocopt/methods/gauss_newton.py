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

By default (``GaussNewtonSettings.qp_solver = "interior-point"``) the step is first tried
with :mod:`tocopt.methods.interior_point`, which exploits the rank-n structure and
certifies its result; proxsuite solves only the QPs that certificate does not cover.
"""

from __future__ import annotations

import numpy as np
import proxsuite

from ..settings import GaussNewtonSettings
from .interior_point import solve_box_qp

_FREE = 1e20  # proxsuite's "no bound" for the lifted variables y


def _aligned(shape: tuple[int, ...], align: int = 64) -> np.ndarray:
    """A zeroed float64 array whose data starts on an ``align``-byte boundary.

    proxsuite 0.8's results depend on the alignment of the input arrays: with numpy's
    ordinary 16-byte alignment the same QP gives answers that differ by ~1e-9 from one
    allocation to the next, and solves stop being repeatable within a process. (They
    also vary with the state of the heap its own buffers come from, so solves in two
    processes can still differ; in the flat directions of a small eps such a difference
    grows to ~1e-2 in the step.)
    """
    count = int(np.prod(shape))
    raw = np.zeros(count * 8 + align, dtype=np.uint8)
    offset = (-raw.ctypes.data) % align
    return raw[offset : offset + count * 8].view(np.float64).reshape(shape)


class GaussNewtonQP:
    """The Gauss-Newton QP of one solve: the interior point first (by default), then one
    proxsuite dense QP with box constraints, reused across iterations, for the QPs the
    interior point does not certify.

    ``last_solver`` names the solver of the last step, ``last_iterations`` its
    iterations (the interior point's best iterate, or proxsuite's count), ``counts`` the
    QPs each solver has answered.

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
        self.last_solver = None
        #: QPs solved by each solver in this object's life
        self.counts = {"interior-point": 0, "proxsuite": 0}
        nz = nvar + nx
        # persistent, aligned inputs (see _aligned); the constant parts are filled once
        self._H = _aligned((nz, nz))
        self._g = _aligned((nz,))
        self._A = _aligned((nx, nz))
        self._A[:, nvar:] = -np.eye(nx)
        self._b = _aligned((nx,))
        self._lb = _aligned((nz,))
        self._ub = _aligned((nz,))
        self._lb[nvar:] = -_FREE
        self._ub[nvar:] = _FREE
        self._H[np.arange(nvar), np.arange(nvar)] = 2.0 * settings.eps

    def step(
        self,
        S: np.ndarray,
        residual: np.ndarray,
        weights: np.ndarray,
        N: int,
        lower: np.ndarray,
        upper: np.ndarray,
        scale: float | None = None,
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
        scale : float, optional
            Size of J at the current point; the interior-point result must be within
            ``1e-9 scale`` of the optimal QP value (default ``max(1, |r|_Q^2)``).
        """
        if np.any(lower > upper):
            # proxsuite reports such a box as solved: refuse it here
            raise ValueError("Gauss-Newton box has lower > upper")
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(residual))):
            # a linearisation that overflowed: no step (zero is inside the box), and
            # ``solved`` says so
            self.last_status, self.last_solver, self.last_iterations = "non-finite input", None, 0
            return np.zeros(self.nvar)
        if self.settings.qp_solver == "interior-point":
            if scale is None:
                scale = max(1.0, float(residual @ (weights * residual)))
            res = solve_box_qp(
                S, residual, weights, N, self.settings.eps, lower, upper, scale=scale
            )
            if res.certified:
                self.last_status = "solved"
                self.last_iterations = res.iterations
                self.last_solver = "interior-point"
                self.counts["interior-point"] += 1
                return res.x
            start = res.x
        else:
            start = None
        self.last_solver = "proxsuite"
        self.counts["proxsuite"] += 1
        nv, nx = self.nvar, self.nx
        H, g, A = self._H, self._g, self._A
        H[np.arange(nv, nv + nx), np.arange(nv, nv + nx)] = 2.0 * weights
        g[:] = 0.0
        g[nv - 1] = N
        g[nv:] = 2.0 * weights * residual
        A[:, :nv] = S
        self._lb[:nv] = lower
        self._ub[:nv] = upper
        guess = proxsuite.proxqp.InitialGuess
        if start is not None:
            # Started from the interior point's uncertified x (and the multipliers of the
            # coupling rows it implies, 2 Q (r + S x); the speed-up comes from x), proxsuite
            # needs fewer iterations: 71 instead of 766 (0.06 s instead of 1.9 s) on an MK2
            # QP at N = 80, 117-490 instead of 216-506 on random ones.
            self.qp.settings.initial_guess = guess.WARM_START
        elif self._initialised:
            self.qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
        else:
            # Warm starts need a previous result: asking for one before the first solve
            # crashes proxsuite 0.8.
            self.qp.settings.initial_guess = guess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        if not self._initialised:
            self.qp.init(H, g, A, self._b, None, None, None, self._lb, self._ub)
            self._initialised = True
        else:
            # A fallback can come after the penalty weights have grown by orders of
            # magnitude: re-equilibrate then (a stale scaling doubled proxsuite's
            # iterations on such sequences, or hit its limit). For the warm-started
            # proxsuite-only path the old scaling is kept (10 % fewer iterations there).
            self.qp.update(H=H, g=g, A=A, b=self._b, l_box=self._lb, u_box=self._ub,
                           update_preconditioner=start is not None)
        if start is not None:
            y = S @ start
            self.qp.solve(np.concatenate((start, y)), 2.0 * weights * (residual + y), None)
        else:
            self.qp.solve()
        self.last_status = (
            "solved"
            if self.qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
            else str(self.qp.results.info.status)
        )
        self.last_iterations = int(self.qp.results.info.iter)
        # proxsuite may overshoot the box by about eps_abs
        d = np.clip(self.qp.results.x[:nv], lower, upper)
        if start is not None and not self.solved:
            # neither certified nor solved: keep the better of the two
            if self._value(S, residual, weights, N, start) < self._value(S, residual, weights, N, d):
                d = start
        return d

    @property
    def solved(self) -> bool:
        """Whether the last QP was certified by the interior point or reached
        proxsuite's tolerance."""
        return self.last_status == "solved"

    def _value(self, S, residual, weights, N, d) -> float:
        r1 = residual + S @ d
        return float(N * d[-1] + r1 @ (weights * r1) + self.settings.eps * d @ d)

    @staticmethod
    def predicted_decrease(S, residual, weights, N, d) -> float:
        """What the Gauss-Newton model says step d lowers J by:
        ``|r|_Q^2 - N d_dt - |r + S d|_Q^2``."""
        r1 = residual + S @ d
        return float(residual @ (weights * residual) - N * d[-1] - r1 @ (weights * r1))
