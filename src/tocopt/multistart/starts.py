"""Initial guesses for :func:`tocopt.solve`: where the local method starts decides which
local optimum it finds.

Each generator is a pure function of the problem (and, for the random one, a seed) and
returns ``(controls (N, m) [N m], dt [s])`` with the controls within the torque bounds and
dt within ``dt_bounds``:

- ``"paper"``: the paper's ``u = 0`` (clipped into the bounds), ``dt = dt_min``;
- ``"interpolated"``: a smooth rest-to-rest path ``q(t) = q0 + (qf - q0) s(t / T)``
  (cubic ``s``), its inverse-dynamics torques ``M a + C v + g + K v`` at the interval
  midpoints, clipped; ``T`` is the shortest duration at which they fit the bounds;
- ``"bang-bang"``: every joint decoupled, a double integrator with inertia ``M_ii``:
  full available torque (bounds minus gravity) on the slowest joint, the others scaled to
  arrive together, all switching at ``T / 2``, plus gravity and friction along that path;
- ``"projected"``: the interpolated start moved onto the goal at its own dt by
  least-norm Newton steps on the fixed-step final state (in units of each joint's torque
  bound, the torques within their bounds): a start on the goal, from which the solve
  only has to shorten the move (its Newton steps are then restored onto the goal,
  :data:`tocopt.solver.steps.newton.NEWTON_RESTORATION`);
- ``"random:SEED"``: controls uniform in the bounds, dt the interpolated guess's times a
  factor in [0.8, 1.25] (for an :class:`~tocopt.ODESystem`, log-uniform in ``dt_bounds``),
  from ``numpy.random.default_rng(SEED)``.

``"interpolated"``, ``"projected"`` and ``"bang-bang"`` need a robot (a path in joint space); for an
ODESystem they are refused with :class:`~tocopt.InputError`.

:func:`resolve` turns ``SolverSettings.starts`` (a count or names) into the list of names;
:func:`make_start` builds one.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from tocopt.errors import InputError
from tocopt.solver.solution import Solution

__all__ = [
    "GENERATORS",
    "paper_start",
    "interpolated_start",
    "interpolated_path",
    "bang_bang_start",
    "projected_start",
    "random_start",
    "check_spec",
    "is_on_goal",
    "resolve",
    "restart_names",
    "make_start",
    "check_guess",
]

#: The named generators; ``"random"`` takes a seed (``"random:3"``).
GENERATORS = ("paper", "interpolated", "projected", "bang-bang", "random")

#: most starts of one solve: each start is one more whole solve (the MK2's takes about
#: a second, so 1000 starts take about 20 minutes on one core); a count of 10^8 built a
#: list of 10^8 names before any solve. Sweeps over many problems are
#: :func:`tocopt.solve_many`'s.
MAX_STARTS = 1000
#: the generators that need a path in joint space (a robot problem)
_ROBOT_ONLY = ("interpolated", "projected", "bang-bang")
#: the generators whose start is on the goal: their runs restore the Newton steps onto it
ON_GOAL = ("projected",)


def paper_start(problem) -> tuple[np.ndarray, float]:
    """The paper's start: ``u = 0`` clipped into the bounds, ``dt = dt_min``."""
    U = np.clip(np.zeros((problem.N, problem.m)), problem.u_lower, problem.u_upper)
    return U, float(problem.dt_bounds[0])


def _need_robot(problem, name: str) -> None:
    if not problem.is_robot:
        raise InputError(
            f"the {name!r} start needs a robot problem (a path in joint space); for an "
            f"ODESystem use 'paper' or 'random:SEED'"
        )


