"""Does the motion still land when the model is a few percent wrong?

:func:`robustness` re-simulates a solution's torques on perturbed copies of its robot:
each link's mass and rotational inertia scaled by one factor drawn uniformly in
``1 +- mass_error``, each joint's viscous friction by a factor in ``1 +- friction_error``,
and optionally a Gaussian torque noise held on each interval. Every perturbed model runs
twice:

- open loop: the planned torques ``u*_k``;
- with feedback: ``u_k = u*_k + K_k (x_k - x*_k)`` at each switch, ``K_k`` the
  time-varying LQR gains (:mod:`tocopt.execution.feedback`) and ``x*_k`` the planned
  state at the switch (the nominal DOP853 re-simulation); with ``feedback_rate_hz``, at
  that rate instead (gains of the finer grid, each control interval split into
  ``ceil(dt * rate)`` equal updates);

in both, the torque sent is clipped to the robot's physical bounds (the planned torques
use only ``1 - torque_margin`` of them). Each interval is integrated with DOP853 at the
solution's check tolerances, as :meth:`tocopt.Solution.sample` does, so that a run on
the unperturbed model ends exactly where the solver's check did.

The draws come from ``numpy.random.default_rng(seed)`` before any run, so the report is
the same whether the runs are made one after another or in parallel processes.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

from tocopt.errors import InputError
from tocopt.execution.sampling import check_rate, check_tolerances

__all__ = ["LoopResult", "RobustnessReport", "robustness", "perturbed_robot", "PATH_POINTS"]

#: Path samples per control interval kept for each run (for the plot of tracked paths).
PATH_POINTS = 5

#: At most this many perturbed models per call.
MAX_SAMPLES = 100_000


@dataclass(frozen=True, eq=False)
class LoopResult:
    """The runs of one controller (open loop or feedback) over the perturbed models.

    Attributes
    ----------
    final_error : ndarray, shape (S,)
        ``max |x_N - x_f|`` of each run (positions [rad] and velocities [rad/s] alike, as
        the solver's tolerances).
    position_error, velocity_error : ndarray, shape (S,)
        ``max |q_N - q_f|`` [rad] and ``max |v_N - v_f|`` [rad/s].
    reached : ndarray of bool, shape (S,)
        Both within the report's tolerance.
    clipped : ndarray of int, shape (S,)
        Intervals on which some torque was clipped to the physical bounds.
    paths : ndarray, shape (S, N * PATH_POINTS + 1, m)
        Joint positions [rad] at the report's ``t``.
    """

    final_error: np.ndarray
    position_error: np.ndarray
    velocity_error: np.ndarray
    reached: np.ndarray
    clipped: np.ndarray
    paths: np.ndarray

    @property
    def median(self) -> float:
        return float(np.median(self.final_error))

    @property
    def p95(self) -> float:
        """The 95th percentile of the final error (linear interpolation)."""
        return float(np.percentile(self.final_error, 95))

    @property
    def worst(self) -> float:
        return float(np.max(self.final_error))

    @property
    def share_reached(self) -> float:
        return float(np.mean(self.reached))

    def to_dict(self) -> dict:
        return {"median": self.median, "p95": self.p95, "worst": self.worst,
                "share_reached": self.share_reached,
                "final_error": self.final_error.tolist(),
                "position_error": self.position_error.tolist(),
                "velocity_error": self.velocity_error.tolist(),
                "clipped": self.clipped.tolist()}


@dataclass(frozen=True, eq=False)
class RobustnessReport:
    """What :func:`robustness` found.

    Attributes
    ----------
    samples, seed : int
    mass_error, friction_error, torque_noise, tolerance : float
        As passed to :func:`robustness`.
    mass_factors : ndarray, shape (S, L)
        The factor on each moving link's mass and inertia, per run.
    friction_factors : ndarray, shape (S, m)
    t : ndarray, shape (N * PATH_POINTS + 1,)
        Times of the paths [s].
    nominal_path : ndarray, shape (N * PATH_POINTS + 1, m)
        The planned joint positions [rad].
    nominal_error : float
        ``max |x_N - x_f|`` of the planned torques on the unperturbed model.
    open_loop, feedback : LoopResult
    joint_names : list of str
    substeps : int
        Feedback updates per control interval.
    """

    samples: int
    seed: int
    mass_error: float
    friction_error: float
    torque_noise: float
    tolerance: float
    mass_factors: np.ndarray
    friction_factors: np.ndarray
    t: np.ndarray
    nominal_path: np.ndarray
    nominal_error: float
    open_loop: LoopResult
    feedback: LoopResult
    joint_names: list
    substeps: int = 1

    @property
    def improvement(self) -> float:
        """Open-loop 95th percentile over the feedback's (inf if the feedback's is 0)."""
        fb = self.feedback.p95
        return math.inf if fb == 0 else self.open_loop.p95 / fb

    def summary(self) -> str:
        """A few lines for a terminal."""
        head = (f"robustness: {self.samples} perturbed models (seed {self.seed}): masses and "
                f"inertias +-{100 * self.mass_error:g} %, friction +-{100 * self.friction_error:g} %"
                + (f", torque noise {100 * self.torque_noise:g} % of the half range" if self.torque_noise else "")
                + f"; nominal final error {self.nominal_error:.2e}")
        rows = []
        for name, r in (("open loop", self.open_loop), ("feedback", self.feedback)):
            rows.append(f"{name:>10}: final error median {r.median:.2e}, 95th percentile "
                        f"{r.p95:.2e}, worst {r.worst:.2e}; within {self.tolerance:g} "
                        f"(rad, rad/s): {100 * r.share_reached:.0f} %"
                        + (f"; torque clipped on {int(np.sum(r.clipped))} intervals"
                           if np.any(r.clipped) else ""))
        rate = ("at the switches" if self.substeps == 1 else
                f"{self.substeps} updates per control interval")
        rows.append(f"feedback ({rate}): 95th percentile {self.improvement:.3g}x below open loop")
        return head + "\n" + "\n".join(rows)

    def to_dict(self) -> dict:
        """JSON-ready: settings, draws, and both controllers' statistics and errors."""
        return {"samples": self.samples, "seed": self.seed, "mass_error": self.mass_error,
                "friction_error": self.friction_error, "torque_noise": self.torque_noise,
                "tolerance": self.tolerance, "nominal_error": self.nominal_error,
                "substeps": self.substeps,
                "improvement_p95": self.improvement,
                "mass_factors": self.mass_factors.tolist(),
                "friction_factors": self.friction_factors.tolist(),
                "open_loop": self.open_loop.to_dict(), "feedback": self.feedback.to_dict()}


