"""The Gauss-Newton box QP by a primal-dual interior point that uses its structure.

    min_x  N x_dt + (r + S x)^T W (r + S x) + eps |x|^2    s.t.  lo <= x <= hi

S is n x (N m + 1) with n = 2 m rows, so the Hessian ``2 (eps I + S^T W S)`` is a
diagonal plus a rank-n term. A generic dense QP solver factors it as an (N m)^2 matrix
and, because eps is tiny, needs hundreds of augmented-Lagrangian iterations on this
nearly linear program (proxsuite: 200-1000 per QP on the MK2, 13 ms at N = 20 and about
1 s at N = 80). Mehrotra's predictor-corrector needs 15-25 iterations whatever the size,
and each Newton system ``(Dg + 2 S^T W S) dx = b`` (Dg diagonal) is solved in
O(N m n^2) through a thin SVD of the scaled n x (N m) matrix
``B = sqrt(2W) S Dg^-1/2``:

    (Dg + 2 S^T W S)^-1 = Dg^-1/2 (I - V diag(s^2 / (1 + s^2)) V^T) Dg^-1/2,

which stays accurate where ``Dg`` spans twenty orders of magnitude (a Cholesky factor of
the n x n Woodbury matrix does not: it loses all digits once eps / W < 1e-12).

The result carries a certificate that depends on x alone: by convexity,
``value(x) - value(x*) <= grad(x).(x - x*)``, at most

    bound(x) = sum_j (x_j - lo_j) max(grad_j, 0) + (hi_j - x_j) max(-grad_j, 0).

The solve reports success only when that bound is below ``tol * scale``; otherwise the
caller (:class:`tocopt.solver.steps.gauss_newton.GaussNewtonQP`) asks proxsuite and keeps
the answer with the best bound. Near the MK2's optimum the interior point stalls 1e-9 to
1e-7 of J short of the optimum on some QPs (more of them as N grows), and those go to
proxsuite. (The interior point's own duality gap is no certificate here: its
multipliers lose their digits once the slacks fall below ~1e-10.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_factor
from scipy.linalg.lapack import dpotrs

__all__ = ["BoxQPResult", "solve_box_qp", "certificate", "QPResult", "solve_qp",
           "general_certificate"]


@dataclass(frozen=True)
class BoxQPResult:
    """x (N m + 1,), whether ``bound <= tol * scale``, the interior-point iteration that
    gave x (before any polish), and the bound on ``value(x) - optimal value`` at the
    returned x (same units as J; see the module docstring). The bound is itself
    evaluated in floating point: the exact one can exceed it by ~1e-16 of
    ``sum_j width_j (|S|^T 2W |r + S x|)_j``, about 4e-10 of J at worst on random QPs."""

    x: np.ndarray
    certified: bool
    iterations: int
    bound: float


def _max_step(a: float, v: np.ndarray, dv: np.ndarray) -> float:
    """The largest step <= a along dv that keeps v + step dv >= 0 (fraction to the boundary)."""
    neg = dv < 0
    return min(a, float(np.min(-v[neg] / dv[neg]))) if neg.any() else a


def solve_box_qp(
    S: np.ndarray,
    residual: np.ndarray,
    weights: np.ndarray,
    N: int,
    eps: float,
    lower: np.ndarray,
    upper: np.ndarray,
    scale: float,
    tol: float = 1e-9,
    max_iter: int = 60,
) -> BoxQPResult:
    """Solve the Gauss-Newton QP; see the module docstring.

    Parameters
    ----------
    S : ndarray, shape (n, N m + 1)
    residual : ndarray, shape (n,)
        r = x_N - x_f.
    weights : ndarray, shape (n,)
        Diagonal of W, > 0.
    N : int
        Coefficient of the last variable (d dt) in the objective.
    eps : float
        > 0.
    lower, upper : ndarray, shape (N m + 1,)
        Box, lower <= upper; equal entries are fixed variables.
    scale : float
        The size of J the bound is judged against (> 0).
    tol : float
        Relative bound required for ``certified``.
    max_iter : int
    """
    if np.any(lower > upper):
        raise ValueError("box QP: lower > upper")
    if not (
        np.all(np.isfinite(S)) and np.all(np.isfinite(residual)) and np.all(np.isfinite(weights))
        and np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.isfinite(eps)
    ):
        raise ValueError("box QP: non-finite input")
    nv = S.shape[1]
    S_all = S
    g_full = np.zeros(nv)
    g_full[-1] = N
    # Fixed variables (a zero-width box: a bound the trust region pins) are eliminated:
    # their columns move into the residual and no mask is needed in the loop.
    fixed = upper - lower <= 1e-14 * np.maximum(1.0, np.abs(lower))
    x_full = np.array(lower, dtype=float)
    if fixed.all():
        b = _bound(S, residual, 2.0 * weights, g_full, eps, lower, upper, x_full)
        return BoxQPResult(x_full, bool(b <= tol * scale), 0, b)
    free = ~fixed
    if fixed.any():
        r = residual + S[:, fixed] @ lower[fixed]
        S, lo, hi, g = S[:, free], lower[free], upper[free], g_full[free]
    else:
        r, lo, hi, g = residual, lower, upper, g_full
    two_w = 2.0 * weights
    B0 = np.sqrt(two_w)[:, None] * S

    def gradient(x):
        return _gradient(S, r, two_w, g, eps, x)

    x = 0.5 * (lo + hi)
    # Slacks are kept as variables of their own: recomputing x - lo would round to 0 once
    # x is within 1e-16 |x| of a bound.
    s1 = 0.5 * (hi - lo)
    s2 = s1.copy()
    grad = gradient(x)
    z0 = max(1.0, float(np.abs(grad).max()))
    z1 = np.maximum(grad, 0.0) + z0
    z2 = np.maximum(-grad, 0.0) + z0
    best = (np.inf, x, 0, s1, s2)
    for iterations in range(max_iter + 1):
        bound = float(s1 @ np.maximum(grad, 0.0) + s2 @ np.maximum(-grad, 0.0))
        if bound < best[0]:
            best = (bound, x, iterations, s1, s2)
        # stop when certified, at the iteration limit, or when rounding has taken over
        # (the bound has not improved for three iterations)
        if (
            bound <= tol * scale
            or iterations == max_iter
            or iterations - best[2] >= 3
            or not np.isfinite(bound)
        ):
            break
        gap = float(s1 @ z1 + s2 @ z2)
        mu = gap / (2 * x.size)
        D = 2.0 * eps + z1 / s1 + z2 / s2
        Dh = 1.0 / np.sqrt(D)
        _, sig, Vt = np.linalg.svd(B0 * Dh, full_matrices=False)
        keep = 1.0 / (1.0 + sig * sig)

        def newton_solve(b):
            return Dh * _inverse_apply(Vt, keep, Dh * b)

        def direction(t1, t2):
            rhs = t1 / s1 - t2 / s2 - grad
            dx = newton_solve(rhs)
            for _ in range(2):  # iterative refinement against the full operator
                dx += newton_solve(rhs - D * dx - S.T @ (two_w * (S @ dx)))
            dz1 = (t1 - z1 * dx) / s1 - z1
            dz2 = (t2 + z2 * dx) / s2 - z2
            return dx, dz1, dz2

        def steplen(dx, dz1, dz2):
            return _max_step(1.0, np.concatenate((s1, s2, z1, z2)),
                             np.concatenate((dx, -dx, dz1, dz2)))

        # predictor (affine scaling), then Mehrotra's corrector
        dx, dz1, dz2 = direction(0.0, 0.0)
        a = steplen(dx, dz1, dz2)
        gap_aff = float((s1 + a * dx) @ (z1 + a * dz1) + (s2 - a * dx) @ (z2 + a * dz2))
        sigma = (gap_aff / gap) ** 3
        dx, dz1, dz2 = direction(sigma * mu - dx * dz1, sigma * mu + dx * dz2)
        a = steplen(dx, dz1, dz2)
        a = min(1.0, 0.995 * a)
        x = x + a * dx
        s1 = s1 + a * dx
        s2 = s2 - a * dx
        z1 = z1 + a * dz1
        z2 = z2 + a * dz2
        grad = gradient(x)
    # The loop's bound is measured with the slacks, which drift from x - lo, hi - x by
    # rounding; where the gradient is large a few ulps there exceed the tolerance. The
    # certificate is therefore recomputed at the returned point.
    _, x, it, s1, s2 = best
    x = np.clip(x, lo, hi)
    bound = _bound(S, r, two_w, g, eps, lo, hi, x)
    if bound > tol * scale and np.isfinite(bound):
        # Polish: put the variables the interior point has brought near a bound onto it
        # and solve for the rest exactly; keep the best result by its bound. Which slacks
        # count as "near" is not sharp at a degenerate optimum, so three cuts are tried.
        for cut in (1e-2, 1e-3, 1e-4):
            xp = _polish(S, r, two_w, g, eps, lo, hi, s1, s2, cut)
            bp = _bound(S, r, two_w, g, eps, lo, hi, xp)
            if bp < bound:
                bound, x = bp, xp
    x_full[free] = x
    # over all variables: a nearly fixed one (width <= 1e-14 |lo|) still contributes
    bound = _bound(S_all, residual, two_w, g_full, eps, lower, upper, x_full)
    return BoxQPResult(x_full, bool(bound <= tol * scale), it, bound)


def certificate(S, residual, weights, N, eps, lower, upper, x) -> float:
    """The bound of the module docstring on ``value(x) - optimal value`` for any x in the
    box (same arguments as :func:`solve_box_qp`)."""
    g = np.zeros(S.shape[1])
    g[-1] = N
    return _bound(S, residual, 2.0 * weights, g, eps, lower, upper, x)


def _bound(S, r, two_w, g, eps, lo, hi, x):
    """The convexity bound of the module docstring at x.

    (Computing the gradient in long double changes it by less than 1 % on the MK2's
    uncertified QPs: what remains there is the interior point's own stall, not rounding.)
    """
    grad = _gradient(S, r, two_w, g, eps, x)
    return float((x - lo) @ np.maximum(grad, 0.0) + (hi - x) @ np.maximum(-grad, 0.0))


def _gradient(S, r, two_w, g, eps, x):
    """Gradient of ``g.x + (r + S x)^T W (r + S x) + eps |x|^2``, two_w = 2 diag(W)."""
    return 2.0 * eps * x + S.T @ (two_w * (r + S @ x)) + g


def _polish(S, r, two_w, g, eps, lo, hi, s1, s2, cut):
    """The minimiser with the variables whose slack is below ``cut`` of their box width
    fixed at that bound (clipped to the box).

    The free ones solve ``(2 eps I + S_F^T 2W S_F) x_F = -(g_F + S_F^T 2W (r + S_A x_A))``
    through the same SVD as the Newton steps.
    """
    width = hi - lo
    at_lo = (s1 <= s2) & (s1 < cut * width)
    at_hi = (s2 < s1) & (s2 < cut * width)
    xp = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
    F = ~(at_lo | at_hi)
    if F.any():
        SF = S[:, F]
        rhs = -(g[F] + SF.T @ (two_w * (r + S @ xp)))
        c = 1.0 / np.sqrt(2.0 * eps)
        _, sig, Vt = np.linalg.svd(np.sqrt(two_w)[:, None] * SF * c, full_matrices=False)
        xp[F] = c * _inverse_apply(Vt, 1.0 / (1.0 + sig * sig), c * rhs)
    return np.clip(xp, lo, hi)


def _inverse_apply(Vt, keep, u):
    """``(I + B^T B)^-1 u`` from the thin SVD ``B = U diag(s) Vt``, ``keep = 1 / (1 + s^2)``.

    Written as ``u_perp + V (keep * V^T u)`` rather than ``u - V ((1 - keep) V^T u)``: when
    V is square (as many free variables as rows, as in :func:`_polish` near an optimum)
    the null-space part ``u - V V^T u`` is exactly zero and is not formed, and the range
    part keeps its digits where the other form cancels catastrophically (s ~ 1e9 on the
    MK2: relative error 2e-16 instead of 40). With more columns than rows the null-space
    part still cancels; the Newton steps refine against the full operator for that.
    """
    c = Vt @ u
    out = Vt.T @ (keep * c)
    if Vt.shape[0] < Vt.shape[1]:
        out += u - Vt.T @ c
    return out


# --------------------------------------------------------------------------- general rows
@dataclass(frozen=True)
class QPResult:
    """The constrained QP's answer: x (N m + 1,), multipliers ``lam`` (k,) >= 0 of the
    inequality rows and ``nu`` (ne,) of the equality rows, ``bound`` on
    ``value(x) - optimal value`` (see :func:`general_certificate`), ``infeasibility``
    ``max(max(G x - h, 0), |E x - e|)``, and whether both are within tolerance."""

    x: np.ndarray
    lam: np.ndarray
    nu: np.ndarray
    certified: bool
    iterations: int
    bound: float
    infeasibility: float


def general_certificate(S, residual, weights, N, eps, lower, upper, x, G=None, h=None,
                        lam=None, E=None, e=None, nu=None, cost=None) -> float:
    """A bound on ``value(x) - optimal value`` of the QP with rows ``G x <= h``, ``E x = e``
    and the box, from any multipliers ``lam >= 0`` and ``nu`` (a dual-feasible point).

    Weak duality on the QP's linearisation at x: for every feasible y,
    ``f(y) >= f(x) + grad(x).(y - x)``, and the minimum of that linear function over the
    feasible set is at least its Lagrangian dual at (lam, nu), minimised over the box in
    closed form. The gap is

        lam.(h - G x) + nu.(e - E x) + sum_j (x_j - lo_j) max(a_j, 0) + (hi_j - x_j) max(-a_j, 0)

    with ``a = grad(x) + G^T lam + E^T nu``; without rows it is :func:`certificate`. For
    x inside the box it bounds ``f(x) - f*`` whenever x is feasible (and ``f(x) - bound
    <= f*`` always). ``cost`` (nv,) replaces the linear term ``N x_dt`` if given.
    """
    two_w = 2.0 * weights
    g = _cost(S.shape[1], N, cost)
    a = _gradient(S, residual, two_w, g, eps, x)
    out = 0.0
    if G is not None and G.shape[0]:
        lam = np.maximum(lam, 0.0)
        a = a + G.T @ lam
        out += float(lam @ (h - G @ x))
    if E is not None and E.shape[0]:
        a = a + E.T @ nu
        out += float(nu @ (e - E @ x))
    return out + float((x - lower) @ np.maximum(a, 0.0) + (upper - x) @ np.maximum(-a, 0.0))


def _cost(nv, N, cost):
    if cost is not None:
        return np.asarray(cost, float)
    g = np.zeros(nv)
    g[-1] = N
    return g


def _refit_multipliers(S, residual, weights, N, eps, lower, upper, x, G, h, lam, E, e, nu,
                       cost=None):
    """Multipliers that make the certificate at x tight: least squares on the stationarity
    of the variables clear of their bounds, over the rows active at x (lam >= 0).

    The interior point's own multipliers lose digits as the slacks vanish; x is usually
    far better than they are.
    """
    from scipy.optimize import lsq_linear, nnls

    two_w = 2.0 * weights
    g = _cost(S.shape[1], N, cost)
    grad = _gradient(S, residual, two_w, g, eps, x)
    width = np.maximum(upper - lower, 1e-300)
    free = (x - lower > 1e-6 * width) & (upper - x > 1e-6 * width)
    k = 0 if G is None else G.shape[0]
    ne = 0 if E is None else E.shape[0]
    if k:
        scale_g = np.maximum(np.abs(G).max(axis=1), 1e-300)
        act = (h - G @ x) <= 1e-6 * scale_g * np.maximum(1.0, np.abs(x).max())
    else:
        act = np.zeros(0, bool)
    cols = []
    if act.any():
        cols.append(G[act][:, free].T)
    if ne:
        cols.append(E[:, free].T)
    if not cols or not free.any():
        return lam, nu
    A = np.hstack(cols)
    na = int(act.sum())
    try:
        if ne == 0:
            # Lawson-Hanson: milliseconds at these sizes (lsq_linear's BVLS took seconds
            # on some degenerate UR5 QPs)
            sol_x = nnls(A, -grad[free], maxiter=50 * A.shape[1])[0]
        else:
            lb = np.concatenate((np.zeros(na), np.full(ne, -np.inf)))
            ub = np.full(na + ne, np.inf)
            sol_x = lsq_linear(A, -grad[free], bounds=(lb, ub), method="trf",
                               lsmr_tol="auto", max_iter=200).x
    except Exception:  # pragma: no cover - a degenerate least-squares problem
        return lam, nu
    lam2 = np.zeros(k)
    lam2[act] = sol_x[:na]
    nu2 = sol_x[na:] if ne else nu
    return lam2, nu2


def _solve_qp(
    S: np.ndarray,
    residual: np.ndarray,
    weights: np.ndarray,
    N: int,
    eps: float,
    lower: np.ndarray,
    upper: np.ndarray,
    G: np.ndarray | None = None,
    h: np.ndarray | None = None,
    E: np.ndarray | None = None,
    e: np.ndarray | None = None,
    scale: float = 1.0,
    tol: float = 1e-9,
    feas_tol: float = 1e-9,
    max_iter: int = 80,
    cost: np.ndarray | None = None,
) -> QPResult:
    """The Gauss-Newton QP with general rows, by Mehrotra's predictor-corrector:

        min_x  N x_dt + (r + S x)^T W (r + S x) + eps |x|^2
        s.t.   lo <= x <= hi,   G x <= h  (k rows),   E x = e  (ne rows)

    The Newton matrix is ``Dg + [S; G]^T diag(2W, z/s) [S; G]``: the same diagonal plus a
    low-rank term as in :func:`solve_box_qp`, now of rank ``n + k``, factored by Cholesky
    in the scaled form ``I + C^T C`` (the thin SVD of C where that factor fails) and
    refined against the full operator; equality rows are eliminated by their ``ne x ne``
    Schur complement. The start is infeasible in the rows (their slacks are variables);
    the box is kept strictly. The answer is certified by :func:`general_certificate` with
    the interior point's multipliers, or where they fall short with multipliers refitted
    at x, whichever is tighter, and by ``infeasibility <= feas_tol * max(1, |h|, |e|)``.

    Shapes: S (n, nv), residual (n,), weights (n,), lower/upper (nv,), G (k, nv), h (k,),
    E (ne, nv), e (ne,). ``cost`` (nv,) replaces the linear term ``N x_dt`` if given
    (elastic slack variables carry their own).
    """
    nv = S.shape[1]
    G = np.zeros((0, nv)) if G is None else np.asarray(G, float)
    h = np.zeros(0) if h is None else np.asarray(h, float)
    E = np.zeros((0, nv)) if E is None else np.asarray(E, float)
    e = np.zeros(0) if e is None else np.asarray(e, float)
    if np.any(lower > upper):
        raise ValueError("QP: lower > upper")
    arrays = (S, residual, weights, lower, upper, G, h, E, e)
    if not all(np.all(np.isfinite(a)) for a in arrays) or not np.isfinite(eps):
        raise ValueError("QP: non-finite input")
    k, ne = G.shape[0], E.shape[0]
    g_full = _cost(nv, N, cost)
    two_w = 2.0 * weights
    fixed = upper - lower <= 1e-14 * np.maximum(1.0, np.abs(lower))
    x_full = np.array(lower, dtype=float)
    free = ~fixed
    r = residual + S[:, fixed] @ lower[fixed]
    Sf, lo, hi, g = S[:, free], lower[free], upper[free], g_full[free]
    Gf, hf = G[:, free], h - G[:, fixed] @ lower[fixed]
    Ef, ef = E[:, free], e - E[:, fixed] @ lower[fixed]
    feas_scale = feas_tol * max(1.0, float(np.abs(h).max(initial=0.0)),
                                float(np.abs(e).max(initial=0.0)))

    def finish(x, lam, nu, its):
        x_full[free] = np.clip(x, lo, hi)
        args = (S, residual, weights, N, eps, lower, upper, x_full)
        b1 = general_certificate(*args, G, h, lam, E, e, nu, cost=g_full)
        if not b1 <= tol * scale:
            # (where the interior point's own multipliers already certify x, the
            # least-squares refit would only cost time)
            lam2, nu2 = _refit_multipliers(*args, G, h, lam, E, e, nu, cost=g_full)
            b2 = general_certificate(*args, G, h, lam2, E, e, nu2, cost=g_full)
            if b2 < b1:
                b1, lam, nu = b2, lam2, nu2
        infeas = 0.0
        if k:
            infeas = max(infeas, float(np.max(G @ x_full - h, initial=0.0)))
        if ne:
            infeas = max(infeas, float(np.abs(E @ x_full - e).max()))
        ok = bool(b1 <= tol * scale and infeas <= feas_scale)
        return QPResult(x_full.copy(), np.maximum(lam, 0.0), nu, ok, its, b1, infeas)

    if not free.any():
        return finish(np.zeros(0), np.zeros(k), np.zeros(ne), 0)

    B0 = np.vstack((np.sqrt(two_w)[:, None] * Sf, Gf))
    n_s = Sf.shape[0]
    STS = Sf.T @ (two_w[:, None] * Sf)  # constant over the iterations

    def gradient(x):
        return _gradient(Sf, r, two_w, g, eps, x)

    # Start next to x = 0, the current iterate: wherever the iterate meets the constraints
    # it meets their linearised rows (h >= 0), so the start is nearly feasible and the
    # infeasible phase of a start at the box's centre is skipped; the rows' multipliers
    # start at the scale of the gradient, as the box's do (on the Panda move with joint
    # limits: 45 -> 29 iterations per QP)
    x = np.clip(0.0, lo + 0.05 * (hi - lo), hi - 0.05 * (hi - lo))
    s1 = x - lo
    s2 = hi - x
    s3 = np.maximum(hf - Gf @ x, 1e-1)
    grad = gradient(x)
    z0 = max(1.0, float(np.abs(grad).max()))
    z1 = np.maximum(grad, 0.0) + z0
    z2 = np.maximum(-grad, 0.0) + z0
    z3 = np.full(k, z0)
    nu = np.zeros(ne)
    best = None
    count = 2 * x.size + k
    last_it = 0
    for it in range(max_iter + 1):
        rg = Gf @ x + s3 - hf
        re = Ef @ x - ef
        infeas = max(float(np.max(np.abs(rg), initial=0.0)), float(np.max(np.abs(re), initial=0.0)))
        # the box's convexity bound, the rows' complementarity and their infeasibility
        a = grad + Gf.T @ z3 + Ef.T @ nu
        bound = float(s1 @ np.maximum(a, 0.0) + s2 @ np.maximum(-a, 0.0) + s3 @ z3)
        merit = bound + (0.0 if infeas <= feas_scale else np.inf)
        if best is None or merit < best[0] or (not np.isfinite(best[0]) and infeas < best[5]):
            best = (merit, x, z3, nu, it, infeas)
        last_it = it
        if (merit <= tol * scale or it == max_iter or not np.isfinite(bound)
                or (np.isfinite(best[0]) and it - best[4] >= 4)):
            break
        gap = float(s1 @ z1 + s2 @ z2 + s3 @ z3)
        mu = gap / count
        D = 2.0 * eps + z1 / s1 + z2 / s2
        Dh = 1.0 / np.sqrt(D)
        w3 = z3 / s3
        # The Newton matrix scaled to I + C^T C, C = diag(sqrt(2W), sqrt(w3)) [S; G] Dh,
        # factored by Cholesky: a tenth of the cost of the SVD of C. It loses the digits
        # the SVD keeps where C's singular values exceed ~1e8; the two refinement steps
        # against the full operator below recover them, and the certificate judges the
        # answer either way. Only where the factor fails (the rows' z / s beyond ~1e9 in
        # the last iterations) does the SVD take over.
        Gw = np.sqrt(w3)[:, None] * Gf
        M = STS + Gw.T @ Gw
        M *= np.outer(Dh, Dh)
        M.flat[:: x.size + 1] += 1.0
        chol = None
        if np.all(np.isfinite(M)):
            try:
                chol = cho_factor(M, lower=True, check_finite=False)
            except np.linalg.LinAlgError:
                chol = None
            if chol is not None and not np.all(np.isfinite(chol[0])):
                chol = None
        if chol is None:
            rowscale = np.concatenate((np.ones(n_s), np.sqrt(w3)))
            C = (rowscale[:, None] * B0) * Dh
            _, sig, Vt = np.linalg.svd(C, full_matrices=False)
            keep = 1.0 / (1.0 + sig * sig)

            def minv(b):
                return Dh * _inverse_apply(Vt, keep, Dh * b)
        else:
            factor = chol[0]

            def minv(b):
                # LAPACK's triangular solves directly: scipy's cho_solve wrapper costs
                # more than the solve at these sizes (it is called ~70 times a QP)
                return Dh * dpotrs(factor, Dh * b, lower=1)[0]

        def op(dx):
            return D * dx + Sf.T @ (two_w * (Sf @ dx)) + Gf.T @ (w3 * (Gf @ dx))

        def msolve(b):
            dx = minv(b)
            for _ in range(2):
                dx += minv(b - op(dx))
            return dx

        MinvEt = np.column_stack([msolve(col) for col in Ef]) if ne else None
        if ne:
            K = Ef @ MinvEt

        def direction(t1, t2, t3):
            # (the dual residual's G^T z3 cancels against the -z3 in dz3)
            rhs = t1 / s1 - t2 / s2 - grad - Ef.T @ nu - Gf.T @ ((t3 + z3 * rg) / s3)
            base = msolve(rhs)
            if ne:
                try:
                    dnu = np.linalg.solve(K, Ef @ base + re)
                except np.linalg.LinAlgError:
                    # dependent equality rows (a terminal condition on fewer free
                    # variables than states): the least-squares multiplier step
                    dnu = np.linalg.lstsq(K, Ef @ base + re, rcond=None)[0]
                dx = base - MinvEt @ dnu
            else:
                dnu = np.zeros(0)
                dx = base
            dz1 = (t1 - z1 * dx) / s1 - z1
            dz2 = (t2 + z2 * dx) / s2 - z2
            ds3 = -(rg + Gf @ dx)
            dz3 = (t3 - z3 * ds3) / s3 - z3
            return dx, dz1, dz2, ds3, dz3, dnu

        def steplen(dx, dz1, dz2, ds3, dz3):
            return _max_step(1.0, np.concatenate((s1, s2, z1, z2, s3, z3)),
                             np.concatenate((dx, -dx, dz1, dz2, ds3, dz3)))

        dx, dz1, dz2, ds3, dz3, dnu = direction(0.0, 0.0, np.zeros(k))
        a = steplen(dx, dz1, dz2, ds3, dz3)
        gap_aff = float((s1 + a * dx) @ (z1 + a * dz1) + (s2 - a * dx) @ (z2 + a * dz2)
                        + (s3 + a * ds3) @ (z3 + a * dz3))
        sigma = (gap_aff / gap) ** 3
        dx, dz1, dz2, ds3, dz3, dnu = direction(
            sigma * mu - dx * dz1, sigma * mu + dx * dz2, sigma * mu - ds3 * dz3)
        a = min(1.0, 0.995 * steplen(dx, dz1, dz2, ds3, dz3))
        x = x + a * dx
        s1 = s1 + a * dx
        s2 = s2 - a * dx
        s3 = s3 + a * ds3
        z1 = z1 + a * dz1
        z2 = z2 + a * dz2
        z3 = z3 + a * dz3
        nu = nu + a * dnu
        grad = gradient(x)
    _, xb, zb, nub, itb, _ = best
    return finish(xb, zb, nub, itb)


def solve_qp(S, residual, weights, N, eps, lower, upper, G=None, h=None, E=None, e=None,
             scale=1.0, tol=1e-9, feas_tol=1e-9, max_iter=80, cost=None) -> QPResult:
    """The Gauss-Newton QP with general rows, by Mehrotra's predictor-corrector:

        min_x  N x_dt + (r + S x)^T W (r + S x) + eps |x|^2
        s.t.   lo <= x <= hi,   G x <= h  (k rows),   E x = e  (ne rows)

    See :func:`_solve_qp` for the method. Slacks that vanish overflow ``z / s`` in the
    last iterations; the iteration keeps its best iterate by the certificate, so those
    floating-point warnings are silenced here.
    """
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        return _solve_qp(S, residual, weights, N, eps, lower, upper, G, h, E, e, scale=scale,
                         tol=tol, feas_tol=feas_tol, max_iter=max_iter, cost=cost)
