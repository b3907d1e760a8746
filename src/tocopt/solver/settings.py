"""Typed solver settings, with the paper's constants as documented defaults.

``SolverSettings.paper()`` reproduces section 3 of the paper exactly: 3 conjugate-gradient
iterations, then Gauss-Newton until the step is below 1e-5, the 21 + 21 log-spaced line
search on every iteration, ``eps = 1e-3``, trust region ``u_max / 2`` and 0.5 s.
``SolverSettings()`` (the default) keeps the same method and switching rule but tries the
Gauss-Newton step at full length first and the CG step at the minimiser of the
Gauss-Newton model along it (backtracking from there: a few rollouts per iteration instead
of 42), and uses ``eps = 1e-8`` (see :class:`GaussNewtonSettings`).

Each field's docstring gives its meaning, unit and default. The measurements behind the
defaults are in ``benchmarks/notes/2026-12-23-settings-defaults.md``, one section per
setting.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any, Callable, Literal

import numpy as np

from tocopt.checks import bounded_number, whole_number
from tocopt.options import JacobianMethod, LineSearchKind, QPSolver, SolverMethod
from tocopt.errors import InputError
from tocopt.solver.retired_settings import refusing_retired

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
    """How the step size alpha (dimensionless) along a direction is chosen.

    The class defaults are the paper's grid search; ``SolverSettings()`` uses
    ``kind='model', max_trials=6`` along CG directions and ``kind='backtracking',
    expand=2.0`` along Gauss-Newton ones.

    Parameters
    ----------
    kind : {'grid', 'backtracking', 'model'}
        ``'grid'`` is the paper's fixed-cost search: ``trials`` values
        ``alpha_j = alpha_max * span**(j / (trials - 1))``, then ``refine`` values in the
        neighbourhood of the best. ``'backtracking'`` tries ``alpha = min(1, alpha_max)``
        and shrinks it by ``factor`` until J decreases (at most ``max_trials``).
        ``'model'`` backtracks from the minimiser of the Gauss-Newton model of J along the
        direction, ``alpha = -g.d / (2 |S d|_Q^2)`` (for CG directions, whose length says
        nothing about the step). Default ``'grid'``.
    trials : int
        First-pass trials of the grid search. Default 21 (the paper's).
    refine : int
        Refined trials around the best. Default 21 (the paper's).
    span : float
        Smallest alpha of the grid as a fraction of alpha_max, in (0, 1). Default 1e-4
        (the paper's).
    factor : float
        Backtracking shrink factor, in (0, 1). Default 0.5.
    max_trials : int
        Backtracking trial limit. Default 12.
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
    already done. Default True."""
    expand: float | None = None
    """Gauss-Newton backtracking: start at ``min(1, expand * alpha_prev)``, alpha_prev the
    previous Gauss-Newton step's accepted alpha (1 after a failed search), and evaluate
    that first trial with its Jacobians; > 1. ``None`` (the class default): start at 1,
    with Jacobians only while full steps are being accepted. ``SolverSettings()`` sets 2
    along Gauss-Newton directions, which saves a rejected trial and a separate
    linearisation where steps keep being cut (measured: the note's
    *LineSearchSettings.expand*)."""


@dataclass(frozen=True)
class TrustRegionSettings:
    """Eq. 13: ``|alpha du_ik| <= du_fraction * u_max_i`` and ``|alpha d dt| <= ddt_max``.

    ``u_max_i`` is ``max(|u_lower_i|, |u_upper_i|)`` [N m].

    Parameters
    ----------
    du_fraction : float
        Largest torque change per step as a fraction of the joint's torque bound
        (dimensionless, > 0). Default 0.5 (the paper's ``u_max / 2``).
    ddt_max : float
        Largest change of dt per step [s], > 0. Default 0.5 (the paper's).
    """

    du_fraction: float = 0.5
    ddt_max: float = 0.5


@refusing_retired
@dataclass(frozen=True)
class GaussNewtonSettings:
    """The Gauss-Newton QP and the Newton step on the Lagrangian that can replace it.

    The QP minimises the Gauss-Newton model of J with ``eps I`` added to its quadratic
    term, within the trust region. Where its steps keep being cut by the line search, a
    Newton step on the Lagrangian (:mod:`tocopt.solver.steps.newton`: the SQP step with the
    terminal condition as a linearised equality and the curvature of x_N on the free
    variables) is tried in its place; ``newton_wait`` and ``newton_cut`` set when.
    The measurements behind each default: ``benchmarks/notes/2026-12-23-settings-defaults.md``.

    Parameters
    ----------
    eps : float
        Weight of the ``eps I`` term of the QP's Hessian (in the units of J per unit
        step squared), > 0. On singular arcs J is nearly flat in the directions the
        final state does not see, and there ``eps`` alone caps the step at
        ``|g| / (2 eps)``: too large a value makes the solve creep. Default 1e-8 (the
        paper preset: 1e-3).
    qp_solver : {'interior-point', 'proxsuite'}
        ``'interior-point'`` (default) tries
        :func:`tocopt.solver.steps.interior_point.solve_box_qp` first, which uses the rank-n
        structure of the Hessian and certifies its value to 1e-9 |J|; where it stalls
        short of that, proxsuite solves the QP with the interior point's clear bounds
        fixed, then if need be the whole QP, and the answer with the best certificate is
        taken (accepted without the whole QP within 1e-8 |J|). ``'proxsuite'`` uses
        proxsuite only.
    """

    eps: float = 1e-8
    qp_solver: str = QPSolver.INTERIOR_POINT.value
    newton_wait: int = 2
    """After this many Gauss-Newton iterations in a row whose line search ended below
    ``alpha = newton_cut``, try one Newton step on the Lagrangian (one linearisation per
    free variable); kept if J falls, and after a step that is not kept the wait doubles
    (at most 16x). With path constraints (joint limits, clearance) their working set
    enters the step as linearised rows. Default 2; 0: never (the paper preset)."""
    newton_cut: float = 0.3
    """The line-search alpha (in (0, 1]) below which a Gauss-Newton step counts as cut for
    ``newton_wait``. The Gauss-Newton line search starts at twice the last alpha, so where
    its model fails the accepted alphas alternate between c and 2c: a cut above 0.2
    catches that. On problems with path constraints the cut is
    :data:`tocopt.solver.steps.newton.NEWTON_CUT_CONSTRAINED` (0.1) instead: there the
    Gauss-Newton steps are also cut while the rows' active set changes. Default 0.3."""


@refusing_retired
@dataclass(frozen=True)
class SwitchingSettings:
    """The switching rule: n_CG conjugate-gradient iterations, Gauss-Newton until
    ``|alpha dp_GN| < tol``, then n_CG CG iterations; stop when all have
    ``|alpha dp_CG| <= tol``, else back to Gauss-Newton (paper: 3 and 1e-5).

    Parameters
    ----------
    n_cg : int
        CG iterations in each run of them, >= 1. Default 3 (the paper's).
    tol : float
        Step-length threshold (norm of ``alpha dp`` in the decision variables' own units,
        N m and s), > 0. Default 1e-5 (the paper's).
    """

    n_cg: int = 3
    tol: float = 1e-5
    ftol: float = 1e-8
    """A Gauss-Newton iteration also counts as small when its QP predicts a decrease of J
    below ``ftol * max(1, |J|)`` (relative to J, >= 0): on singular arcs J is flat in
    directions that small steps keep drifting along. Default 1e-8; 0 in the paper
    preset, which stops on the step alone."""
    stationarity_tol: float = 1e-5
    """After the rule terminates, one more Gauss-Newton QP is solved at the result: if it
    still predicts a decrease of J above ``stationarity_tol * max(1, |J|)`` (relative to
    J, > 0) the point is not optimal and the status is ``stalled``, whatever the step
    sizes said (CG alone stops on small steps far from the optimum in badly scaled
    problems). 1e-5 of J is a hundredth of the 0.1 % the benchmark suite judges t_f by.
    Default 1e-5."""
    skip_repeats: bool = True
    """A CG iteration that takes no step ends its run of CG iterations: the rest would
    repeat it exactly from the same point (:class:`tocopt.solver.steps.switching.SwitchingRule`).
    The result is the same; only the iterations the record counts differ (2 fewer at
    each failed check). Default True; False in the paper preset, which counts them as
    the paper does."""
    stall_window: int = 10
    """End a stage whose fixed-step final state is within tolerance once J fell by at most
    ``tocopt.solver.stopping.STALL_RTOL * max(1, |J|)`` (1e-5) over the last
    ``stall_window`` iterations and the optimality QP (``stationarity_tol``) finds no real decrease there
    (:func:`tocopt.solver.stopping.stage_stalled`), so that a move that met the goal
    does not creep on to the iteration limit. Default 10; 0: off, as in the paper
    preset."""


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
        Starting weights Q (s per rad^2, or per (rad/s)^2: J is in seconds), > 0: one for
        every state or n of them. Default 1e4.
    q_max : float
        Largest weight tried before the solve gives up on the residual (status
        ``stalled``), >= the largest starting weight. Default 1e7.
    tol_position : float
        Tolerance on the final positions [rad] (re-simulated with DOP853), > 0. Default
        1e-4.
    tol_velocity : float
        Tolerance on the final velocities [rad/s], > 0. Default 1e-4.
    target : float
        Fraction of the tolerance that the continuation aims at, in (0, 1]. Default 0.3.
    growth_min, growth_max : float
        Bounds on the per-stage weight growth factor, ``1 <= growth_min <= growth_max``.
        Defaults 3 and 1000.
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


@refusing_retired
@dataclass(frozen=True)
class StoppingSettings:
    """What happens when a penalty stage ends (:mod:`tocopt.solver.stopping`)."""

    max_refinements: int = 3
    """RK4 substep halvings allowed in one solve (>= 0): each doubles the cost of a
    rollout. Default 3."""
    check_rtol: float = 1e-10
    """Relative tolerance of the DOP853 re-simulation that checks every result, > 0: its
    own error is then far below the 1e-4 final-state tolerance. Default 1e-10."""
    check_atol: float = 1e-12
    """Absolute tolerance of that re-simulation (rad and rad/s), > 0. Default 1e-12."""


@refusing_retired
@dataclass(frozen=True)
class SolverSettings:
    """Everything :func:`tocopt.solve` can be told.

    A frozen dataclass: change a field with ``settings.replace(max_iterations=100)``.
    The measurements behind the defaults:
    ``benchmarks/notes/2026-12-23-settings-defaults.md``.

    Parameters
    ----------
    method : {'switching', 'cg', 'gn', 'lifted'}
        The paper's switching rule, conjugate gradients only, Gauss-Newton only, or the
        lifted (multiple-shooting) SQP with the goal as an equality
        (:mod:`tocopt.solver.lifted`: the node states iterated too, no penalty; it uses
        ``max_iterations``, ``trust_region``, ``penalty``'s tolerances and ``stopping``;
        its ``interpolated`` start puts the nodes on that start's path). Default
        ``'switching'``.
    cg_line_search, gn_line_search : LineSearchSettings
        Line search along CG and along Gauss-Newton directions. Defaults
        ``LineSearchSettings(kind='model', max_trials=6)`` and
        ``LineSearchSettings(kind='backtracking', expand=2.0)`` (the paper preset: the
        grid for both).
    trust_region, gauss_newton, switching, penalty, stopping
        See their classes; each defaults to its class's defaults.
    max_iterations : int
        Iteration limit over all penalty stages, >= 1. Default 500.
    restart_with_cg : bool
        Start every penalty stage with n_CG CG iterations (True) or go straight to
        Gauss-Newton after the first stage (False). Default False (the paper preset:
        True).
    callback : callable(IterationRecord) or None
        Called after every iteration (progress display, logging). Settings pickle with
        their callback, so it must be picklable (a module-level function) for the settings
        to go to another process (:func:`tocopt.solve_many`); a lambda or a local
        function raises :class:`pickle.PicklingError` saying so. Default None.
    jacobians : str or None
        Overrides the problem's Jacobian method (a :class:`tocopt.options.JacobianMethod`
        name: 'analytic', 'perturbation', 'perturbation-central'). Default None: the
        problem's.
    starts : int or tuple of str
        Initial guesses to solve from (:mod:`tocopt.multistart.starts`), the best converged result
        kept: a count k takes the first k of ``paper, bang-bang, random:1, random:2,
        ...``; or names (``interpolated`` and ``projected`` only by name). Every extra
        start is one more whole solve. Default 1: the paper's start only.
    blas_threads : int or None
        Threads of the BLAS and OpenMP pools (numpy's, scipy's) while the solve runs
        (:func:`threadpoolctl.threadpool_limits`), >= 1; None leaves them as they are.
        The dense algebra of a solve is small, where a pool costs more in hand-offs than
        it gains, above all on a machine whose cores are busy. Parallel solves belong in
        separate processes (:func:`tocopt.solve_many`). Default 1.
    restarts : tuple of str
        Starts to go on from, in order, when a start is abandoned (``abandon_after``);
        names as for ``starts`` (``'bang-bang'`` is skipped for an ODESystem). None on
        a problem with path constraints (joint limits, clearance), which the generators
        ignore (:func:`tocopt.multistart.starts.restart_names`). Default ``('bang-bang',
        'projected')``: where ``bang-bang`` is abandoned too, the run from the goal
        (``projected``, see :data:`tocopt.solver.steps.newton.NEWTON_RESTORATION`) comes third.
        ``()``: never restart.
    workers : int
        How many of the starts run at once, each in a forked process of its own
        (:mod:`tocopt.multistart.pool`), >= 1. The same runs are made and decided alike (the
        answer the same but where the QP's proxsuite fallback, which does not answer a QP
        the same way twice, lets a long run end apart), the CPU time the same; the wall
        time falls towards that of the slowest start where the cores are free. Used only
        where there are several ``starts``, and only from the main thread of a process
        that may fork children (not in a Dask or multiprocessing worker, whose solves run
        inline).
        ``callback`` then runs in the starts' processes. Default 1: one after another in
        this process.
    abandon_after : int
        A start whose fixed-step final state is, after this many iterations of its first
        penalty stage, still farther from the goal than 100 times the tolerance
        (:data:`tocopt.solver.steps.newton.NEWTON_REACH`) in some state is abandoned when there is another start to
        try (a later one of ``starts`` or of ``restarts``). If no start converges, the
        abandoned one with the smallest J goes on where it stopped, to the iteration
        limit (a start that was slow but on its way still converges, at the cost of the
        restarts' iterations); it also goes on when a start converged more than 1 % above
        where it stood (:func:`tocopt.multistart.policy.resume_choice`). Default 100; 0:
        never abandon.
    """

    method: Literal["switching", "cg", "gn", "lifted"] = "switching"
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
        QPSolver.parse(gn.qp_solver, "gauss_newton.qp_solver")
        bt = self.blas_threads
        if bt is not None and (isinstance(bt, (bool, np.bool_))
                               or not isinstance(bt, (int, np.integer)) or bt < 1):
            raise InputError(f"blas_threads must be a whole number >= 1 or None, got {bt!r}")
        whole_number(gn.newton_wait, "gauss_newton.newton_wait", 0)
        if not (0 < bounded_number(gn.newton_cut, "gauss_newton.newton_cut") <= 1):
            raise InputError(f"gauss_newton.newton_cut must lie in (0, 1], got {gn.newton_cut!r}")
        bounded_number(self.trust_region.du_fraction, "trust_region.du_fraction")
        bounded_number(self.trust_region.ddt_max, "trust_region.ddt_max")
        sw = self.switching
        whole_number(sw.n_cg, "switching.n_cg", 1)
        bounded_number(sw.tol, "switching.tol")
        bounded_number(sw.ftol, "switching.ftol", strict=False)
        bounded_number(sw.stationarity_tol, "switching.stationarity_tol")
        st = self.stopping
        if not isinstance(st, StoppingSettings):
            raise InputError("stopping must be a tocopt.StoppingSettings")
        whole_number(st.max_refinements, "stopping.max_refinements", 0)
        bounded_number(st.check_rtol, "stopping.check_rtol")
        bounded_number(st.check_atol, "stopping.check_atol")
        whole_number(sw.stall_window, "switching.stall_window", 0)
        if not isinstance(sw.skip_repeats, (bool, np.bool_)):
            raise InputError(f"switching.skip_repeats must be True or False, got {sw.skip_repeats!r}")
        whole_number(self.max_iterations, "max_iterations", 1)
        if self.callback is not None and not callable(self.callback):
            raise InputError(f"callback must be callable (called with each IterationRecord), got {self.callback!r}")
        from tocopt.multistart.starts import check_spec

        check_spec(self.starts)
        whole_number(self.abandon_after, "abandon_after", 0)
        whole_number(self.workers, "workers", 1)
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