def perturbed_robot(robot, mass_factors, friction_factors):
    """A copy of ``robot`` with link j's mass and rotational inertia times
    ``mass_factors[j - 1]`` (j = 1.. the model's moving bodies) and friction times
    ``friction_factors`` (m,). The centres of mass stay put."""
    model = pin.Model(robot.model)
    for j, s in enumerate(np.asarray(mass_factors, dtype=float), start=1):
        inertia = model.inertias[j]
        model.inertias[j] = pin.Inertia(inertia.mass * s, inertia.lever, inertia.inertia * s)
    return replace(robot, model=model,
                   friction=np.asarray(robot.friction) * np.asarray(friction_factors, dtype=float))


# ----------------------------------------------------------------------------- the runs
@dataclass(frozen=True, eq=False)
class _Job:
    """Everything one run needs (kept in a module global for forked workers). The
    feedback runs on the grid of ``substeps`` updates per control interval."""

    robot: Any
    x0: np.ndarray
    xf: np.ndarray
    U: np.ndarray
    dt: float
    substeps: int
    K: np.ndarray
    X_ref: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    rtol: float
    atol: float
    tolerance: float
    mass: np.ndarray
    friction: np.ndarray
    noise: np.ndarray


_JOB: _Job | None = None


def _simulate(job: _Job, dyn, noise, feedback: bool):
    """(final state, positions at the path times, clipped intervals) of one run; ``noise``
    (N, m) is held on each control interval."""
    N, m = job.U.shape
    s = job.substeps if feedback else 1
    h = job.dt / s
    t_path = job.dt * np.arange(N * PATH_POINTS + 1) / PATH_POINTS
    # the (sub)interval each path time ends, so that it is read from that run's steps
    owner = np.clip(np.ceil(t_path / h - 1e-9).astype(int) - 1, 0, N * s - 1)
    x = np.array(job.x0, dtype=float)
    path = np.empty((N * PATH_POINTS + 1, m))
    clipped = 0
    for j in range(N * s):
        k = j // s
        u = job.U[k] + noise[k]
        if feedback:
            u = u + job.K[j] @ (x - job.X_ref[j])
        sent = np.clip(u, job.lower, job.upper)
        clipped += int(np.any(sent != u))
        t0 = j * h
        sol = solve_ivp(lambda _t, y: dyn.f(y, sent), (t0, t0 + h), x, method="DOP853",
                        rtol=job.rtol, atol=job.atol, dense_output=True)
        if not sol.success:  # pragma: no cover - DOP853 on a smooth ODE
            raise RuntimeError(f"DOP853 failed on interval {j}: {sol.message}")
        rows = np.flatnonzero(owner == j)
        if rows.size:
            path[rows] = sol.sol(np.clip(t_path[rows], t0, t0 + h))[:m].T
        x = sol.y[:, -1]
    path[0] = job.x0[:m]
    path[-1] = x[:m]
    return x, path, clipped


