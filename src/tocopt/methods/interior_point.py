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
caller (:class:`tocopt.methods.gauss_newton.GaussNewtonQP`) asks proxsuite and keeps
the answer with the best bound. Near the MK2's optimum the interior point stalls 1e-9 to
1e-7 of J short of the optimum on some QPs (more of them as N grows), and those go to
proxsuite. (The interior point's own duality gap is no certificate here: its
multipliers lose their digits once the slacks fall below ~1e-10.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BoxQPResult", "solve_box_qp", "certificate"]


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

    def max_step(a, v, dv):
        neg = dv < 0
        return min(a, float(np.min(-v[neg] / dv[neg]))) if neg.any() else a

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

        # predictor (affine scaling), then Mehrotra's corrector
        dx, dz1, dz2 = direction(0.0, 0.0)
        a = max_step(max_step(max_step(max_step(1.0, s1, dx), s2, -dx), z1, dz1), z2, dz2)
        gap_aff = float((s1 + a * dx) @ (z1 + a * dz1) + (s2 - a * dx) @ (z2 + a * dz2))
        sigma = (gap_aff / gap) ** 3
        dx, dz1, dz2 = direction(sigma * mu - dx * dz1, sigma * mu + dx * dz2)
        a = max_step(max_step(max_step(max_step(1.0, s1, dx), s2, -dx), z1, dz1), z2, dz2)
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
