"""Typed solver settings, with the paper's constants as documented defaults.

``SolverSettings.paper()`` reproduces section 3 of the paper exactly: 3 conjugate-gradient
iterations, then Gauss-Newton until the step is below 1e-5, the 21 + 21 log-spaced line
search on every iteration, ``eps = 1e-3``, trust region ``u_max / 2`` and 0.5 s.
``SolverSettings()`` (the default) keeps the same method and switching rule but tries the
Gauss-Newton step at full length first and the CG step at the minimiser of the
Gauss-Newton model along it (backtracking from there: a few rollouts per iteration instead
of 42), and uses ``eps = 1e-8`` (see :class:`GaussNewtonSettings`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Literal

import numpy as np

from ._validate import bounded_number, whole_number
from .choices import JacobianMethod, LineSearchKind, QPSolver, SolverMethod
from .errors import InputError

__all__ = [
    "LineSearchSettings",
    "TrustRegionSettings",
    "GaussNewtonSettings",
    "SwitchingSettings",
    "PenaltySettings",
    "StoppingSettings",
    "SolverSettings",
]


@dataclass(frozen=True)
class LineSearchSettings:
    """How the step size alpha along a direction is chosen.

    Parameters
    ----------
    kind : {'grid', 'backtracking', 'model'}
        ``'grid'`` is the paper's fixed-cost search: ``trials`` values
        ``alpha_j = alpha_max * span**(j / (trials - 1))``, then ``refine`` values in the
        neighbourhood of the best. ``'backtracking'`` tries ``alpha = min(1, alpha_max)``
        and shrinks it by ``factor`` until J decreases (at most ``max_trials``).
        ``'model'`` backtracks from the minimiser of the Gauss-Newton model of J along the
        direction, ``alpha = -g.d / (2 |S d|_Q^2)`` (for CG directions, whose length says
        nothing about the step).
    trials : int
        First-pass trials of the grid search (paper: 21).
    refine : int
        Refined trials around the best (paper: 21).
    span : float
        Smallest alpha as a fraction of alpha_max (paper: 1e-4).
    factor : float
        Backtracking shrink factor.
    max_trials : int
        Backtracking trial limit.
    """

    kind: Literal["grid", "backtracking", "model"] = "grid"
    trials: int = 21
    refine: int = 21
    span: float = 1e-4
    factor: float = 0.5
    max_trials: int = 12
    linearize_first: bool = True
    """Backtracking and model searches: evaluate the first trial with its Jacobians, so
    that when it is accepted (the usual case) the next iteration's linearisation is
    already done."""
    expand: float | None = None
    """Gauss-Newton backtracking: start at ``min(1, expand * alpha_prev)``, alpha_prev the
    previous Gauss-Newton step's accepted alpha (1 after a failed search), and evaluate
    that first trial with its Jacobians. ``None``: start at 1, with Jacobians only while
    full steps are being accepted. Where the arm's nonlinearity cuts Gauss-Newton steps
    to alpha ~ 0.1 for many iterations (globalisation on the MK2, singular wrist motions
    of the UR5 and Panda), starting at 1 costs a rejected trial and a separate
    linearisation every iteration (``benchmarks/defaults.py`` compares 2 with ``None``)."""


@dataclass(frozen=True)
class TrustRegionSettings:
    """Eq. 13: ``|alpha du_ik| <= du_fraction * u_max_i`` and ``|alpha d dt| <= ddt_max``.

    ``u_max_i`` is ``max(|u_lower_i|, |u_upper_i|)``.
    """

    du_fraction: float = 0.5
    ddt_max: float = 0.5


@dataclass(frozen=True)
class GaussNewtonSettings:
    """The Gauss-Newton QP: ``eps I`` added to the quadratic term.

    The paper sets ``eps = 1e-3`` (the ``paper`` preset). On singular arcs J is nearly
    flat in the directions the final state does not see (the null space of S, 24 of the
    MK2's 101 directions at its optimum), and there ``eps`` alone limits the step to
    ``-g / (2 eps)``: with 1e-3 the MK2 solve creeps (J falls by ~1e-5 per iteration).
    Of 1e-6, 1e-7 and 1e-8, the default 1e-8 needs the fewest iterations on every README
    case (half of 1e-7's on the UR5 and the Panda; ``benchmarks/defaults.py`` prints
    them); it still keeps the QP strictly convex, and the trust region and the line
    search bound the step. Smaller eps makes the QP more LP-like, and proxsuite needs
    more iterations for it.

    ``qp_solver``: ``"interior-point"`` (default) tries
    :func:`tocopt.methods.interior_point.solve_box_qp` first, which uses the rank-n
    structure of the Hessian (15-25 iterations of O(N m n^2)) and certifies its value
    to 1e-9 |J|, a tenth of the smallest predicted decrease the solver acts on
    (``SwitchingSettings.ftol``). Where it stalls short of that (near convergence, in the
    flat directions of a small eps), proxsuite solves the QP with the interior point's
    clear bounds fixed, then if need be the whole QP, and the answer with the best
    certificate is taken (accepted without the whole QP within 1e-8 |J|).
    ``"proxsuite"`` uses proxsuite only. ``qp_eps_abs`` and ``qp_max_iter`` are
    proxsuite's.
    """

    eps: float = 1e-8
    qp_eps_abs: float = 1e-9
    qp_max_iter: int = 500
    qp_solver: str = QPSolver.INTERIOR_POINT.value
    ip_tol: float = 1e-9
    """The interior point's answer is taken when its certificate bounds the gap to the
    optimal QP value by ``ip_tol * max(1, |J|)``: a tenth of ``SwitchingSettings.ftol``,
    the smallest predicted decrease the solver acts on."""
    ip_max_iter: int = 60
    """Interior-point iteration cap: Mehrotra's method needs 15-25 here; beyond that it has
    stalled and proxsuite takes over."""
    reduced_share: float = 1e-3
    """Where the interior point stalls, variables within this share of their box width of a
    bound are fixed there and proxsuite solves for the rest: nearly all of them sit that
    close, so the reduced QP is small."""
    second_order_correction: bool = False
    """Where the first trial of a Gauss-Newton step is rejected, try it once more with the
    final state pulled back to the model's prediction ``r + alpha S d`` by a min-norm
    change of the free controls (same S, one rollout), before alpha is cut. The steps
    are cut because x_N bends away from its linearisation along the model's null space
    (the Lagrangian curvature the Gauss-Newton model lacks)."""
    newton_wait: int = 2
    """After this many Gauss-Newton iterations in a row whose line search ended below
    ``alpha = newton_cut``, try one Newton step on the Lagrangian
    (:mod:`tocopt.methods.newton`: the SQP step with the terminal condition as a
    linearised equality and the curvature of x_N on the free variables, one
    linearisation per free variable); kept if J falls, and after a step that is not kept
    the wait doubles (at most 16x). 0: never (the paper preset). With path constraints
    (joint limits, clearance) their working set enters as linearised rows and the rows
    near binding bring their curvature (on the 12 UR5 and Panda moves of the suite with
    their URDF limits on: iterations 1832 -> 751, CPU 48 -> 21 s, all converged where one
    hit the limit; t_f 0.01-0.05 % higher on four, which meet the terminal state exactly
    instead of within its tolerance). On the 52 suite
    problems with a reference (wait, cut): (3, 0.1) converged 47, median / 90th
    percentile of iterations 48 / 250, CPU 136 s; (2, 0.1) 48, 36 / 180, 138 s; (3, 0.3)
    48, 36 / 165, 158 s; (2, 0.3) 48, 36 / 149, 149 s; (3, 0.5) without the early stage
    end: 47, 40 / 303. Without the step: 44, 48 / 500, 138 s."""
    newton_cut: float = 0.3
    """The line-search alpha below which a Gauss-Newton step counts as cut (see
    ``newton_wait``). The Gauss-Newton line search starts at twice the last alpha, so
    where the model fails its accepted alphas alternate between c and 2c (0.056, 0.11,
    0.056, ... for 25 iterations on ``mk2-random-05``, the goal already within its
    tolerance): with the cut at 0.1 two in a row below it are rare. At 0.3, with the
    Newton step's second-order correction, on the 52 suite problems (two pairs of runs
    against 0.1): iterations median 38 -> 30, 90th percentile 86 -> 82, converged 49 ->
    50, the same 44 within 0.1 % of the best-known t_f, CPU per problem 0.96x and 1.01x
    at the median; on 32 fresh moves iterations median 30 -> 26.5, CPU 57.0 -> 58.6 s,
    t_f within 0.007 %. On problems with path constraints ``newton_cut_constrained``
    applies instead."""
    newton_cut_constrained: float = 0.1
    """``newton_cut`` on a problem with path constraints (joint limits, clearance). There
    the Gauss-Newton steps are also cut while the rows' active set changes, which the
    Newton step does not mend, and each try costs more (S and the rows' G differenced
    together): on the 12 UR5 and Panda suite moves with their URDF limits on, a cut of
    0.3 took iterations 735 -> 643 but CPU 23.2 -> 32.5 s (``panda-random-05``: 11 Newton
    steps kept against 1, 114 -> 127 iterations, 4.5 -> 11.3 s)."""
    newton_reach: float = 100.0
    """Until ``newton_far_after`` iterations, the Newton step is tried only once every
    state's fixed-step residual is within this many times its tolerance
    (``PenaltySettings.tol_position``, ``tol_velocity``): 1e-2 rad and rad/s by default.
    Further out it was not kept on the suite (rejected at residuals of 1.1e-2 to 1.5,
    kept at 4.5e-3 and below), and a rejected try costs one linearisation per free
    variable (1.2 s on the MK2 paper case)."""
    newton_far_after: int | None = 100
    """Once a start has run this many iterations, the Newton step is tried beyond
    ``newton_reach`` as well (:func:`tocopt.methods.newton.newton_reach_now`); None:
    never. A start still creeping by then pays for the tries that are not kept (one
    linearisation per free variable; each doubles the wait before the next, up to 32
    Gauss-Newton iterations). On ``chain-09`` of the benchmark suite the residual
    hovered at 1.0-1.1e-2, just outside the reach, for 300 iterations: it converged in
    475-500 iterations or hit the limit, and converges in 120 with this. On the 52 suite
    problems and 32 fresh moves no t_f changed; ``mk2-nofriction`` 212 -> 159
    iterations; the two moves that stay far to the limit (``panda-random-06``,
    ``panda-fresh-04``) took 1.1-1.5x their CPU. The suite's CPU total, the two
    variants run side by side: 145.6 -> 141.9 s."""
    newton_correction: bool = True
    """Where the whole Newton step is rejected, try once its second-order correction
    before alpha is cut: the same QP with the terminal condition shifted by the final
    state's miss (:func:`tocopt.methods.newton.newton_correction_residual`), one QP and
    one rollout. The whole step lands on the linearised goal, but x_N's second-order
    term along it misses the goal by ~|d|^2, and the penalty prices that miss above the
    step's gain (the Maratos effect): on ``ur5-random-04`` the whole step ended 2.5e-4
    from the goal, halving it left 1/4 of that, and steps of alpha = 1/8 were kept 34
    times over 110 iterations. Corrected, the step lands (|r| 3e-6) and the move
    converges in 59 iterations instead of 153."""
    newton_box_retries: int = 3
    """Where the Newton step and its halvings down to 1/32 are all rejected, up to this
    many steps of the same QP in a box a quarter of the last tried step's size (in units
    of the trust region, eq. 13), each taken whole if J falls. A smaller box gives
    another direction, not the same one shortened: where the free variables' S has a
    null space on which the Lagrangian's Hessian is flat, only H's eigenvalue floor
    bounds the step there, and the QP moves the torques by 13-25 N m for a t_f gain of
    ~1e-6 s (``holdout-planar3-nofriction-01`` of a fresh draw: 17 Newton tries rejected,
    the iteration limit; with the retries it converges in 40 iterations). Measured side
    by side with 0 (``compare.py``): on the 52 suite problems the same converged, within
    and at-the-limit counts, iterations median 30 -> 29, CPU total 142.1 -> 130.9 s
    (``panda-random-05`` 384 -> 103 iterations); on the holdout the same counts,
    ``holdout-panda-random-01`` 452 -> 292 iterations, CPU 47.1 -> 38.2 s; on a fresh
    draw of 26 (seed 2031) converged 24 -> 25, at the limit 2 -> 1, iterations 90th
    percentile 98 -> 72. Two moves converge a little higher, still within 0.1 % of the
    best-known t_f (``mk2-random-08`` +0.053 %, ``holdout-panda-random-01`` +0.054 %).
    The 12 joint-limited suite moves: 12/12 either way, the same t_f, iterations 705 ->
    715. 0: never."""
    newton_restoration: int = 8
    """In a run from a start on the goal (``'projected'``, :data:`tocopt.starts.ON_GOAL`),
    a Newton trial that J rejects is first restored onto the goal: up to this many
    least-norm Newton steps on the fixed-step final state at the trial's dt
    (:func:`tocopt.methods.newton.least_norm_correction`, re-linearised each, in units of
    the trust region), each cutting the Q-weighted squared residual at least in half,
    until every state is within a tenth of its tolerance; the restored point is kept if
    its J is below the current one. On the goal's manifold x_N is so curved that the
    penalty rejects every useful step: on ``panda-random-06`` from the projected start
    (t_f 0.4714 s) the whole Newton step predicts 0.2567 s but misses the goal by 30 rad,
    a step of 0.05 N m misses it by 5e-3, and 500 iterations shortened the move by 1 ms.
    Restored, the trial at 1/32 of the step lands at 0.4646 s in 6 linearisations, and the
    move converges at 0.2541 s (IPOPT's best: 0.2540 s) in 145 iterations. A restored
    whole step can also land on the goal at a point where the optimality QP (first
    order, ``SwitchingSettings.stationarity_eps``) sees no decrease and yet is no local
    optimum (``ur5-random-03``: 0.2051 s after 4 iterations; SLSQP started there reaches
    IPOPT's 0.1839 s), so such a run never ends a stage on a landed Newton step
    (:func:`tocopt.methods.stopping.newton_landed`), only when J stalls; it then reaches
    0.1839 s. Runs from the other starts reach the goal from outside, where the penalty
    handles the miss; with the restoration there too, nothing improved on the suite and
    ``ur5-random-04`` converged 0.07 % higher, out of 0.1 % of IPOPT's best. 0: never."""
    newton_share: float = 1e-6
    """Variables within this share of their range from a bound stay fixed in the Newton
    step (unless ``newton_release`` frees them)."""
    newton_release: float | None = 1e-6
    """A variable at a bound joins the Newton step's free set where the Lagrangian's
    gradient there, with the multipliers of the free set, points inside the box by more
    than ``newton_release * N`` (N: the objective's slope in dt): the bound's multiplier
    has the wrong sign, so it does not bind (:func:`tocopt.methods.newton.released_variables`).
    Without it only the Gauss-Newton steps move a variable off its bound, and near the
    goal those are cut to alpha ~ 1e-4: on ``mk2-nofriction`` of the benchmark suite the
    goal was met at iteration 268 and 210 Gauss-Newton iterations followed, J falling
    1e-8 each, until the solve ended ``stalled``; with the release it converged at 212
    iterations (the same t_f), and no other suite problem changed its iterations or t_f
    beyond run-to-run noise. None: never release."""
    newton_reuse: int = 10
    """A Newton step within this many iterations of the last one, on the same free
    variables (and rows), takes that step's second differences of S (and G) re-weighted
    by its own multipliers instead of differencing again (one linearisation per free
    variable); a step that is not kept clears them. 0: always difference afresh. On the
    52 suite problems 89 of 200 Newton steps took kept differences; CPU total 92-104 s
    against 101-114 s over runs, converged 48 and within 0.1 % 42 either way."""


@dataclass(frozen=True)
class SwitchingSettings:
    """The switching rule: n_CG conjugate-gradient iterations, Gauss-Newton until
    ``|alpha dp_GN| < tol``, then n_CG CG iterations; stop when all have
    ``|alpha dp_CG| <= tol``, else back to Gauss-Newton (paper: 3 and 1e-5)."""

    n_cg: int = 3
    tol: float = 1e-5
    ftol: float = 1e-8
    """A Gauss-Newton iteration also counts as small when its QP predicts a decrease of J
    below ``ftol * max(1, |J|)``: on singular arcs J is flat in directions that steps of
    1e-3 keep drifting along (2-DOF with dt in [0.0385, 0.04]: 500 iterations at J falling
    3e-9 each). 0 in the paper preset, which stops on the step alone."""
    stationarity_tol: float = 1e-5
    """After the rule terminates, one more Gauss-Newton QP is solved at the result: if it
    still predicts a decrease of J above ``stationarity_tol * max(1, |J|)`` the point is
    not optimal and the status is ``stalled``, whatever the step sizes said (CG alone
    stops on small steps far from the optimum in badly scaled problems). 1e-5 of J is a
    hundredth of the 0.1 % the benchmark suite judges t_f by; with 1e-6 the solves near
    singular arcs kept polishing the last 1e-5 of t_f for 100-300 iterations (on the 38
    suite problems with references: converged 33 -> 35, converged and within 0.1 % 30 ->
    32, 90th percentile of iterations 415 -> 334, no t_f moved by more than 0.01 %)."""
    stationarity_eps: float = 1e-3
    """That QP's ``eps`` is at least this (the paper's value): any eps > 0 gives a descent
    step wherever one exists, and a large one keeps the QP well conditioned at the largest
    weights (at Q = 1e9 and eps = 1e-8 proxsuite stops at its iteration limit)."""
    skip_repeats: bool = True
    """A CG iteration that takes no step ends its run of CG iterations: the rest would
    repeat it exactly from the same point (:class:`tocopt.methods.switching.SwitchingRule`).
    The result is the same; only the iterations the record counts differ (2 fewer at
    each failed check). False in the paper preset, which counts them as the paper
    does."""
    stall_window: int = 10
    stall_rtol: float = 1e-5
    """End a stage whose fixed-step final state is within tolerance once J fell by at most
    ``stall_rtol * max(1, |J|)`` over the last ``stall_window`` iterations and the
    optimality QP (``stationarity_tol``) finds no real decrease there
    (:func:`tocopt.methods.stopping.stage_stalled`; ``stall_window = 0``: off, as in the
    paper preset). The MK2 move to (0.5, 0.5, 0.5, 0, 0) rad meets the tolerance at
    iteration 19 and then creeps to the iteration limit with J falling ~1e-7 an
    iteration."""


@dataclass(frozen=True)
class PenaltySettings:
    """The final-state penalty ``|x_N - x_f|_Q^2`` and its continuation.

    The penalty leaves a residual of about ``lambda / (2 Q)`` (lambda: sensitivity of the
    optimal t_f to the goal). The solver starts from ``Q = q_initial`` on every state and,
    each time the switching rule terminates with a residual above tolerance, multiplies
    each state's weight by ``|r_i| / (target * tol_i)`` (clipped to
    ``[growth_min, growth_max]``) and continues from the current iterate.

    Parameters
    ----------
    q_initial : float or array_like (n,)
        Starting weights.
    q_max : float
        Largest weight tried before the solve gives up on the residual.
    tol_position : float
        Tolerance on the final positions [rad] (re-simulated with DOP853).
    tol_velocity : float
        Tolerance on the final velocities [rad/s].
    target : float
        Fraction of the tolerance that the continuation aims at.
    growth_min, growth_max : float
        Bounds on the per-stage weight growth.
    """

    q_initial: Any = 1e4
    q_max: float = 1e7
    tol_position: float = 1e-4
    tol_velocity: float = 1e-4
    target: float = 0.3
    growth_min: float = 3.0
    growth_max: float = 1000.0

    def initial_weights(self, n: int) -> np.ndarray:
        """The starting diagonal of Q, shape (n,)."""
        q = np.array(self.q_initial, dtype=float)
        return np.full(n, float(q)) if q.ndim == 0 else q.copy()


@dataclass(frozen=True)
class StoppingSettings:
    """What happens when a penalty stage ends (:mod:`tocopt.methods.stopping`)."""

    max_refinements: int = 3
    """RK4 substep halvings allowed in one solve: each doubles the cost of a rollout."""
    refine_gap: float = 0.5
    """Halve the substep when the fixed-step final state meets the tolerance but differs
    from the DOP853 one by more than this share of it: then the integration error, which
    no penalty weight can reduce, decides the status."""
    dt_max_rtol: float = 1e-9
    """dt counts as at its upper bound within this relative distance (the clip into the
    bounds leaves it within rounding of dt_max)."""
    check_rtol: float = 1e-10
    """Relative tolerance of the DOP853 re-simulation that checks every result: its own
    error is then far below the 1e-4 final-state tolerance."""
    check_atol: float = 1e-12
    """Absolute tolerance of that re-simulation."""


@dataclass(frozen=True)
class SolverSettings:
    """Everything :func:`tocopt.solve` can be told.

    Parameters
    ----------
    method : {'switching', 'cg', 'gn'}
        The paper's switching rule, conjugate gradients only, or Gauss-Newton only.
    cg_line_search, gn_line_search : LineSearchSettings
        Line search along CG and along Gauss-Newton directions.
    trust_region, gauss_newton, switching, penalty, stopping
        See their classes.
    max_iterations : int
        Iteration limit over all penalty stages.
    restart_with_cg : bool
        Start every penalty stage with n_CG CG iterations (True) or go straight to
        Gauss-Newton after the first stage (False).
    callback : callable(IterationRecord) or None
        Called after every iteration (progress display, logging). Settings pickle with
        their callback, so it must be picklable (a module-level function) for the settings
        to go to another process (:func:`tocopt.solve_many`); a lambda or a local
        function raises :class:`pickle.PicklingError` saying so.
    jacobians : str or None
        Overrides the problem's Jacobian method (a :class:`tocopt.choices.JacobianMethod`
        name: 'analytic', 'perturbation', 'perturbation-central').
    blas_threads : int or None
        Threads of the BLAS and OpenMP pools (numpy's, scipy's) while the solve runs
        (:func:`threadpoolctl.threadpool_limits`); None leaves them as they are. The
        dense algebra of a solve is small (QPs of tens to a few hundred variables), where
        a pool costs more in hand-offs than it gains, and far more on a machine whose
        cores are busy: the constrained Panda move took 14x the wall time with two
        threads per pool on a loaded 2-core machine (``benchmarks/blas_threads.py``).
        Parallel solves belong in separate processes (:func:`tocopt.solve_many`).
    starts : int or tuple of str
        Initial guesses to solve from (:mod:`tocopt.starts`), the best converged result
        kept: a count k takes the first k of ``paper, bang-bang, random:1, random:2,
        ...``; or names (``interpolated`` only by name). 1 (default): the paper's start only. Every extra
        start is one more whole solve.
    restarts : tuple of str
        Starts to go on from, in order, when a start is abandoned (``abandon_after``);
        names as for ``starts`` (``'bang-bang'`` is skipped for an ODESystem). None on
        a problem with path constraints (joint limits, clearance), which the generators
        ignore (:func:`tocopt.starts.restart_names`). Default ``('bang-bang',
        'projected')``: where ``bang-bang`` is abandoned too, the run from the goal
        (``projected``, see ``GaussNewtonSettings.newton_restoration``) comes third; on the
        suite's ``panda-random-06``, which every other start left at the iteration
        limit, it converges within 0.05 % of IPOPT's best. ``()``: never restart.
    workers : int
        How many of the starts run at once, each in a forked process of its own
        (:mod:`tocopt.start_pool`); 1 (default): one after another in this process. The
        same runs are made and decided alike (the answer the same but where the QP's
        proxsuite fallback, repeatable to ~1e-9 across processes, lets a long run end
        apart), the CPU time the same; the wall time falls towards that of the slowest
        start where the cores are free. Used only where there are several ``starts``, and
        only from the main thread of a process that may fork children (not in a Dask or
        multiprocessing worker, whose solves run inline). ``callback`` then runs in the
        starts' processes.
    abandon_after : int
        A start whose fixed-step final state is, after this many iterations of its first
        penalty stage, still farther from the goal than ``gauss_newton.newton_reach``
        times the tolerance in some state is abandoned when there is another start to
        try (a later one of ``starts`` or of ``restarts``). If no start converges, the
        abandoned one with the smallest J goes on where it stopped, to the iteration
        limit (a start that was slow but on its way still converges, at the cost of the
        restarts' iterations); see also ``resume_below``. Of the 52 torque-bounded suite problems, every one that
        converged came within that distance in at most 78 iterations; of 24 fresh moves,
        two came later and converged after being resumed. It can cost the optimum: on
        the holdout move ``holdout-panda-random-01`` the restart converges 5.9 % slower
        than the abandoned start does with 0 (373 iterations), which ``resume_below``
        recovers. Default 100; 0: never abandon.
    second_opinion : int
        A single first start that converged within this many iterations is followed by
        the first of ``restarts`` (the ``bang-bang`` start) with an iteration limit of
        three times this, the better converged result kept
        (:func:`tocopt.methods.stopping.second_opinion_due`): a quick solve is cheap to
        check from another start, and on bang-bang problems the start decides which local
        optimum is found. On the 52 torque-bounded suite problems (30, against 0, the two
        side by side): within 0.1 % of the best-known t_f 44 -> 48 (``mk2-random-04``
        +1.7 %, ``mk2-link5-com-x5`` +0.2 %, ``planar3-friction-03`` +18.5 % and
        ``two-link-nofriction-01`` +5.9 % now at the best-known), CPU total 136.3 ->
        139.3 s, per problem 1.18x at the median and 2.6x at the 90th percentile (the
        cheap problems pay for it). But on 32 fresh moves it found no better optimum on
        any (none by more than 0.1 %) at 1.6x the CPU total: the suite's four are the
        moves already known to need the bang-bang start, so it is not the default. No
        second opinion where there are no restarts (path constraints, the paper preset).
        Default 0: never.
    resume_below : float
        An abandoned start also goes on where it stopped, to the iteration limit, when
        another start converged, if the abandoned iterate's t_f was more than this
        (relative) under the best converged t_f
        (:func:`tocopt.methods.stopping.resume_choice`): a start is abandoned for being
        slow, and a restart that converged well above where it stood may have found a
        worse optimum. The better converged result is kept. It acts on one move of the
        holdout set (where it was found), ``holdout-panda-random-01``: 5.87 % above the
        best-known t_f -> at it in 5 runs of 6 (the resumed paper start 283-475
        iterations; at the limit in the other), for 13-22 s more CPU; on the suite's 52
        moves and 26 fresh ones it never acts (``benchmarks/suite/README.md``). Default
        0.01; 0: an abandoned start is resumed only when no start converged.
    """

    method: Literal["switching", "cg", "gn"] = "switching"
    cg_line_search: LineSearchSettings = field(
        default_factory=lambda: LineSearchSettings(kind="model", max_trials=6)
    )
    gn_line_search: LineSearchSettings = field(
        default_factory=lambda: LineSearchSettings(kind="backtracking", expand=2.0)
    )
    trust_region: TrustRegionSettings = field(default_factory=TrustRegionSettings)
    gauss_newton: GaussNewtonSettings = field(default_factory=GaussNewtonSettings)
    switching: SwitchingSettings = field(default_factory=SwitchingSettings)
    penalty: PenaltySettings = field(default_factory=PenaltySettings)
    stopping: StoppingSettings = field(default_factory=StoppingSettings)
    max_iterations: int = 500
    restart_with_cg: bool = False
    callback: Callable | None = field(default=None, compare=False)
    jacobians: str | None = None
    starts: Any = 1
    blas_threads: int | None = 1
    restarts: tuple = ("bang-bang", "projected")
    workers: int = 1
    abandon_after: int = 100
    second_opinion: int = 0
    resume_below: float = 0.01

    def __getstate__(self) -> dict:
        """The fields, the callback included if the standard pickler can take it.

        A callback that does not pickle is refused here with a clear message rather than
        dropped: a solve on a worker would otherwise silently lose the logging the caller
        asked for.
        """
        if self.callback is not None:
            import pickle

            try:
                pickle.dumps(self.callback)
            except Exception as exc:
                raise pickle.PicklingError(
                    f"SolverSettings.callback {self.callback!r} cannot be pickled ({exc}); "
                    "to send settings to another process give a module-level function, or "
                    "settings.replace(callback=None)"
                ) from None
        return dict(self.__dict__)

    def __deepcopy__(self, memo) -> "SolverSettings":
        # The fields are frozen dataclasses and plain values; only the callback could
        # stand in the way of the default (pickle-based) deep copy, and it is shared.
        return replace(self)

    @classmethod
    def paper(cls, **changes) -> "SolverSettings":
        """Section 3 of the paper: the 21 + 21 grid line search on every iteration."""
        base = cls(
            cg_line_search=LineSearchSettings(kind="grid"),
            gn_line_search=LineSearchSettings(kind="grid"),
            gauss_newton=GaussNewtonSettings(eps=1e-3, newton_wait=0),
            switching=SwitchingSettings(ftol=0.0, stall_window=0, skip_repeats=False),
            restart_with_cg=True,
            restarts=(),
            abandon_after=0,
        )
        return replace(base, **changes)

    @classmethod
    def preset(cls, name: str) -> "SolverSettings":
        """``'default'`` or ``'paper'``."""
        if name == "paper":
            return cls.paper()
        if name == "default":
            return cls()
        raise InputError(f"unknown preset {name!r}; choose 'default' or 'paper'")

    def replace(self, **changes) -> "SolverSettings":
        return replace(self, **changes)

    def validate(self, n: int) -> None:
        """Raise InputError on settings that cannot work (before any solve).

        Every number must be finite and of the right sign; ``n`` is the state dimension
        (the length a per-state Q must have).
        """

        SolverMethod.parse(self.method, "method")
        for ls, name in ((self.cg_line_search, "cg_line_search"), (self.gn_line_search, "gn_line_search")):
            if not isinstance(ls, LineSearchSettings):
                raise InputError(f"{name} must be a tocopt.LineSearchSettings")
            LineSearchKind.parse(ls.kind, f"{name}.kind")
            whole_number(ls.trials, f"{name}.trials", 2)
            whole_number(ls.refine, f"{name}.refine", 0)
            whole_number(ls.max_trials, f"{name}.max_trials", 1)
            if not (0 < bounded_number(ls.span, f"{name}.span") < 1):
                raise InputError(f"{name}.span must lie in (0, 1), got {ls.span!r}")
            if not (0 < bounded_number(ls.factor, f"{name}.factor") < 1):
                raise InputError(f"{name}.factor must lie in (0, 1), got {ls.factor!r}")
            if ls.expand is not None and not bounded_number(ls.expand, f"{name}.expand") > 1:
                raise InputError(f"{name}.expand must be None or > 1, got {ls.expand!r}")
        pen = self.penalty
        try:
            q = np.array(pen.q_initial, dtype=float)
        except (TypeError, ValueError):
            q = np.array([np.nan])
        if q.ndim == 0:
            q = np.full(n, float(q))
        if q.shape != (n,) or not np.all(np.isfinite(q)) or np.any(q <= 0):
            raise InputError(
                f"penalty.q_initial (the weight Q) must be a positive number or {n} positive "
                f"numbers, got {pen.q_initial!r}"
            )
        if bounded_number(pen.q_max, "penalty.q_max") < q.max():
            raise InputError(
                f"penalty.q_max ({pen.q_max:g}) must be >= the largest initial weight ({q.max():g})"
            )
        bounded_number(pen.tol_position, "penalty.tol_position")
        bounded_number(pen.tol_velocity, "penalty.tol_velocity")
        if not (0 < bounded_number(pen.target, "penalty.target") <= 1):
            raise InputError(f"penalty.target must lie in (0, 1], got {pen.target!r}")
        if bounded_number(pen.growth_max, "penalty.growth_max") < bounded_number(
                pen.growth_min, "penalty.growth_min", low=1.0, strict=False):
            raise InputError("penalty.growth_max must be >= penalty.growth_min (>= 1)")
        gn = self.gauss_newton
        bounded_number(gn.eps, "gauss_newton.eps")
        bounded_number(gn.qp_eps_abs, "gauss_newton.qp_eps_abs")
        whole_number(gn.qp_max_iter, "gauss_newton.qp_max_iter", 1)
        QPSolver.parse(gn.qp_solver, "gauss_newton.qp_solver")
        bounded_number(gn.ip_tol, "gauss_newton.ip_tol")
        whole_number(gn.ip_max_iter, "gauss_newton.ip_max_iter", 1)
        bt = self.blas_threads
        if bt is not None and (isinstance(bt, (bool, np.bool_))
                               or not isinstance(bt, (int, np.integer)) or bt < 1):
            raise InputError(f"blas_threads must be a whole number >= 1 or None, got {bt!r}")
        if not isinstance(gn.second_order_correction, (bool, np.bool_)):
            raise InputError("gauss_newton.second_order_correction must be True or False, "
                             f"got {gn.second_order_correction!r}")
        whole_number(gn.newton_wait, "gauss_newton.newton_wait", 0)
        whole_number(gn.newton_reuse, "gauss_newton.newton_reuse", 0)
        whole_number(gn.newton_box_retries, "gauss_newton.newton_box_retries", 0)
        whole_number(gn.newton_restoration, "gauss_newton.newton_restoration", 0)
        bounded_number(gn.newton_reach, "gauss_newton.newton_reach")
        if gn.newton_far_after is not None:
            whole_number(gn.newton_far_after, "gauss_newton.newton_far_after", 1)
        if not isinstance(gn.newton_correction, (bool, np.bool_)):
            raise InputError("gauss_newton.newton_correction must be True or False, "
                             f"got {gn.newton_correction!r}")
        for cut in ("newton_cut", "newton_cut_constrained"):
            value = getattr(gn, cut)
            if not (0 < bounded_number(value, f"gauss_newton.{cut}") <= 1):
                raise InputError(f"gauss_newton.{cut} must lie in (0, 1], got {value!r}")
        if gn.newton_release is not None:
            bounded_number(gn.newton_release, "gauss_newton.newton_release", strict=False)
        if not (0 < bounded_number(gn.newton_share, "gauss_newton.newton_share") < 0.5):
            raise InputError(
                f"gauss_newton.newton_share must lie in (0, 0.5), got {gn.newton_share!r}")
        if not (0 < bounded_number(gn.reduced_share, "gauss_newton.reduced_share") < 0.5):
            raise InputError(
                f"gauss_newton.reduced_share must lie in (0, 0.5), got {gn.reduced_share!r}"
            )
        bounded_number(self.trust_region.du_fraction, "trust_region.du_fraction")
        bounded_number(self.trust_region.ddt_max, "trust_region.ddt_max")
        sw = self.switching
        whole_number(sw.n_cg, "switching.n_cg", 1)
        bounded_number(sw.tol, "switching.tol")
        bounded_number(sw.ftol, "switching.ftol", strict=False)
        bounded_number(sw.stationarity_tol, "switching.stationarity_tol")
        bounded_number(sw.stationarity_eps, "switching.stationarity_eps")
        st = self.stopping
        if not isinstance(st, StoppingSettings):
            raise InputError("stopping must be a tocopt.StoppingSettings")
        whole_number(st.max_refinements, "stopping.max_refinements", 0)
        bounded_number(st.refine_gap, "stopping.refine_gap")
        if not (0 <= bounded_number(st.dt_max_rtol, "stopping.dt_max_rtol", strict=False) < 1):
            raise InputError(f"stopping.dt_max_rtol must lie in [0, 1), got {st.dt_max_rtol!r}")
        bounded_number(st.check_rtol, "stopping.check_rtol")
        bounded_number(st.check_atol, "stopping.check_atol")
        whole_number(sw.stall_window, "switching.stall_window", 0)
        if not isinstance(sw.skip_repeats, (bool, np.bool_)):
            raise InputError(f"switching.skip_repeats must be True or False, got {sw.skip_repeats!r}")
        bounded_number(sw.stall_rtol, "switching.stall_rtol", strict=False)
        whole_number(self.max_iterations, "max_iterations", 1)
        if self.callback is not None and not callable(self.callback):
            raise InputError(f"callback must be callable (called with each IterationRecord), got {self.callback!r}")
        from .starts import check_spec

        check_spec(self.starts)
        whole_number(self.abandon_after, "abandon_after", 0)
        whole_number(self.workers, "workers", 1)
        whole_number(self.second_opinion, "second_opinion", 0)
        if not 0.0 <= bounded_number(self.resume_below, "resume_below", strict=False) < 1.0:
            raise InputError(f"resume_below must be in [0, 1) (0: an abandoned start is "
                             f"resumed only when no start converged), got "
                             f"{self.resume_below!r}")
        if isinstance(self.restarts, str) or not isinstance(self.restarts, (tuple, list)):
            raise InputError(f"restarts must be a tuple of start names (() for none), got "
                             f"{self.restarts!r}")
        if self.restarts:
            check_spec(tuple(self.restarts))
        if self.jacobians is not None:
            JacobianMethod.parse(self.jacobians, "jacobians (None: the problem's)")

    def initial_weights(self, n: int) -> np.ndarray:
        """The starting diagonal of Q, shape (n,) (:meth:`PenaltySettings.initial_weights`)."""
        return self.penalty.initial_weights(n)

    def describe(self) -> dict:
        """JSON-ready description (the callback left out)."""
        d = asdict(self)
        d.pop("callback", None)
        d["method"] = str(d["method"])
        for ls in ("cg_line_search", "gn_line_search"):
            d[ls]["kind"] = str(d[ls]["kind"])
        d["gauss_newton"]["qp_solver"] = str(d["gauss_newton"]["qp_solver"])
        if d["jacobians"] is not None:
            d["jacobians"] = str(d["jacobians"])
        st = d["starts"]
        d["starts"] = int(st) if isinstance(st, (int, np.integer)) else [str(x) for x in st]
        d["restarts"] = [str(x) for x in d["restarts"]]
        q = d["penalty"]["q_initial"]
        if isinstance(q, np.ndarray):
            d["penalty"]["q_initial"] = q.tolist()
        return d