def _run(i: int):
    """Run ``i`` of the job in :data:`_JOB`: open loop and feedback on one perturbed model."""
    job = _JOB
    dyn = perturbed_robot(job.robot, job.mass[i], job.friction[i]).dynamics()
    return tuple(_simulate(job, dyn, job.noise[i], fb) for fb in (False, True))


def _die_with_parent(parent: int) -> None:
    """Worker initializer: end this process when the parent goes (SIGTERM on Linux by
    prctl, else when the parent's pid changes at the next task)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is the parent's to handle
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # the parent went before prctl took effect
        os._exit(1)


def _parallel_possible() -> bool:
    return ("fork" in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon)


def _checked(value, name: str, low: float, high: float, high_open: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{name} must be a number, got {value!r}")
    x = float(value)
    ok = math.isfinite(x) and low <= x and (x < high if high_open else x <= high)
    if not ok:
        bracket = ")" if high_open else "]"
        raise InputError(f"{name} must be in [{low:g}, {high:g}{bracket}, got {value!r}")
    return x


def _whole(value, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
        raise InputError(f"{name} must be a whole number from {low} to {high}, got {value!r}")
    return int(value)


def robustness(solution, samples: int = 100, mass_error: float = 0.05,
               friction_error: float = 0.2, torque_noise: float = 0.0, seed: int = 0,
               gains=None, tolerance: float = 1e-2, workers: int | None = None,
               feedback_rate_hz: float | None = None,
               progress: Callable[[int, int], None] | None = None) -> RobustnessReport:
    """Re-simulate a solution on perturbed models, open loop and with feedback.

    Parameters
    ----------
    solution : tocopt.Solution
        A solution of a robot problem.
    samples : int
        Perturbed models (1 to 100 000; default 100).
    mass_error : float
        Each link's mass and inertia times a factor drawn uniformly in
        ``[1 - mass_error, 1 + mass_error]`` (in [0, 1); default 0.05).
    friction_error : float
        Each joint's friction times a factor in ``[1 - e, 1 + e]`` (in [0, 1]; default 0.2).
    torque_noise : float
        Standard deviation of a Gaussian torque error held on each interval, as a share of
        half each joint's physical torque range (>= 0; default 0: none).
    seed : int
        Seed of ``numpy.random.default_rng`` for every draw (>= 0).
    gains : ndarray, shape (N s, m, n), or Gains, optional
        The feedback gains (s updates per control interval); default the solution's saved
        gains, else :func:`tocopt.execution.feedback.feedback_gains` with its default
        weights (at ``feedback_rate_hz``).
    feedback_rate_hz : float, optional
        Run the feedback at this rate [Hz] (each control interval split into
        ``ceil(dt * rate)`` updates, gains of that grid) instead of at the switches only.
        Not with ``gains``.
    tolerance : float
        A run reaches the goal when it ends within this of it in every position [rad] and
        velocity [rad/s] (default 0.01).
    workers : int, optional
        Processes to run the models in (default: one per core; 1: in this process, one
        after another). Forked; each ends with this process.
    progress : callable (done, total), optional
        Called after each model.

    Returns
    -------
    RobustnessReport

    Raises
    ------
    InputError
        A parameter out of range, gains of the wrong shape, or a problem that is not a
        robot; before any run.
    """
    problem = solution.problem
    if not getattr(problem, "is_robot", False):
        raise InputError("robustness() needs a robot problem (it perturbs link masses)")
    S = _whole(samples, "samples", 1, MAX_SAMPLES)
    mass_error = _checked(mass_error, "mass_error", 0.0, 1.0, True)
    friction_error = _checked(friction_error, "friction_error", 0.0, 1.0, False)
    torque_noise = _checked(torque_noise, "torque_noise", 0.0, 10.0, False)
    tolerance = _checked(tolerance, "tolerance", 0.0, math.inf, True)
    if tolerance <= 0:
        raise InputError(f"tolerance must be > 0, got {tolerance!r}")
    seed = _whole(seed, "seed", 0, 2**63 - 1)
    workers = (os.cpu_count() or 1) if workers is None else _whole(workers, "workers", 1, 1024)
    U = np.asarray(solution.controls, dtype=float)
    N, m = U.shape
    n = 2 * m
    substeps = 1
    if feedback_rate_hz is not None:
        if gains is not None:
            raise InputError("give gains or feedback_rate_hz, not both (the gains fix the rate)")
        substeps = max(1, int(math.ceil(float(solution.dt) * check_rate(feedback_rate_hz) - 1e-9)))
    K, substeps = _gains(solution, gains, N, m, n, substeps)

    robot = problem.robot
    lower = np.asarray(getattr(problem, "u_lower_physical", problem.u_lower), dtype=float)
    upper = np.asarray(getattr(problem, "u_upper_physical", problem.u_upper), dtype=float)
    bodies = robot.model.njoints - 1
    rng = np.random.default_rng(seed)
    mass = rng.uniform(1.0 - mass_error, 1.0 + mass_error, (S, bodies))
    friction = rng.uniform(1.0 - friction_error, 1.0 + friction_error, (S, m))
    noise = rng.standard_normal((S, N, m)) * (torque_noise * 0.5 * (upper - lower))
    rtol, atol = check_tolerances(solution)
    x0, xf = np.asarray(problem.x0, dtype=float), np.asarray(problem.xf, dtype=float)
    X_ref, _, _ = problem.resimulate(U, solution.dt, rtol=rtol, atol=atol)
    nominal_error = float(np.max(np.abs(X_ref[-1] - xf)))
    if substeps > 1:  # the feedback's references: the motion at its own switches
        from tocopt.execution.feedback import fine_grid

        fine, Uf, h = fine_grid(problem, U, solution.dt, substeps)
        X_ref, _, _ = fine.resimulate(Uf, h, rtol=rtol, atol=atol)
    job = _Job(robot, x0, xf, U, float(solution.dt), substeps, K, X_ref, lower, upper, rtol,
               atol, tolerance, mass, friction, noise)
    nominal = _Job(**{**job.__dict__, "mass": np.ones((1, bodies)), "friction": np.ones((1, m)),
                      "noise": np.zeros((1, N, m))})
    _, nominal_path, _ = _simulate(nominal, robot.dynamics(), nominal.noise[0], False)
    runs = _run_all(job, S, workers, progress)

    t = solution.dt * np.arange(N * PATH_POINTS + 1) / PATH_POINTS
    loops = []
    for which in (0, 1):
        finals = np.array([r[which][0] for r in runs]) - xf
        pos = np.max(np.abs(finals[:, :m]), axis=1)
        vel = np.max(np.abs(finals[:, m:]), axis=1)
        loops.append(LoopResult(np.maximum(pos, vel), pos, vel,
                                (pos <= tolerance) & (vel <= tolerance),
                                np.array([r[which][2] for r in runs]),
                                np.array([r[which][1] for r in runs])))
    return RobustnessReport(S, seed, mass_error, friction_error, torque_noise, tolerance, mass,
                            friction, t, nominal_path, nominal_error,
                            loops[0], loops[1], list(robot.joint_names), substeps)


def _gains(solution, gains, N, m, n, substeps) -> tuple[np.ndarray, int]:
    """(K (N s, m, n), s): the gains given, saved (at the asked rate) or computed."""
    from tocopt.execution.feedback import Gains, gains_for

    if gains is None:
        saved = getattr(solution, "gains", None)
        gains = saved if saved is not None and saved.substeps == substeps else gains_for(
            solution.problem, solution.controls, solution.dt, substeps=substeps)
    if isinstance(gains, Gains):
        gains = gains.K
    try:
        K = np.array(gains, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"gains must be numbers of shape ({N} s, {m}, {n})") from None
    if (K.ndim != 3 or K.shape[1:] != (m, n) or K.shape[0] % N or not K.shape[0]
            or not np.all(np.isfinite(K))):
        raise InputError(f"gains must be finite numbers of shape ({N} s, {m}, {n}) (s updates "
                         f"per control interval), got shape {K.shape}")
    return K, K.shape[0] // N


def _run_all(job: _Job, S: int, workers: int, progress) -> list:
    global _JOB
    _JOB = job
    try:
        if workers <= 1 or S == 1 or not _parallel_possible():
            out = []
            for i in range(S):
                out.append(_run(i))
                if progress is not None:
                    progress(i + 1, S)
            return out
        ctx = multiprocessing.get_context("fork")
        out = [None] * S
        with ProcessPoolExecutor(max_workers=min(workers, S), mp_context=ctx,
                                 initializer=_die_with_parent, initargs=(os.getpid(),)) as pool:
            chunk = max(1, S // (4 * workers))
            for done, (i, result) in enumerate(zip(range(S), pool.map(_run, range(S), chunksize=chunk)), 1):
                out[i] = result
                if progress is not None:
                    progress(done, S)
        return out
    finally:
        _JOB = None
