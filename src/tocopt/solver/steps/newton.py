"""The Newton step on the Lagrangian: the curvature the Gauss-Newton model lacks.

The Gauss-Newton model of J has no curvature in the null space of S = dx_N/dp beyond
``eps``: the second derivative of x_N, weighted by the multipliers of the terminal
condition, is missing there (``benchmarks/suite/curvature.py`` measures it). Where that
curvature matters its steps are cut to alpha ~ 0.01 by the line search for hundreds of
iterations. This step supplies it on the free variables:

    min_d  N d_dt + 1/2 d^T H d     s.t.   x_N + S d = x_f,   g + G d <= 0,
                                           lower <= p + d <= upper

the SQP step of the discrete problem with the terminal condition as a linearised
equality and the path constraints' working set (:mod:`tocopt.problem.constraints`) as linearised
inequalities. Only the variables clear of their bounds move, and those at a bound whose
multiplier has the wrong sign (:func:`released_variables`); the others stay where the
Gauss-Newton steps put them. On those free variables

- lambda, the terminal multipliers, and mu >= 0, those of the rows within ten times their
  tolerance of binding, solve ``N e_dt + S_F^T lambda + G_F^T mu = 0`` in least squares;
- H is the Hessian of the Lagrangian ``lambda^T x_N(p) + mu^T g(p)``: forward differences
  of the exact ``S^T lambda + G^T mu`` along each free variable, one linearisation each;
- H's eigenvalues are raised to at least ``2 eps`` (the Gauss-Newton QP's own floor), so
  the QP is convex; the interior point of :mod:`tocopt.solver.steps.interior_point` solves
  it, with its certificate. (proxsuite dense did not solve 24 of the 213 such QPs of a
  run of the benchmark suite, and called those with rows primal infeasible where they
  are not: 7 of 7 on the UR5 move ``ur5-random-04`` with its joint limits.)

The solver tries it where Gauss-Newton steps keep being cut (:func:`newton_due`) and
keeps it only if J (with the path constraints' violation priced in) falls. Where the
whole step misses the goal by x_N's second-order term, the same QP with the goal shifted
by that miss (:func:`newton_correction_residual`) is tried before the step is halved. Every
function here is pure but for the linearisations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

__all__ = ["free_variables", "released_variables", "terminal_multipliers",
           "lagrange_multipliers", "lagrangian_hessian", "reweighted_hessian", "newton_step",
           "newton_due", "newton_cut", "newton_correction_residual", "newton_reach_now",
           "least_norm_correction", "NewtonStep", "NEWTON_CUT_CONSTRAINED", "NEWTON_REACH",
           "NEWTON_FAR_AFTER", "NEWTON_CORRECTION", "NEWTON_BOX_RETRIES", "NEWTON_RESTORATION",
           "NEWTON_SHARE", "NEWTON_RELEASE", "NEWTON_REUSE"]

#: ``GaussNewtonSettings.newton_cut`` on a problem with path constraints (joint limits,
#: clearance): there the Gauss-Newton steps are also cut while the rows' active set
#: changes, which the Newton step does not mend, and each try costs more.
NEWTON_CUT_CONSTRAINED = 0.1
#: Until ``NEWTON_FAR_AFTER`` iterations, the Newton step is tried only once every state's
#: fixed-step residual is within this many times its tolerance (``PenaltySettings``'
#: ``tol_position``, ``tol_velocity``): 1e-2 rad and rad/s with the default tolerances.
#: Further out the step is rarely kept, and a rejected try costs one linearisation per
#: free variable. Also the distance ``SolverSettings.abandon_after`` judges a start by.
NEWTON_REACH = 100.0
#: Once a start has run this many iterations, the Newton step is tried beyond
#: ``NEWTON_REACH`` as well (:func:`newton_reach_now`): a start still outside the reach by
#: then is creeping anyway.
NEWTON_FAR_AFTER = 100
#: Where the whole Newton step is rejected, its second-order correction
#: (:func:`newton_correction_residual`: one QP and one rollout) is tried once before the
#: step is halved: the whole step lands on the linearised goal, but x_N's second-order term
#: along it misses the goal and the penalty rejects it (the Maratos effect).
NEWTON_CORRECTION = True
#: Where the Newton step and its halvings down to 1/32 are all rejected, up to this many
#: steps of the same QP in a box a quarter of the last tried step's size, each taken whole
#: if J falls: a smaller box gives another direction where the Lagrangian is flat on the
#: free set's null space.
NEWTON_BOX_RETRIES = 3
#: In a run from a start on the goal (``'projected'``), a rejected Newton trial is first
#: restored onto the goal by up to this many least-norm Newton steps
#: (:func:`least_norm_correction`), each cutting the weighted squared residual at least in
#: half, until every state is within a tenth of its tolerance; the restored point is kept
#: if its J is below the current one.
NEWTON_RESTORATION = 8
#: Variables within this share of their range from a bound stay fixed in the Newton step
#: (unless released, ``NEWTON_RELEASE``).
NEWTON_SHARE = 1e-6
#: A variable at a bound joins the Newton step's free set where the Lagrangian's gradient
#: there points inside the box by more than ``NEWTON_RELEASE * N`` (N: the objective's
#: slope in dt): the bound's multiplier has the wrong sign (:func:`released_variables`).
NEWTON_RELEASE = 1e-6
#: A Newton step within this many iterations of the last one, on the same free variables
#: (and rows), re-weights that step's second differences of S (and G) by its own
#: multipliers instead of differencing again; a step that is not kept clears them.
NEWTON_REUSE = 10


def free_variables(p: np.ndarray, lower: np.ndarray, upper: np.ndarray, share: float) -> np.ndarray:
    """Indices of the variables more than ``share`` of their range from both bounds."""
    margin = share * (upper - lower)
    return np.flatnonzero((p - lower > margin) & (upper - p > margin))


def released_variables(p: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                       free: np.ndarray, gradient: np.ndarray, tol: float) -> np.ndarray:
    """The variables at a bound (not in ``free``) that the Lagrangian would move inside.

    ``gradient`` (N m + 1,): the Lagrangian's gradient ``N e_dt + S^T lambda (+ G^T mu)``
    at p with the multipliers of the free set. At a KKT point it is >= 0 at a lower bound
    and <= 0 at an upper one (the bound's multiplier); a component of the other sign,
    beyond ``tol``, says that bound does not bind: the variable belongs in the free set
    (an active-set release, Nocedal & Wright sec. 16.5). Returns their indices."""
    mid = 0.5 * (lower + upper)
    bound = np.ones(p.size, bool)
    bound[free] = False
    wrong = np.where(p < mid, gradient < -tol, gradient > tol)
    return np.flatnonzero(bound & wrong)


def terminal_multipliers(S: np.ndarray, N: int, free: np.ndarray) -> np.ndarray:
    """lambda (n,) with ``N e_dt + S_F^T lambda`` least in norm over the free set F.

    S (n, N m + 1), dt its last column; lambda = 0 where dt is not free (the objective's
    gradient then vanishes on F)."""
    g = np.zeros(S.shape[1])
    g[-1] = N
    return -np.linalg.lstsq(S[:, free].T, g[free], rcond=None)[0]


def lagrange_multipliers(S: np.ndarray, G: np.ndarray, N: int,
                         free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """lambda (n,) and mu (k,) >= 0 with ``N e_dt + S_F^T lambda + G_F^T mu`` least in
    norm over the free set F (bounded least squares).

    S (n, N m + 1); G (k, N m + 1), the rows ``g(p) <= 0`` that may bind. Without rows
    it is :func:`terminal_multipliers`."""
    if G.shape[0] == 0:
        return terminal_multipliers(S, N, free), np.zeros(0)
    from scipy.optimize import lsq_linear

    n, k = S.shape[0], G.shape[0]
    g = np.zeros(S.shape[1])
    g[-1] = N
    A = np.hstack((S[:, free].T, G[:, free].T))
    lb = np.concatenate((np.full(n, -np.inf), np.zeros(k)))
    x = lsq_linear(A, -g[free], bounds=(lb, np.full(n + k, np.inf))).x
    return x[:n], x[n:]


def lagrangian_hessian(jacobian: Callable[[np.ndarray], object], p: np.ndarray,
                       S: np.ndarray, lam: np.ndarray, free: np.ndarray,
                       widths: np.ndarray, rel_step: float = 1e-6,
                       G: np.ndarray | None = None, mu: np.ndarray | None = None,
                       keep: dict | None = None) -> np.ndarray:
    """H (|F|, |F|): the Hessian of ``lambda^T x_N + mu^T g`` on the free variables.

    ``jacobian(p)`` returns S at p, or with rows ``(S, G)`` (exact, analytic; the solver
    holds the substep count at p's, as S changes with it). Column j is
    ``((S(p + h e_j) - S(p))^T lambda + (G(p + h e_j) - G(p))^T mu) / h`` with
    ``h = rel_step max(1, width_j)``: one ``jacobian`` call per free variable (the
    solver's relinearises only the intervals from the perturbed one on), truncation error
    O(h). Symmetrised. With ``keep`` (a dict) the differences themselves are stored there (``keep["S"]`` (|F|, n, |F|), ``keep["G"]`` (|F|, k, |F|) or None), so
    that :func:`reweighted_hessian` can give H for other multipliers without them."""
    H = np.empty((free.size, free.size))
    DS = DG = None
    if keep is not None:
        DS = np.empty((free.size, S.shape[0], free.size))
        DG = None if G is None else np.empty((free.size, G.shape[0], free.size))
    for a, j in enumerate(free):
        h = rel_step * max(1.0, float(widths[j]))
        q = p.copy()
        q[j] += h
        if G is None:
            dS = (jacobian(q)[:, free] - S[:, free]) / h
            H[:, a] = dS.T @ lam
        else:
            Sq, Gq = jacobian(q)
            dS = (Sq[:, free] - S[:, free]) / h
            dG = (Gq[:, free] - G[:, free]) / h
            H[:, a] = dS.T @ lam + dG.T @ mu
            if DG is not None:
                DG[a] = dG
        if DS is not None:
            DS[a] = dS
    if keep is not None:
        keep["S"], keep["G"] = DS, DG
    return 0.5 * (H + H.T)


def reweighted_hessian(DS: np.ndarray, lam: np.ndarray, DG: np.ndarray | None = None,
                       mu: np.ndarray | None = None) -> np.ndarray:
    """H from the differences :func:`lagrangian_hessian` keeps: column a is
    ``DS[a]^T lambda + DG[a]^T mu``, symmetrised. Shapes: DS (|F|, n, |F|), lam (n,),
    DG (|F|, k, |F|), mu (k,)."""
    H = np.einsum("ain,i->na", DS, lam)
    if DG is not None and DG.shape[1]:
        H = H + np.einsum("akn,k->na", DG, mu)
    return 0.5 * (H + H.T)


@dataclass(frozen=True)
class NewtonStep:
    """d (N m + 1,), zero off the free set; ``solved``: the interior point's answer meets
    the terminal equality and the rows (see :func:`newton_step`)."""

    d: np.ndarray
    solved: bool


def newton_step(S: np.ndarray, residual: np.ndarray, N: int, H: np.ndarray,
                free: np.ndarray, lower: np.ndarray, upper: np.ndarray, floor: float,
                rows: tuple[np.ndarray, np.ndarray] | None = None, scale: float = 1.0,
                tol: float = 5e-9) -> NewtonStep:
    """The SQP step on the free set: min N d_dt + d^T H d / 2, S_F d_F = -r, box, and
    with ``rows = (G, h)`` (G (k, N m + 1), h (k,)) also ``G_F d_F <= h``.

    ``lower``/``upper`` (N m + 1,) bound d itself (the variable bounds minus p). H's
    eigenvalues below ``floor`` are raised to it. The interior point of
    :mod:`tocopt.solver.steps.interior_point` solves it, stopping once its certificate is
    within ``tol * scale`` (``scale``: the size of J); ``solved`` says that the terminal
    equality and the rows hold within 1e-7. The step is judged by J alone, so a feasible
    answer is taken even where the certificate stops short of tol."""
    from tocopt.solver.steps.interior_point import solve_qp

    nv = S.shape[1]
    w, V = np.linalg.eigh(H)
    g = np.zeros(free.size)
    if free.size and free[-1] == nv - 1:
        g[-1] = N
    # 1/2 d^T V max(w, floor) V^T d written as |C d|^2 / 2 + (floor / 2) |d|^2: the
    # interior point's (r + S x)^T W (r + S x) + eps |x|^2 with r = 0 and W = 1/2
    C = np.sqrt(np.maximum(w - floor, 0.0))[:, None] * V.T
    G, h = rows if rows is not None else (np.zeros((0, nv)), np.zeros(0))
    res = solve_qp(C, np.zeros(free.size), np.full(free.size, 0.5), N, 0.5 * floor,
                   lower[free], upper[free], G=G[:, free], h=h, E=S[:, free],
                   e=-np.asarray(residual, float), scale=scale, tol=tol, cost=g)
    d = np.zeros(nv)
    solved = bool(res.infeasibility <= 1e-7 and np.all(np.isfinite(res.x)))
    if solved:
        d[free] = res.x
    return NewtonStep(d, solved)


def least_norm_correction(S: np.ndarray, residual: np.ndarray, p: np.ndarray,
                          lower: np.ndarray, upper: np.ndarray, unit: np.ndarray,
                          free: np.ndarray, passes: int = 4) -> np.ndarray:
    """The smallest step onto the linearised goal: d (nv,) with ``S_F d_F = -r`` and
    ``|d_F / unit_F|`` least (least squares where the goal is out of reach), 0 off F.

    S (n, nv) = dx_N/dp, ``residual`` (n,) = x_N - x_f; ``p``, ``lower``, ``upper``
    (nv,) the point and its bounds; ``unit`` (nv,) each variable's natural size (a
    joint's torque bound [N m]), so that a joint with a small bound is not the cheap way
    to the goal; ``free`` (nv,) bool, the variables that may move. A variable the step
    would push past a bound leaves F and the step is solved again, at most ``passes``
    times in all (the last step may still cross a bound: the caller clips). This is the
    Gauss-Newton step of the terminal condition alone, the restoration of a feasible-path
    method (the generalised reduced gradient's, Nocedal & Wright sec. 15.6): near a
    point on the goal it converges quadratically where the penalty's step, which also
    trades the goal for t_f, is cut by x_N's curvature."""
    free = np.array(free, bool)
    d = np.zeros(p.size)
    for _ in range(max(1, int(passes))):
        if not free.any():
            return np.zeros(p.size)
        z = np.linalg.lstsq(S[:, free] * unit[free], -np.asarray(residual, float),
                            rcond=1e-12)[0]
        d = np.zeros(p.size)
        d[free] = z * unit[free]
        out = free & ((p + d < lower) | (p + d > upper))
        if not out.any():
            break
        free &= ~out
    return d


def newton_correction_residual(trial_residual: np.ndarray, S: np.ndarray,
                               d: np.ndarray) -> np.ndarray:
    """The residual to give :func:`newton_step` again for its second-order correction.

    The whole step d (N m + 1,) was meant to land on the goal (``r + S d = 0``) but its
    final state missed it by ``trial_residual`` (n,): x_N's second-order term along d,
    which a penalty on the miss then prices above what the step gains (the Maratos
    effect; Nocedal & Wright, sec. 15.4 and 18.3). The same QP with the condition
    ``S d' = -(trial_residual - S d)`` keeps the step's gain and also cancels that
    term: what its rollout misses by is of higher order (17-60x less on the two-link
    arm of the unit test)."""
    return np.asarray(trial_residual, float) - S @ d


def newton_cut(settings, constrained: bool) -> float:
    """The alpha below which a Gauss-Newton step counts as cut for :func:`newton_due`:
    ``settings.newton_cut``, or :data:`NEWTON_CUT_CONSTRAINED` on a problem with path
    constraints (``settings``: a :class:`tocopt.GaussNewtonSettings`)."""
    return float(NEWTON_CUT_CONSTRAINED if constrained else settings.newton_cut)


def newton_reach_now(reach: np.ndarray, iteration: int, far_after: int | None) -> np.ndarray:
    """The reach (n,) :func:`newton_due` applies at this iteration of a start: ``reach``,
    or no bound at all (inf) once ``far_after`` iterations have run (None: never). A
    start still outside the reach by then is creeping anyway, and the Newton step may
    get it there; a try that is not kept doubles the wait."""
    if far_after is not None and iteration >= far_after:
        return np.full_like(np.asarray(reach, float), np.inf)
    return np.asarray(reach, float)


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
