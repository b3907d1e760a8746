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
certifies its result. Where it does not reach 1e-9 |J|, proxsuite solves the QP with the
interior point's clear bounds fixed (a few dozen variables), then if that is not within
1e-8 |J| the whole QP warm-started from the interior point; every answer is judged by
the same certificate and the best is kept.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import proxsuite

from ..choices import QPSolver
from ..settings import GaussNewtonSettings
from .interior_point import certificate, solve_box_qp

_IP, _PROX = QPSolver.INTERIOR_POINT.value, QPSolver.PROXSUITE.value
_FREE = 1e20  # proxsuite's "no bound" for the lifted variables y
#: A QP answer whose certificate is within this fraction of J is taken without asking
#: proxsuite for the whole QP: the solver's smallest decision threshold
#: (``SwitchingSettings.ftol``, a predicted decrease of 1e-8 |J|).
_ACCEPT = 1e-8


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
    """The Gauss-Newton QP of one solve: the interior point first (by default), then
    proxsuite dense QPs with box constraints (one for the whole QP, reused across
    iterations, and one for the reduced QP) for the QPs the interior point does not
    certify.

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
        self._reduced: GaussNewtonQP | None = None  # see _reduced_step
        #: QPs solved by each solver in this object's life
        self.counts = {name: 0 for name in QPSolver.names()}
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
            ``GaussNewtonSettings.ip_tol * scale`` of the optimal QP value (default
            ``max(1, |r|_Q^2)``).
        """
        if np.any(lower > upper):
            # proxsuite reports such a box as solved: refuse it here
            raise ValueError("Gauss-Newton box has lower > upper")
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(residual))):
            # a linearisation that overflowed: no step (zero is inside the box), and
            # ``solved`` says so
            self.last_status, self.last_solver, self.last_iterations = "non-finite input", None, 0
            return np.zeros(self.nvar)
        if self.settings.qp_solver == QPSolver.PROXSUITE:
            return self._proxsuite_step(S, residual, weights, N, lower, upper, None)
        if scale is None:
            scale = max(1.0, float(residual @ (weights * residual)))
        eps = self.settings.eps
        res = solve_box_qp(S, residual, weights, N, eps, lower, upper, scale=scale,
                           tol=self.settings.ip_tol, max_iter=self.settings.ip_max_iter)
        if res.certified:
            return self._answer(res.x, _IP, res.iterations)
        # Every candidate is judged by the same certificate, and the best one is kept:
        # proxsuite's "solved" is no guarantee here (on the MK2's QPs at N = 160 its
        # answers lie 8e-10 to 3e-3 of J above the optimum, the interior point's stalls
        # 1e-9 to 2e-7).
        cands = [(res.bound, res.x, _IP, res.iterations)]
        red = self._reduced_step(S, residual, weights, N, lower, upper, res.x)
        if red is not None:
            cands.append((certificate(S, residual, weights, N, eps, lower, upper, red[0]),
                          red[0], _PROX, red[1]))
        bound, d, solver, its = min(cands, key=lambda c: c[0])
        if bound <= _ACCEPT * scale:
            return self._answer(d, solver, its)
        full = self._proxsuite_step(S, residual, weights, N, lower, upper, d)
        proxsuite_solved = self.solved
        b_full = certificate(S, residual, weights, N, eps, lower, upper, full)
        if b_full < bound:
            bound, d, solver, its = b_full, full, _PROX, self.last_iterations
        out = self._answer(d, solver, its)
        if not (proxsuite_solved or bound <= _ACCEPT * scale):
            self.last_status = "not certified"
        return out

    def _answer(self, d, solver, iterations):
        self.last_status = "solved"
        self.last_solver = solver
        self.last_iterations = iterations
        self.counts[solver] += 1
        return d

    def _proxsuite_step(self, S, residual, weights, N, lower, upper, start):
        """proxsuite's answer on the whole QP, warm-started from ``start`` if given (else
        from the previous result). Sets ``last_status`` from proxsuite's status."""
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
            # Started from the interior point's x (and the multipliers of the coupling rows
            # it implies, 2 Q (r + S x); the speed-up comes from x), proxsuite needs several
            # times fewer iterations.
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
        self.last_solver = _PROX
        self.last_iterations = int(self.qp.results.info.iter)
        if start is None:
            self.counts[_PROX] += 1
        # proxsuite may overshoot the box by about eps_abs
        return np.clip(self.qp.results.x[:nv], lower, upper)

    @property
    def solved(self) -> bool:
        """Whether the last QP was certified by the interior point or reached
        proxsuite's tolerance."""
        return self.last_status == "solved"

    def _reduced_step(self, S, residual, weights, N, lower, upper, x):
        """proxsuite on the variables the interior point leaves undecided: (dp, its) or None.

        Where the interior point stalls, nearly all variables already sit within
        ``GaussNewtonSettings.reduced_share`` (1e-3) of their box width of a bound (all but
        11-20 of 401-801 on the MK2 at N = 80-160).
        Fixing those there leaves a dense QP of a few dozen variables, which proxsuite
        solves in a small fraction of the whole one's time; the caller judges the answer
        by the whole QP's certificate. dt stays free (it carries the objective's linear term).
        """
        near = self.settings.reduced_share * (upper - lower)
        at_lo = x - lower <= near
        at_hi = (upper - x <= near) & ~at_lo
        free = ~(at_lo | at_hi)
        free[-1] = True
        nfree = int(free.sum())
        if nfree > 0.5 * free.size:
            return None  # no real reduction
        d = np.where(at_lo, lower, np.where(at_hi, upper, x))
        if self._reduced is None or self._reduced.nvar != nfree:
            self._reduced = GaussNewtonQP(nfree, self.nx, replace(self.settings, qp_solver=_PROX))
        sub = self._reduced
        d[free] = sub.step(S[:, free], residual + S[:, ~free] @ d[~free], weights, N,
                           lower[free], upper[free])
        return (d, sub.last_iterations) if sub.solved else None

    @staticmethod
    def predicted_decrease(S, residual, weights, N, d) -> float:
        """What the Gauss-Newton model says step d lowers J by:
        ``|r|_Q^2 - N d_dt - |r + S d|_Q^2``."""
        r1 = residual + S @ d
        return float(residual @ (weights * residual) - N * d[-1] - r1 @ (weights * r1))
