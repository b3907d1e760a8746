"""The result of a solve: a value with the motion, its checks, and how it was found."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from tocopt.options import QPSolver

__all__ = ["Status", "IterationRecord", "FinalStateError", "StartRecord", "Solution"]

#: Two converged starts agree when their t_f differ by at most this share of the smaller.
AGREE_RTOL = 1e-4


class Status(Enum):
    """How a solve ended."""

    CONVERGED = "converged"
    """The switching rule terminated and the re-simulated final state is within tolerance."""
    MAX_ITERATIONS = "max_iterations"
    """The iteration limit was reached first; the best iterate is returned."""
    STALLED = "stalled"
    """No further progress, with the final-state residual still above tolerance."""
    UNREACHABLE = "unreachable"
    """The goal is not reached within N * dt_max: dt sits at its upper bound with a
    residual above tolerance."""
    INTERRUPTED = "interrupted"
    """Stopped by the user (KeyboardInterrupt); the best iterate is returned."""

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class IterationRecord:
    """One iteration of the solver.

    Attributes
    ----------
    iteration : int
    method : str
        ``'CG'``, ``'GN'``, or ``'NT'`` (the Newton step on the Lagrangian,
        :mod:`tocopt.solver.steps.newton`; its ``rollouts`` count one linearisation per free
        variable).
    J : float
        Objective after the step, ``t_f + |x_N - x_f|_Q^2``.
    t_final : float
        ``N dt`` after the step [s].
    residual : float
        ``max |x_N - x_f|`` after the step (fixed-step integration).
    step : float
        ``|alpha dp|``, the 2-norm of the step taken.
    alpha : float
        Step size along the direction.
    rollouts : int
        Forward integrations this iteration spent: plain rollouts and linearisations
        (rollouts with Jacobians) together.
    time : float
        Wall time since the solve started [s].
    stage : int
        Penalty continuation stage (0 first).
    q_max : float
        Largest penalty weight in force.
    start : str
        The start this iteration belongs to in a multi-start solve (a
        :mod:`tocopt.multistart.starts` name, or ``'given'``), so that the records of starts run
        at once can be told apart; ``''`` for a lone solve.
    """

    iteration: int
    method: str
    J: float
    t_final: float
    residual: float
    step: float
    alpha: float
    rollouts: int
    time: float
    stage: int = 0
    q_max: float = 0.0
    start: str = ""

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class FinalStateError:
    """How far the motion ends from the goal, and how much of that is integration error.

    Attributes
    ----------
    residual : ndarray, shape (n,)
        ``x_N - x_f`` with the solver's fixed-step integration.
    residual_resimulated : ndarray, shape (n,)
        ``x_N - x_f`` re-simulated with scipy's DOP853 at the solver's check tolerances
        (``StoppingSettings.check_rtol`` and ``check_atol``, 1e-10 and 1e-12 by default).
    position : float
        ``max |q_N - q_f|``, re-simulated [rad].
    velocity : float
        ``max |v_N - v_f|``, re-simulated [rad/s].
    integration : float
        ``max |x_N(RK4) - x_N(DOP853)|``: the fixed-step integration error.
    """

    residual: np.ndarray
    residual_resimulated: np.ndarray
    position: float
    velocity: float
    integration: float

    @property
    def max(self) -> float:
        """The larger of :attr:`position` and :attr:`velocity`."""
        return max(self.position, self.velocity)

    def __float__(self) -> float:
        return self.max

    def to_dict(self) -> dict:
        return {
            "residual": self.residual.tolist(),
            "residual_resimulated": self.residual_resimulated.tolist(),
            "position": self.position,
            "velocity": self.velocity,
            "integration": self.integration,
        }


@dataclass(frozen=True)
class StartRecord:
    """How one start of a multi-start solve ended (see ``SolverSettings.starts``).

    Attributes
    ----------
    name : str
        The start (``'paper'``, ``'interpolated'``, ``'bang-bang'``, ``'random:SEED'``,
        ``'given'`` for a user's initial guess).
    status : Status
    t_final : float
        ``N dt`` that this start ended at [s].
    iterations : int
    wall_time : float
        [s].
    abandoned : bool
        Given up far from the goal for another start (``SolverSettings.abandon_after``);
        its status is then ``stalled``.
    """

    name: str
    status: Status
    t_final: float
    iterations: int
    wall_time: float
    abandoned: bool = False

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    def to_dict(self) -> dict:
        return {"name": self.name, "status": self.status.value, "t_final": float(self.t_final),
                "iterations": int(self.iterations), "wall_time": float(self.wall_time),
                "abandoned": bool(self.abandoned)}

    @classmethod
    def from_dict(cls, d: dict) -> "StartRecord":
        return cls(str(d["name"]), Status(d["status"]), float(d["t_final"]),
                   int(d["iterations"]), float(d["wall_time"]), bool(d.get("abandoned", False)))


def distinct_optima(times, rtol: float = AGREE_RTOL) -> tuple[float, ...]:
    """The distinct values of ``times`` [s], ascending: values within ``rtol`` (relative
    to the smaller) of the previous distinct one count as the same optimum."""
    out: list[float] = []
    for t in sorted(float(x) for x in times):
        if not out or t - out[-1] > rtol * out[-1]:
            out.append(t)
    return tuple(out)


@dataclass(frozen=True, eq=False)
class Solution:
    """A time-optimal motion.

    Attributes
    ----------
    problem : TimeOptimalProblem
        What was solved.
    controls : ndarray, shape (N, m)
        Torque held on each interval [N m].
    dt : float
        Interval width [s].
    states : ndarray, shape (N + 1, n)
        ``[q, v]`` at the interval boundaries (fixed-step integration) [rad, rad/s].
    status : Status
    message : str
        A sentence on how the solve ended.
    final_state_error : FinalStateError
    iterations : int
    history : tuple of IterationRecord
    rollouts : int
        Plain rollouts (no Jacobians) over the whole solve: line-search trials and J
        evaluations.
    linearizations : int
        Rollouts with Jacobians over the whole solve (counted apart from ``rollouts``).
    qp_counts : dict
        Gauss-Newton QPs solved by each QP solver, ``{'interior-point': k,
        'proxsuite': j}`` (the final optimality check included).
    wall_time : float
        [s].
    weights : ndarray, shape (n,)
        The penalty weights Q in force at the end.
    settings : dict
        The solver settings used (JSON-ready).
    initial_guess : dict
        ``{'controls': (N, m) list, 'dt': float}`` the solve started from (with
        ``'start'``, the start's name, when several starts ran).
    starts : tuple of StartRecord
        One record per start when several ran (``SolverSettings.starts``), in the order
        they ran; empty for a single-start solve. The solution is the best of them: the
        converged start with the smallest t_f (else the one nearest the goal).
        ``iterations``, ``history``, ``rollouts``, ``linearizations`` and ``qp_counts``
        are that start's run; ``wall_time`` is the whole solve, every start included.
    gains : tocopt.execution.feedback.Gains or None
        Feedback gains saved with the motion (:meth:`with_gains`), else None.
    """

    problem: Any
    controls: np.ndarray
    dt: float
    states: np.ndarray
    status: Status
    message: str
    final_state_error: FinalStateError
    iterations: int
    history: tuple = ()
    rollouts: int = 0
    linearizations: int = 0
    qp_counts: dict = field(default_factory=lambda: dict.fromkeys(QPSolver.names(), 0))
    wall_time: float = 0.0
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    settings: dict = field(default_factory=dict)
    initial_guess: dict = field(default_factory=dict)
    #: the joint limits of the DOP853 re-simulation (20 samples per interval): a
    #: :class:`tocopt.problem.constraints.LimitsReport`, or None if the problem did not enforce
    #: them (``tocopt.problem.constraints.solution_limits(sol)`` measures them anyway)
    limits: Any = None
    starts: tuple = ()
    gains: Any = None

    @property
    def starts_run(self) -> int:
        """How many starts ran (1 for a single-start solve)."""
        return max(1, len(self.starts))

    @property
    def local_optima(self) -> tuple[float, ...]:
        """The distinct t_f [s] of the converged starts, ascending (each a verified local
        optimum; values within 1e-4 relative count as one)."""
        if not self.starts:
            return (self.t_final,) if self.converged else ()
        return distinct_optima(r.t_final for r in self.starts if r.converged)

    @property
    def starts_agreed(self) -> int:
        """How many converged starts ended within 1e-4 relative of this solution's t_f."""
        if not self.starts:
            return int(self.converged)
        t = self.t_final
        return sum(1 for r in self.starts
                   if r.converged and abs(r.t_final - t) <= AGREE_RTOL * min(t, r.t_final))

    @cached_property
    def clearance(self):
        """The closest approach to the obstacles (and between the robot's own bodies with
        ``self_collision``) over a DOP853 re-simulation at 20 samples per interval: a
        :class:`tocopt.problem.constraints.ClearanceReport` (minimum [m], when, which bodies, the
        witness points), or None if the problem has no scene and no self-collision."""
        kind = getattr(self.problem, "clearance_constraint", None)
        if kind is None:
            return None
        from tocopt.problem.constraints.clearance import clearance_report
        from tocopt.problem.constraints.report import DENSE_POINTS

        _, t, X = self.problem.resimulate(self.controls, self.dt, dense_points=DENSE_POINTS,
                                          rtol=1e-10, atol=1e-12)
        return clearance_report(kind, t, X, DENSE_POINTS)

    @property
    def t_final(self) -> float:
        """Motion time ``N dt`` [s]."""
        return float(self.problem.N * self.dt)

    @property
    def times(self) -> np.ndarray:
        """Interval boundaries ``t_k = k dt``, shape (N + 1,) [s]."""
        return self.dt * np.arange(self.problem.N + 1)

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    @property
    def positions(self) -> np.ndarray:
        """Joint positions at the interval boundaries, shape (N + 1, m) [rad]."""
        return self.states[:, : self.states.shape[1] // 2]

    @property
    def velocities(self) -> np.ndarray:
        """Joint velocities at the interval boundaries, shape (N + 1, m) [rad/s]."""
        return self.states[:, self.states.shape[1] // 2 :]

    def saturation(self, rel_tol: float = 1e-6) -> np.ndarray:
        """Which controls sit at a bound, shape (N, m) bool."""
        lo, hi = self.problem.u_lower, self.problem.u_upper
        span = hi - lo
        return (self.controls <= lo + rel_tol * span) | (self.controls >= hi - rel_tol * span)

    def summary(self) -> str:
        """A few lines for a terminal."""
        e = self.final_state_error
        return (
            f"status: {self.status.value} ({self.message})\n"
            f"t_f = {self.t_final:.6f} s (N = {self.problem.N}, dt = {self.dt:.6f} s)\n"
            + self._margin_summary()
            + f"final-state error (DOP853): position {e.position:.2e} rad, velocity "
            f"{e.velocity:.2e} rad/s; integration error {e.integration:.1e}\n"
            f"iterations: {self.iterations}, rollouts: {self.rollouts}, linearisations: "
            f"{self.linearizations}, wall time: {self.wall_time:.2f} s"
            + self._limits_summary()
            + ("" if self.clearance is None else "\n" + self.clearance.line())
        ) + self._starts_summary()

    def _starts_summary(self) -> str:
        if len(self.starts) < 2:
            # the method is local: from another start it may converge to a faster motion
            return ("\na local optimum of one start; other starts may find a faster one "
                    "(SolverSettings.starts, tocopt solve --starts)" if self.converged else "")
        optima = self.local_optima
        k = len(optima)
        listing = ", ".join(f"{t:.4f} s" for t in optima)
        text = (f"\nbest of {len(self.starts)} starts; "
                + (f"{k} distinct local optim{'um' if k == 1 else 'a'}: {listing}" if k
                   else "none converged"))
        failed = sum(1 for r in self.starts if not r.converged and not r.abandoned)
        chosen = self.initial_guess.get("start")
        text += (f"\n{self.starts_agreed} of {len(self.starts)} starts agree on the best"
                 + (f" (kept: {chosen})" if chosen else "")
                 + (f"; {failed} did not converge" if failed else "")
                 + "".join(f"; {r.name} abandoned far from the goal after {r.iterations} "
                           "iterations" for r in self.starts if r.abandoned)
                 + f"; iterations over all starts: {sum(r.iterations for r in self.starts)}")
        return text

    def _margin_summary(self) -> str:
        margin = getattr(self.problem, "torque_margin", 0.0)
        if not margin:
            return ""
        return (f"torque margin {100 * margin:g} %: planned within {100 * (1 - margin):g} % of "
                "the torque range, the rest kept for feedback\n")

    def _limits_summary(self) -> str:
        if self.limits is None:
            if getattr(self.problem, "is_robot", False):
                return "\njoint ranges and speed limits: not enforced (state_limits=False)"
            return ""
        if not getattr(self.limits, "enforced", True):
            # measured only (a solve with clearance but state_limits=False)
            return ("\njoint ranges and speed limits: not enforced (state_limits=False); "
                    "measured (DOP853, 20 samples per interval):\n" + "\n".join(self.limits.lines()))
        return "\njoint limits (DOP853, 20 samples per interval):\n" + "\n".join(self.limits.lines())

    # ------------------------------------------------------------------ user side
    def sample(self, rate_hz: float):
        """The motion at a controller's rate ``rate_hz`` [Hz], re-simulated with DOP853:
        ``t, q, v, a, tau = solution.sample(1000)`` (see
        :func:`tocopt.execution.sampling.sample`)."""
        from tocopt.execution.sampling import sample

        return sample(self, rate_hz)

    def feedback_gains(self, Q=None, R=None, Q_final=None, substeps: int = 1) -> np.ndarray:
        """Time-varying LQR gains K_k, shape (N substeps, m, n), for
        ``u = u*_k + K_k (x - x*_k)`` at the knots (see
        :func:`tocopt.execution.feedback.feedback_gains`)."""
        from tocopt.execution.feedback import feedback_gains

        return feedback_gains(self, Q=Q, R=R, Q_final=Q_final, substeps=substeps)

    def with_gains(self, Q=None, R=None, Q_final=None, substeps: int = 1) -> "Solution":
        """A copy of this solution holding its feedback gains and their weights (saved with
        it by :meth:`save`); the weights as in :meth:`feedback_gains`."""
        from dataclasses import replace

        from tocopt.execution.feedback import gains_for

        return replace(self, gains=gains_for(self.problem, self.controls, self.dt, Q, R, Q_final,
                                             substeps))

    def save(self, path) -> Path:
        """Write this solution to a JSON result file, atomically (see :func:`tocopt.io.writing.save`).

        ``tocopt.load(path)`` gives it back, array for array.
        """
        from tocopt.io.writing import save

        return save(self, path)

    def __repr__(self) -> str:
        return (
            f"Solution(status={self.status.value}, t_final={self.t_final:.6f}, "
            f"final_state_error={self.final_state_error.max:.2e}, iterations={self.iterations})"
        )
