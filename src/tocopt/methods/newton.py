"""The Newton step on the Lagrangian: the curvature the Gauss-Newton model lacks.

The Gauss-Newton model of J has no curvature in the null space of S = dx_N/dp beyond
``eps``: the second derivative of x_N, weighted by the multipliers of the terminal
condition, is missing there (``benchmarks/suite/curvature.py`` measures it). Where that
curvature matters its steps are cut to alpha ~ 0.01 by the line search for hundreds of
iterations. This step supplies it on the free variables:

    min_d  N d_dt + 1/2 d^T H d     s.t.   x_N + S d = x_f,   lower <= p + d <= upper

the SQP step of the discrete problem with the terminal condition as a linearised
equality. Only the variables clear of their bounds move (the others stay where the
Gauss-Newton steps put them), and on those

- lambda, the terminal multipliers, solve ``N e_dt + S_F^T lambda = 0`` in least squares;
- H is the Hessian of the Lagrangian ``lambda^T x_N(p)``: forward differences of the exact
  ``S^T lambda`` along each free variable, one linearisation each;
- H's eigenvalues are raised to at least ``2 eps`` (the Gauss-Newton QP's own floor), so
  the QP is convex; proxsuite (dense, box constraints) solves it.

The solver tries it where Gauss-Newton steps keep being cut (:func:`newton_due`) and
keeps it only if J falls. Every function here is pure but for the linearisations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["free_variables", "terminal_multipliers", "lagrangian_hessian", "newton_step",
           "newton_due", "NewtonStep"]


def free_variables(p: np.ndarray, lower: np.ndarray, upper: np.ndarray, share: float) -> np.ndarray:
    """Indices of the variables more than ``share`` of their range from both bounds."""
    margin = share * (upper - lower)
    return np.flatnonzero((p - lower > margin) & (upper - p > margin))


def terminal_multipliers(S: np.ndarray, N: int, free: np.ndarray) -> np.ndarray:
    """lambda (n,) with ``N e_dt + S_F^T lambda`` least in norm over the free set F.

    S (n, N m + 1), dt its last column; lambda = 0 where dt is not free (the objective's
    gradient then vanishes on F)."""
    g = np.zeros(S.shape[1])
    g[-1] = N
    return -np.linalg.lstsq(S[:, free].T, g[free], rcond=None)[0]


def lagrangian_hessian(jacobian: Callable[[np.ndarray], np.ndarray], p: np.ndarray,
                       S: np.ndarray, lam: np.ndarray, free: np.ndarray,
                       widths: np.ndarray, rel_step: float = 1e-6) -> np.ndarray:
    """H (|F|, |F|): the Hessian of ``lambda^T x_N`` on the free variables.

    ``jacobian(p)`` returns S at p (exact, analytic; the solver holds the substep count
    at p's, as S changes with it). Column j is
    ``(S(p + h e_j) - S(p))^T lambda / h`` with ``h = rel_step max(1, width_j)``: one
    linearisation per free variable, truncation error O(h). Symmetrised."""
    H = np.empty((free.size, free.size))
    for a, j in enumerate(free):
        h = rel_step * max(1.0, float(widths[j]))
        q = p.copy()
        q[j] += h
        H[:, a] = (jacobian(q)[:, free] - S[:, free]).T @ lam / h
    return 0.5 * (H + H.T)


@dataclass(frozen=True)
class NewtonStep:
    """d (N m + 1,), zero off the free set; ``solved``: proxsuite's status."""

    d: np.ndarray
    solved: bool


def newton_step(S: np.ndarray, residual: np.ndarray, N: int, H: np.ndarray,
                free: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                floor: float, eps_abs: float = 1e-10, max_iter: int = 1000) -> NewtonStep:
    """The SQP step on the free set: min N d_dt + d^T H d / 2, S_F d_F = -r, box.

    ``lower``/``upper`` (N m + 1,) bound d itself (the variable bounds minus p). H's
    eigenvalues below ``floor`` are raised to it."""
    import proxsuite

    nv = S.shape[1]
    w, V = np.linalg.eigh(H)
    Hc = (V * np.maximum(w, floor)) @ V.T
    g = np.zeros(free.size)
    if free.size and free[-1] == nv - 1:
        g[-1] = N
    Sf = S[:, free]
    qp = proxsuite.proxqp.dense.QP(free.size, Sf.shape[0], 0, box_constraints=True)
    qp.settings.eps_abs = eps_abs
    qp.settings.max_iter = max_iter
    qp.settings.verbose = False
    qp.init(Hc, g, Sf, -np.asarray(residual, float), None, None, None,
            lower[free], upper[free])
    qp.solve()
    d = np.zeros(nv)
    solved = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    x = np.asarray(qp.results.x)
    if solved and np.all(np.isfinite(x)):
        d[free] = np.clip(x, lower[free], upper[free])
    else:
        solved = False
    return NewtonStep(d, bool(solved))


def newton_due(alphas: Sequence[float], since_attempt: int, wait: int, cut: float,
               residual: np.ndarray, reach: np.ndarray) -> bool:
    """Try the Newton step now? When the final state is within ``reach`` of the goal
    (``|r_i| <= reach_i`` for every state: far from it the linearised terminal condition
    is poor and the step is not kept, at one linearisation per free variable), the last
    ``wait`` Gauss-Newton line searches all ended below ``alpha = cut`` (the model fails
    along its own steps) and ``wait`` iterations have passed since the last attempt.
    ``alphas``: the stage's Gauss-Newton alphas, oldest first. ``wait = 0``: never."""
    if wait <= 0 or since_attempt < wait or len(alphas) < wait:
        return False
    if not np.all(np.abs(residual) <= reach):
        return False
    return all(a < cut for a in alphas[-wait:])