def _inverse_dynamics(problem, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """u = M(q) a + C(q, v) v + g(q) + K v for each row, shape (k, m) [N m]."""
    import pinocchio as pin

    robot = problem.robot
    model = robot.model
    data = model.createData()
    K = np.asarray(robot.friction, dtype=float)
    return np.array([pin.rnea(model, data, qi, vi, ai) + K * vi for qi, vi, ai in zip(q, v, a)])


def _cubic_path(problem, T: float, tau: np.ndarray):
    """q, v, a of the cubic rest-to-rest path of duration T at times tau * T."""
    m = problem.m
    q0, qf = np.asarray(problem.x0[:m]), np.asarray(problem.xf[:m])
    dq = qf - q0
    s = 3 * tau**2 - 2 * tau**3
    ds = (6 * tau - 6 * tau**2) / T
    dds = (6 - 12 * tau) / T**2
    return q0 + np.outer(s, dq), np.outer(ds, dq), np.outer(dds, dq)


def interpolated_path(problem, T: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (k, m) [rad] and velocities (k, m) [rad/s] of the interpolated start's
    cubic rest-to-rest path of duration T [s] at the times ``tau * T`` (tau in [0, 1])."""
    q, v, _ = _cubic_path(problem, T, np.asarray(tau, dtype=float))
    return q, v


def _violation(problem, U: np.ndarray) -> float:
    """Largest excess of U over the torque bounds, as a share of each joint's span."""
    lo, hi = problem.u_lower, problem.u_upper
    return float(np.max(np.maximum(U - hi, lo - U) / (hi - lo), initial=0.0))


def _interpolated(problem) -> tuple[np.ndarray, float, float]:
    """(U, dt, T) of the interpolated start, U unclipped."""
    N = problem.N
    tau = (np.arange(N) + 0.5) / N
    t_lo, t_hi = N * problem.dt_bounds[0], N * problem.dt_bounds[1]

    def torques(T: float) -> np.ndarray:
        return _inverse_dynamics(problem, *_cubic_path(problem, T, tau))

    # the violation falls with T (the inertial torques scale as 1 / T^2): the shortest
    # feasible T on a log grid, then bisection between it and the grid point below
    grid = np.geomspace(t_lo, t_hi, 25) if t_hi > t_lo else np.array([t_lo])
    viol = np.array([_violation(problem, torques(T)) for T in grid])
    feasible = np.flatnonzero(viol <= 0)
    if feasible.size == 0:  # nothing fits (gravity along the path): the least violation
        T = float(grid[int(np.argmin(viol))])
    elif feasible[0] == 0:
        T = float(grid[0])
    else:
        a, b = float(grid[feasible[0] - 1]), float(grid[feasible[0]])
        for _ in range(30):
            mid = 0.5 * (a + b)
            a, b = (a, mid) if _violation(problem, torques(mid)) <= 0 else (mid, b)
        T = b
    dt = float(np.clip(T / N, *problem.dt_bounds))
    return torques(N * dt), dt, N * dt


def interpolated_start(problem) -> tuple[np.ndarray, float]:
    """The inverse-dynamics torques of the shortest cubic rest-to-rest path that fits the
    torque bounds (clipped where none fits), ``dt = T / N`` (within ``dt_bounds``)."""
    _need_robot(problem, "interpolated")
    U, dt, _ = _interpolated(problem)
    return np.clip(U, problem.u_lower, problem.u_upper), dt


def projected_start(problem, steps: int = 8) -> tuple[np.ndarray, float]:
    """The interpolated start moved onto the goal: up to ``steps`` least-norm Newton steps
    on ``x_N(U) = x_f`` at the interpolated dt
    (:func:`tocopt.solver.steps.newton.least_norm_correction`, in units of each joint's torque
    bound), each halved until the largest residual falls (down to 1/1024, else the
    projection stops where it is), until every state is within 1e-6 of the goal.

    The cubic path's inverse-dynamics torques held over N intervals miss the goal (by
    0.85 rad on the Panda move ``panda-random-06``); four such steps reach it to 7e-6.
    """
    from tocopt.solver.steps.newton import least_norm_correction

    U, dt = interpolated_start(problem)
    N, m = U.shape
    lo, hi = np.tile(problem.u_lower, N), np.tile(problem.u_upper, N)
    unit = np.tile(np.maximum(np.abs(problem.u_lower), np.abs(problem.u_upper)), N)
    xf = np.asarray(problem.xf, float)
    lin = problem.linearize(U, dt)
    r = lin.final_state - xf
    for _ in range(steps):
        if np.max(np.abs(r)) < 1e-6:
            break
        u = U.reshape(-1)
        du = least_norm_correction(lin.final_state_jacobian()[:, :-1], r, u, lo, hi, unit,
                                   np.ones(u.size, bool))
        alpha = 1.0
        while alpha > 1e-3:
            trial = np.clip(u + alpha * du, lo, hi).reshape(N, m)
            r_trial = problem.final_state(trial, dt) - xf
            if np.max(np.abs(r_trial)) < np.max(np.abs(r)):
                break
            alpha *= 0.5
        else:
            break
        U = trial
        lin = problem.linearize(U, dt)
        r = lin.final_state - xf
    return U, float(dt)


def bang_bang_start(problem) -> tuple[np.ndarray, float]:
    """Decoupled per-joint bang-bang: each joint a double integrator with inertia
    ``M_ii`` (largest at the start, middle and goal) and the torque the bounds leave
    around gravity; the slowest joint at full torque, the others scaled to arrive at the
    same ``T``, all switching at ``T / 2``; gravity and friction along that path added,
    the result clipped."""
    _need_robot(problem, "bang-bang")
    robot, N, m = problem.robot, problem.N, problem.m
    q0, qf = np.asarray(problem.x0[:m]), np.asarray(problem.xf[:m])
    dq = qf - q0
    lo, hi = problem.u_lower, problem.u_upper
    poses = (q0, 0.5 * (q0 + qf), qf)
    inertia = np.max([np.diag(robot.mass_matrix(q)) for q in poses], axis=0)
    g = np.array([robot.gravity_torque(q) for q in poses])
    room = np.min(np.minimum(hi - g, g - lo), axis=0)
    room = np.maximum(room, 0.1 * (hi - lo))  # gravity eats the bound: keep a tenth
    T_joint = 2.0 * np.sqrt(np.abs(dq) * inertia / room)
    T = float(np.clip(np.max(T_joint, initial=0.0), N * problem.dt_bounds[0],
                      N * problem.dt_bounds[1]))
    dt = T / N
    t = (np.arange(N) + 0.5) * dt
    acc = 4.0 * dq / T**2  # |a| that reaches dq in T with one switch at T / 2
    first = (t < 0.5 * T)[:, None]
    a = np.where(first, acc, -acc)
    v = np.where(first, acc * t[:, None], acc * (T - t[:, None]))
    q = np.where(first, q0 + 0.5 * acc * t[:, None] ** 2,
                 qf - 0.5 * acc * (T - t[:, None]) ** 2)
    U = np.array([robot.gravity_torque(qi) for qi in q]) + inertia * a + robot.friction * v
    return np.clip(U, lo, hi), float(dt)


def random_start(problem, seed: int) -> tuple[np.ndarray, float]:
    """Controls uniform in the bounds; dt the interpolated start's times a factor in
    [0.8, 1.25] (robots) or log-uniform in ``dt_bounds`` (ODE systems); all from
    ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    U = rng.uniform(problem.u_lower, problem.u_upper, size=(problem.N, problem.m))
    lo, hi = problem.dt_bounds
    if problem.is_robot:
        _, dt_ref, _ = _interpolated(problem)
        dt = dt_ref * float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    else:
        dt = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
    return U, float(np.clip(dt, lo, hi))


def _parse(name) -> tuple[str, int | None]:
    if not isinstance(name, str):
        raise InputError(f"a start must be a name such as 'paper' or 'random:3', got {name!r}")
    base, _, seed = name.partition(":")
    if base not in GENERATORS:
        raise InputError(f"unknown start {name!r}; choose from {list(GENERATORS)} "
                         "('random:SEED' for a seeded random start)")
    if base != "random":
        if seed:
            raise InputError(f"start {name!r}: only 'random' takes a seed")
        return base, None
    if not seed:
        return base, None
    if not (seed.isascii() and seed.isdigit() and len(seed) <= 19):
        raise InputError(f"start {name!r:.80}: the seed after ':' must be a whole number of "
                         "at most 19 digits (0-9)")
    return base, int(seed)


def check_spec(spec) -> None:
    """Raise InputError unless ``spec`` is a count >= 1 or a non-empty sequence of start
    names (see the module docstring)."""
    if isinstance(spec, (bool, np.bool_)):
        raise InputError(f"starts must be a whole number >= 1 or a list of start names, got {spec!r}")
    if isinstance(spec, (int, np.integer)):
        if spec < 1:
            raise InputError(f"starts must be >= 1 (1: the paper's start only), got {spec}")
        if spec > MAX_STARTS:
            raise InputError(f"starts must be at most {MAX_STARTS}, got {spec}: each start is "
                             "one more whole solve (tocopt.solve_many runs sweeps)")
        return
    if isinstance(spec, str) or not isinstance(spec, Sequence) or len(spec) == 0:
        raise InputError(
            f"starts must be a whole number >= 1 or a non-empty list of start names "
            f"from {list(GENERATORS)}, got {spec!r}"
        )
    if len(spec) > MAX_STARTS:
        raise InputError(f"at most {MAX_STARTS} starts, got {len(spec)}: each start is one "
                         "more whole solve")
    for name in spec:
        _parse(name)


def resolve(spec, problem) -> tuple[str, ...]:
    """The start names that ``spec`` (``SolverSettings.starts``) means for ``problem``.

    A count k takes the first k of ``paper, bang-bang, random:1, random:2, random:3,
    ...`` (for an ODESystem: ``paper, random:1, random:2, ...``), the order of what they
    bought in ``benchmarks/suite/portfolio.py``: beside the paper start, ``bang-bang``
    reached the best-known t_f on at least as many problems as ``random:1`` on each of the
    suite, the holdout and two fresh draws (48, 26, 24, 25 against 45, 24, 23, 25), for
    less CPU. ``interpolated`` and ``projected`` run only when named (``projected`` is
    the default's second restart): from the interpolated start the penalty method creeps
    at Q = 1e4 (no frictionless two-link move converged within 300 iterations). Names are kept in order; a
    ``"random"`` without a seed gets the next unused one (1, 2, ...).
    """
    check_spec(spec)
    if isinstance(spec, (int, np.integer)):
        k = int(spec)
        order = ["paper", "bang-bang", "random:1"] if problem.is_robot else ["paper", "random:1"]
        names = order[:k]
        names += [f"random:{i}" for i in range(2, k - len(names) + 2)]
        return tuple(names)
    parsed = [_parse(name) for name in spec]
    used = {seed for base, seed in parsed if seed is not None}
    out, nxt = [], 1
    for base, seed in parsed:
        if base == "random" and seed is None:
            while nxt in used:
                nxt += 1
            seed = nxt
            used.add(seed)
        out.append(base if seed is None else f"{base}:{seed}")
    return tuple(out)


def restart_names(restarts, problem, exclude=()) -> tuple[str, ...]:
    """The starts of ``SolverSettings.restarts`` that can follow an abandoned start on
    ``problem``, in order: names as :func:`resolve` reads them, without those in
    ``exclude`` (the starts already due) and, for an ODESystem, without the ones that need
    a robot (``interpolated``, ``projected``, ``bang-bang``). None for a problem with path constraints
    (joint limits, clearance): every generator but the paper's ignores them, and from a
    start far outside them the constrained Gauss-Newton QPs are elastic and costly (a
    joint-limited Panda move: 100 iterations from ``bang-bang`` took 140 s, and did not
    reach the goal)."""
    if not restarts or (problem.is_robot and problem.constraints()):
        return ()
    out = []
    for name in resolve(tuple(restarts), problem):
        if name in exclude or name in out:
            continue
        if _parse(name)[0] in _ROBOT_ONLY and not problem.is_robot:
            continue
        out.append(name)
    return tuple(out)


def is_on_goal(name: str) -> bool:
    """Whether the start called ``name`` is on the goal (:data:`ON_GOAL`); ``'given'``
    (a user's guess) and every other start are not."""
    return name in ON_GOAL


def make_start(problem, name: str) -> tuple[np.ndarray, float]:
    """The start called ``name`` (``'paper'``, ``'interpolated'``, ``'projected'``,
    ``'bang-bang'`` or ``'random:SEED'``) for ``problem``: ``(controls (N, m), dt)``."""
    base, seed = _parse(name)
    if base == "paper":
        return paper_start(problem)
    if base == "interpolated":
        return interpolated_start(problem)
    if base == "projected":
        return projected_start(problem)
    if base == "bang-bang":
        return bang_bang_start(problem)
    return random_start(problem, 0 if seed is None else seed)


def check_guess(problem, guess) -> tuple[np.ndarray, float]:
    """A user's initial guess as ``(U (N, m), dt)``, clipped into the bounds: ``guess`` is
    ``(controls, dt)``, a :class:`tocopt.Solution`, or None for the paper's start
    (:func:`paper_start`). InputError for anything else."""
    if guess is None:
        return paper_start(problem)
    if isinstance(guess, Solution):
        guess = (guess.controls, guess.dt)
    try:
        controls, dt = guess
    except (TypeError, ValueError):
        raise InputError("initial_guess must be (controls (N, m), dt) or a Solution") from None
    U, t = problem.check_controls(controls, dt)
    U = np.clip(U, problem.u_lower, problem.u_upper)
    t = float(np.clip(t, *problem.dt_bounds))
    return U, t
