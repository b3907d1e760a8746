"""The trust region of eq. 13 and the line search along a direction.

The paper's search has a fixed cost: 21 values ``alpha_j = alpha_max (1e-4)^(j/20)``, the
best ``alpha_l`` of them, then 21 values again in ``[alpha_{l+1}, alpha_{l-1}]``; every
trial point is clipped to the bounds and the lowest J wins. ``alpha_max`` is the largest
alpha that keeps ``|alpha du_ik| <= du_max_i`` and ``|alpha d dt| <= ddt_max``.

A backtracking search (try ``min(1, alpha_max)``, shrink until J decreases) is offered for
Gauss-Newton directions, whose natural length is 1, and a model search for CG directions:
backtracking from the minimiser of the Gauss-Newton model of J along the direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tocopt.options import LineSearchKind
from tocopt.solver.settings import LineSearchSettings
from tocopt.solver.steps.gradient import clip
from tocopt.solver.steps.objective import Evaluation, Objective


@dataclass
class LineSearchResult:
    """The outcome of one line search.

    ``alpha`` is 0 and ``point`` the start when no trial lowered J.
    """

    alpha: float
    point: Evaluation
    trials: int
    improved: bool


def trust_region_alpha(d: np.ndarray, du_max: np.ndarray, ddt_max: float, m: int) -> float:
    """Largest alpha with ``|alpha d_u| <= du_max`` (per joint) and ``|alpha d_dt| <= ddt_max``.

    Parameters
    ----------
    d : ndarray, shape (N m + 1,)
    du_max : ndarray, shape (m,)
        Largest control step per joint [N m].
    ddt_max : float
        Largest dt step [s].
    """
    du = np.abs(d[:-1]).reshape(-1, m).max(axis=0)
    ratios = [np.inf]
    nz = du > 0
    if np.any(nz):
        ratios.append(float(np.min(du_max[nz] / du[nz])))
    if d[-1] != 0:
        ratios.append(ddt_max / abs(float(d[-1])))
    return float(min(ratios))


def line_search(
    obj: Objective,
    start: Evaluation,
    d: np.ndarray,
    alpha_max: float,
    settings: LineSearchSettings,
    min_step: float = 0.0,
    linearize_first: bool | None = None,
) -> LineSearchResult:
    """Choose alpha along ``d`` from ``start`` (see module docstring).

    Parameters
    ----------
    min_step : float
        Backtracking stops once ``|alpha d|`` falls below this: a step that short counts
        as no step for the switching rule, so trying it is wasted work.
    linearize_first : bool or None
        Overrides ``settings.linearize_first`` for this search.
    """
    if not np.isfinite(alpha_max) or alpha_max <= 0 or not np.any(d):
        return LineSearchResult(0.0, start, 0, False)
    if settings.kind in (LineSearchKind.BACKTRACKING, LineSearchKind.MODEL):
        alpha0 = 1.0 if settings.kind == LineSearchKind.BACKTRACKING else model_alpha(obj, start, d)
        lin_first = settings.linearize_first if linearize_first is None else linearize_first
        return _backtracking(obj, start, d, min(alpha0, alpha_max), settings, min_step, lin_first)
    return _grid(obj, start, d, alpha_max, settings)


def model_alpha(obj: Objective, start: Evaluation, d: np.ndarray) -> float:
    """Minimiser of ``J(p + alpha d)`` with x_N linearised: ``-g.d / (2 |S d|_Q^2)``.

    Needs ``start`` with its linearisation; infinite when the model is flat along d.
    """
    if start.lin is None or start.gradient is None:
        return np.inf
    slope = float(start.gradient @ d)
    Sd = start.lin.final_state_jacobian() @ d
    curv = 2.0 * float(Sd @ (obj.weights * Sd))
    if slope >= 0:
        return 0.0
    return -slope / curv if curv > 0 else np.inf


def _trial(
    obj: Objective, start: Evaluation, d: np.ndarray, alpha: float, with_jacobians: bool = False
) -> Evaluation:
    p = clip(start.p + alpha * d, obj.lower, obj.upper)
    return obj.linearize(p) if with_jacobians else obj.evaluate(p)


def _grid(obj, start, d, alpha_max, settings) -> LineSearchResult:
    n = settings.trials
    alphas = alpha_max * settings.span ** (np.arange(n) / (n - 1))
    evals = [_trial(obj, start, d, a) for a in alphas]
    Js = np.array([e.J for e in evals])
    Js[~np.isfinite(Js)] = np.inf
    best = int(np.argmin(Js))
    best_alpha, best_eval = alphas[best], evals[best]
    count = n
    if settings.refine > 0:
        ratio = settings.span ** (1.0 / (n - 1))
        hi = alphas[best - 1] if best > 0 else alphas[0]
        lo = alphas[best + 1] if best + 1 < n else alphas[-1] * ratio
        # `refine` new values strictly inside [lo, hi]: both ends were tried already
        fine = np.geomspace(lo, hi, settings.refine + 2)[1:-1]
        for a in fine:
            e = _trial(obj, start, d, a)
            count += 1
            if np.isfinite(e.J) and e.J < best_eval.J:
                best_alpha, best_eval = a, e
    if not best_eval.J < start.J:
        return LineSearchResult(0.0, start, count, False)
    return LineSearchResult(float(best_alpha), best_eval, count, True)


def _backtracking(obj, start, d, alpha0, settings, min_step, lin_first) -> LineSearchResult:
    """Shrink alpha until J decreases.

    After a failed trial the next alpha minimises the quadratic through J(0), its slope
    along d and J(alpha), kept within [alpha / 10, factor * alpha] (Nocedal & Wright,
    sec. 3.5); plain halving where the slope is not known.
    """
    alpha = alpha0
    if not (np.isfinite(alpha) and alpha > 0):
        return LineSearchResult(0.0, start, 0, False)
    norm = float(np.linalg.norm(d))
    slope = float(start.gradient @ d) if start.gradient is not None else np.nan
    count = 0
    for count in range(1, settings.max_trials + 1):
        if alpha * norm < min_step:
            break
        e = _trial(obj, start, d, alpha, with_jacobians=lin_first and count == 1)
        if np.isfinite(e.J) and e.J < start.J:
            return LineSearchResult(alpha, e, count, True)
        shrunk = settings.factor * alpha
        if np.isfinite(e.J) and slope < 0:
            curvature = (e.J - start.J - slope * alpha) / alpha**2
            if curvature > 0:
                shrunk = min(max(-slope / (2.0 * curvature), 0.1 * alpha), shrunk)
        alpha = shrunk
    return LineSearchResult(0.0, start, count, False)
