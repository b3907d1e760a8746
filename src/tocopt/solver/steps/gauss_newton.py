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
with :mod:`tocopt.solver.steps.interior_point`, which exploits the rank-n structure and
certifies its result. Where it does not reach 1e-9 |J|, proxsuite solves the QP with the
interior point's clear bounds fixed (a few dozen variables), then if that is not within
1e-8 |J| the whole QP warm-started from the interior point; every answer is judged by
the same certificate and the best is kept.

Path constraints (joint ranges, speeds: :mod:`tocopt.problem.constraints`) enter as linear rows
``G dp <= h`` on the linearised states, and a later terminal condition as equality rows
``E dp = e`` (:meth:`GaussNewtonQP.step`'s ``rows``). Such QPs go to
:func:`tocopt.solver.steps.interior_point.solve_qp`, certified by a duality gap from its
multipliers; proxsuite dense (with ``C``, ``l``, ``u``) is the fallback, judged by the same
certificate. Where the rows cannot all be met inside the trust region (a violation larger
than one step can undo), the step minimises the model plus ``rho`` times the remaining
violation instead (elastic rows: one slack per row). Without rows nothing changes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import proxsuite

from tocopt.options import QPSolver
from tocopt.solver.settings import GaussNewtonSettings
from tocopt.solver.steps.interior_point import certificate, general_certificate, solve_box_qp, solve_qp

_IP, _PROX = QPSolver.INTERIOR_POINT.value, QPSolver.PROXSUITE.value
_FREE = 1e20  # proxsuite's "no bound" for the lifted variables y
#: A QP answer whose certificate is within this fraction of J is taken without asking
#: proxsuite for the whole QP: the solver's smallest decision threshold
#: (``SwitchingSettings.ftol``, a predicted decrease of 1e-8 |J|).
_ACCEPT = 1e-8
#: proxsuite's absolute accuracy: well below the interior point's certificate.
QP_EPS_ABS = 1e-9
#: proxsuite's iteration limit.
QP_MAX_ITER = 500
#: The interior point's answer is taken when its certificate bounds the gap to the optimal
#: QP value by ``IP_TOL * max(1, |J|)``: a tenth of ``SwitchingSettings.ftol``, the
#: smallest predicted decrease the solver acts on.
IP_TOL = 1e-9
#: Interior-point iteration cap: Mehrotra's method needs 15-25 here; beyond that it has
#: stalled and proxsuite takes over.
IP_MAX_ITER = 60
#: Where the interior point stalls, variables within this share of their box width of a
#: bound are fixed there and proxsuite solves for the rest (see ``_reduced_step``).
REDUCED_SHARE = 1e-3


def _aligned(shape: tuple[int, ...], align: int = 64) -> np.ndarray:
    """A zeroed float64 array whose data starts on an ``align``-byte boundary.

    proxsuite 0.8's results depend on the alignment of the input arrays: with numpy's
    ordinary 16-byte alignment the same QP gives answers that differ by ~1e-9 from one
    allocation to the next. Aligned inputs remove that part. The answers still vary
    with where proxsuite's own buffers fall, from call to call in one process as well as
    between processes: on a QP of ``mk2-random-06`` that the interior point left to
    proxsuite, eight fresh solves of the same arrays gave steps up to 3.6e-5 apart, and
    in the flat directions of a small eps such a difference grows to ~1e-2 in the step.
    A solve that reaches proxsuite is therefore not repeatable to the bit.
    """
    count = int(np.prod(shape))
    raw = np.zeros(count * 8 + align, dtype=np.uint8)
    offset = (-raw.ctypes.data) % align
    return raw[offset : offset + count * 8].view(np.float64).reshape(shape)


class QPRows:
    """Linear rows of the Gauss-Newton QP beside its box.

    Parameters
    ----------
    G : ndarray, shape (k, N m + 1); h : ndarray, shape (k,)
        Inequalities ``G dp <= h`` (linearised path constraints: ``G = dg/dp``,
        ``h = -g``).
    E : ndarray, shape (ne, N m + 1), optional; e : ndarray, shape (ne,), optional
        Equalities ``E dp = e`` (e.g. a terminal condition ``x_N + S dp = x_f``).
    rho : float
        Price of a unit of violation where the rows cannot all be met (elastic mode).
    """

    def __init__(self, G, h, E=None, e=None, rho: float = 10.0) -> None:
        self.G = np.asarray(G, float)
        self.h = np.asarray(h, float)
        self.E = None if E is None else np.asarray(E, float)
        self.e = None if e is None else np.asarray(e, float)
        self.rho = rho

    def __bool__(self) -> bool:
        return bool(self.G.shape[0] or (self.E is not None and self.E.shape[0]))


class GaussNewtonQP:
    """The Gauss-Newton QP of one solve: the interior point first (by default), then
    proxsuite dense QPs with box constraints (one for the whole QP, reused across
    iterations, and one for the reduced QP) for the QPs the interior point does not
    certify.

    ``last_solver`` names the solver of the last step, ``last_iterations`` its
    iterations (the interior point's best iterate, or proxsuite's count), ``counts`` the
    QPs each solver has answered.

    The interior point's answers repeat to the bit; proxsuite's do not (its results move
    with where its buffers fall in memory, see ``_aligned``), so a solve in which a QP
    reaches proxsuite can take another path when it is repeated.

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
        self.qp.settings.eps_abs = QP_EPS_ABS
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = QP_MAX_ITER
        self.qp.settings.verbose = False
        self._initialised = False
        self.last_status = None
        self.last_iterations = 0
        self.last_solver = None
        self._reduced: GaussNewtonQP | None = None  # see _reduced_step
        #: multipliers of the last step's inequality rows (empty without rows)
        self.last_multipliers = np.zeros(0)
        #: whether the last step with rows had to relax them (elastic mode)
        self.elastic = False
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
        rows: "QPRows | None" = None,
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
            ``IP_TOL * scale`` of the optimal QP value (default
            ``max(1, |r|_Q^2)``).
        rows : QPRows, optional
            Linear rows ``G dp <= h``, ``E dp = e`` (path constraints, terminal
            conditions). Their multipliers are left in ``last_multipliers``.
        """
        if rows is not None and rows:
            return self._rows_step(S, residual, weights, N, lower, upper, scale, rows)
        self.last_multipliers = np.zeros(0)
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
                           tol=IP_TOL, max_iter=IP_MAX_ITER)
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

    def _rows_step(self, S, residual, weights, N, lower, upper, scale, rows):
        """The step with linear rows: interior point, elastic if infeasible, proxsuite
        fallback; each answer judged by the duality-gap certificate."""
        if np.any(lower > upper):
            raise ValueError("Gauss-Newton box has lower > upper")
        if not (np.all(np.isfinite(S)) and np.all(np.isfinite(residual))
                and np.all(np.isfinite(rows.G)) and np.all(np.isfinite(rows.h))):
            self.last_status, self.last_solver, self.last_iterations = "non-finite input", None, 0
            self.last_multipliers = np.zeros(rows.G.shape[0])
            return np.zeros(self.nvar)
        if scale is None:
            scale = max(1.0, float(residual @ (weights * residual)))
        eps = self.settings.eps
        G, h, E, e = rows.G, rows.h, rows.E, rows.e
        # The interior point stops once its bound is within half the acceptance below: the
        # other half covers the rounding between its running bound and the certificate
        # recomputed at the returned x. (On the 96 QPs of the Panda move with joint limits
        # a bound of 1e-9 took 1.3x the time, spent in the last iterations, where the
        # Cholesky factor fails and the SVD takes over; it left 3 QPs to proxsuite
        # instead of 5.)
        res = solve_qp(S, residual, weights, N, eps, lower, upper, G, h, E, e, scale=scale,
                       tol=0.5 * _ACCEPT)
        feas = 1e-9 * max(1.0, float(np.abs(h).max(initial=0.0)))
        if res.infeasibility > max(feas, 1e-7):
            # the rows cannot be met within the box: elastic rows, one slack t_i >= 0 per
            # inequality with cost rho t_i (an exact penalty of the violation left)
            return self._elastic_step(S, residual, weights, N, lower, upper, scale, rows)
        self.last_multipliers = res.lam
        self.elastic = False
        if res.certified or (res.bound <= _ACCEPT * scale and res.infeasibility <= feas):
            # within the solver's smallest decision threshold, as on the box path: proxsuite
            # is not asked (on the Panda move with joint limits 11 of the 13 QPs that the
            # interior point left uncertified were there, at 0.3 s per proxsuite call)
            return self._answer(res.x, "interior-point", res.iterations)
        best = (res.bound + (0 if res.infeasibility <= feas else np.inf), res.x, res.lam,
                "interior-point", res.iterations)
        px = self._proxsuite_rows(S, residual, weights, N, lower, upper, rows, res.x)
        if px is not None:
            x, lam, nu, its, infeas = px
            b = general_certificate(S, residual, weights, N, eps, lower, upper, x, G, h, lam,
                                    E, e, nu)
            if infeas <= feas and b < best[0]:
                best = (b, x, lam, "proxsuite", its)
        bound, d, lam, solver, its = best
        self.last_multipliers = lam
        out = self._answer(d, solver, its)
        if not bound <= 1e-6 * scale:
            self.last_status = "not certified"
        return out

    def _elastic_step(self, S, residual, weights, N, lower, upper, scale, rows):
        G, h = rows.G, rows.h
        k = G.shape[0]
        nv = self.nvar
        rho = float(rows.rho)
        viol = np.maximum(-h, 0.0)
        S_ext = np.hstack((S, np.zeros((S.shape[0], k))))
        # the slacks sit before dt so that dt stays the last variable of the certificate
        cost = np.zeros(nv + k)
        cost[nv - 1] = N
        cost[nv:] = rho
        G_ext = np.hstack((G, -np.eye(k)))
        lo = np.concatenate((lower, np.zeros(k)))
        hi = np.concatenate((upper, viol + 1.0))
        E = None if rows.E is None else np.hstack((rows.E, np.zeros((rows.E.shape[0], k))))
        res = solve_qp(S_ext, residual, weights, N, self.settings.eps, lo, hi, G_ext, h, E,
                       rows.e, scale=scale, cost=cost)
        self.last_multipliers = res.lam
        self.elastic = True
        out = self._answer(res.x[:nv], "interior-point", res.iterations)
        if not res.certified:
            self.last_status = "not certified"
        return out

    def _proxsuite_rows(self, S, residual, weights, N, lower, upper, rows, start):
        """proxsuite dense on the lifted QP with rows (a new object: the working set changes
        size between iterations). Returns (x, lam, nu, iterations, infeasibility) or None."""
        nv, nx = self.nvar, self.nx
        G_all, h_all = rows.G, rows.h
        # proxsuite's dense KKT grows with the rows (1250 rows of a speed cruising at its
        # limit over every substep took minutes): hand it the 2 nv rows closest to
        # binding at the interior point's x; the answer is checked on all rows
        slack = h_all - G_all @ start
        keep = np.argsort(slack)[: 2 * nv]
        G, h = G_all[keep], h_all[keep]
        E = rows.E if rows.E is not None else np.zeros((0, nv))
        e = rows.e if rows.e is not None else np.zeros(0)
        k, ne = G.shape[0], E.shape[0]
        nz = nv + nx
        H = np.zeros((nz, nz))
        H[np.arange(nv), np.arange(nv)] = 2.0 * self.settings.eps
        H[np.arange(nv, nz), np.arange(nv, nz)] = 2.0 * weights
        g = np.zeros(nz)
        g[nv - 1] = N
        g[nv:] = 2.0 * weights * residual
        A = np.zeros((nx + ne, nz))
        A[:nx, :nv] = S
        A[:nx, nv:] = -np.eye(nx)
        A[nx:, :nv] = E
        b = np.concatenate((np.zeros(nx), e))
        C = np.zeros((k, nz))
        C[:, :nv] = G
        lb = np.concatenate((lower, np.full(nx, -_FREE)))
        ub = np.concatenate((upper, np.full(nx, _FREE)))
        try:
            qp = proxsuite.proxqp.dense.QP(nz, nx + ne, k, True)
            qp.settings.eps_abs = QP_EPS_ABS
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = QP_MAX_ITER
            qp.settings.verbose = False
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START
            qp.init(H, g, A, b, C, np.full(k, -_FREE), h, lb, ub)
            y = S @ start
            qp.solve(np.concatenate((start, y)), None, None)
        except Exception:  # pragma: no cover - proxsuite refuses the data
            return None
        x = np.clip(qp.results.x[:nv], lower, upper)
        lam = np.zeros(G_all.shape[0])
        lam[keep] = np.maximum(np.array(qp.results.z[:k]), 0.0)
        nu = np.array(qp.results.y[nx:])
        infeas = max(float(np.max(G_all @ x - h_all, initial=0.0)),
                     float(np.max(np.abs(E @ x - e), initial=0.0)))
        return x, lam, nu, int(qp.results.info.iter), infeas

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
        ``REDUCED_SHARE`` (1e-3) of their box width of a bound (all but
        11-20 of 401-801 on the MK2 at N = 80-160).
        Fixing those there leaves a dense QP of a few dozen variables, which proxsuite
        solves in a small fraction of the whole one's time; the caller judges the answer
        by the whole QP's certificate. dt stays free (it carries the objective's linear term).
        """
        near = REDUCED_SHARE * (upper - lower)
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

