"""The step QP of the lifted method, condensed onto dp and solved by proxsuite.

    min_dp  N ddt + 1/2 sum_k z_k^T H_k z_k + nu |s|_1,   z_k = P_k dp + (ex_k, 0, 0)
    s.t.    S dp + r_lift = s,   lower <= dp <= upper

(:mod:`tocopt.solver.lifted.condensing` for S, r_lift, P_k; H_k the blocks of
:class:`tocopt.solver.lifted.hessian.BlockBFGS`). The goal is a linearised equality, not
a penalty; it is elastic (Fletcher's S-l1-QP: the slack s, split into its positive and
negative parts, priced at the merit's weight nu), so that a linearisation whose goal is
out of reach within the trust region still gives the step that comes nearest, and the
multipliers stay within nu. Where the goal is reachable and nu exceeds the multipliers,
s = 0 and the step is the equality-constrained one. The multipliers of the eliminated node equations follow by the backward
recursion of the uncondensed QP's stationarity in dx_k,
``lambda_{k-1} = A_k^T lambda_k + (H_k z_k)_x``, from the goal's, ``lambda_{N-1}``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

from tocopt.solver.lifted.condensing import Condensed, block_maps

__all__ = ["LiftedStep", "condensed_qp", "solve_step"]

#: proxsuite's absolute tolerance on the step QP's KKT conditions
QP_EPS = 1e-12


@dataclass(frozen=True)
class LiftedStep:
    """A solved step QP.

    Attributes
    ----------
    dp : ndarray, shape (N m + 1,)
        The step of the controls and dt.
    dX : ndarray, shape (N, n)
        The node steps (row 0 zero).
    multipliers : ndarray, shape (N, n)
        ``lambda_k`` of interval k's equation (its defect; the goal for k = N - 1), in
        the sign of ``L = N dt + sum_k lambda_k^T (F_k - x_{k+1})``: ``-lambda_{N-1}``
        is the sensitivity of the optimal t_f to the goal x_f [s per unit of state].
    predicted : float
        The QP's objective at dp (the model's change of t_f plus curvature) [s].
    goal_gap : ndarray, shape (n,)
        The linearised goal residual after the step, ``S dp + r_lift`` (the slack; zero
        where the goal is reachable).
    solved : bool
        Whether proxsuite reported the QP solved.
    """

    dp: np.ndarray
    dX: np.ndarray
    multipliers: np.ndarray
    predicted: float
    goal_gap: np.ndarray
    solved: bool


def condensed_qp(cond: Condensed, blocks: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, g, P)``: the condensed Hessian (nv, nv), linear term (nv,) and block maps."""
    N, n, nv = cond.Sx.shape
    P = block_maps(cond, m)
    HP = np.matmul(blocks, P)  # (N, nz, nv)
    H = np.einsum("kai,kaj->ij", P, HP)
    H = 0.5 * (H + H.T)
    g = np.einsum("kai,ka->i", HP[:, :n], cond.ex)
    g[-1] += N
    return H, g, P


def solve_step(cond: Condensed, blocks: np.ndarray, A: np.ndarray, m: int,
               lower: np.ndarray, upper: np.ndarray, nu: float = np.inf,
               rows: tuple | None = None) -> LiftedStep:
    """Solve the step QP (see the module). ``blocks`` (N, nz, nz), ``A`` (N, n, n) the
    interval Jacobians (for the multipliers), ``lower``/``upper`` (nv,) the box on dp,
    ``nu`` > 0 the price of the goal's slack [s per unit of state] (inf: no slack, the
    goal a hard equality); ``rows`` (C (k, nv), u (k,)): linearised path rows
    ``C dp <= u``, or None."""
    N, n, nv = cond.Sx.shape
    H, g, P = condensed_qp(cond, blocks, m)
    elastic = np.isfinite(nu)
    if elastic:
        # variables [dp, s+, s-]: S dp - s+ + s- = -r_lift, s+- >= 0 at price nu
        ns = 2 * n
        H = np.pad(H, ((0, ns), (0, ns)))
        g = np.concatenate((g, np.full(ns, nu)))
        E = np.hstack((cond.S, -np.eye(n), np.eye(n)))
        lo = np.concatenate((lower, np.zeros(ns)))
        hi = np.concatenate((upper, np.full(ns, 1e20)))
    else:
        E, lo, hi = cond.S, lower, upper
    C = u_in = l_in = None
    k_in = 0
    if rows is not None:
        C, u_in = rows
        k_in = C.shape[0]
        if elastic:
            C = np.hstack((C, np.zeros((k_in, 2 * n))))
        l_in = np.full(k_in, -1e20)
    qp = proxsuite.proxqp.dense.QP(H.shape[0], n, k_in, True)
    qp.settings.eps_abs = QP_EPS
    qp.settings.eps_rel = 0.0
    qp.settings.max_iter = 5_000
    qp.settings.verbose = False
    qp.init(H, g, E, -cond.r_lift, C, l_in, u_in, lo, hi)
    qp.solve()
    res = qp.results
    solved = res.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    dp = np.clip(np.array(res.x[:nv]), lower, upper)
    # z_k = P_k dp + (ex_k, 0, 0)
    Z = P @ dp
    Z[:, :n] += cond.ex
    lam = np.empty((N, n))
    lam[-1] = res.y
    for k in range(N - 1, 0, -1):
        lam[k - 1] = A[k].T @ lam[k] + (blocks[k] @ Z[k])[:n]
    predicted = float(g[:nv] @ dp + 0.5 * dp @ H[:nv, :nv] @ dp)
    gap = cond.S @ dp + cond.r_lift
    return LiftedStep(dp, Z[:, :n].copy(), lam, predicted, gap, bool(solved))
