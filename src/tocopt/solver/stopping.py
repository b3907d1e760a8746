"""What the solver does after a penalty stage: continue, refine, or stop with a status.

A stage runs the switching rule at fixed penalty weights Q. When it ends, :func:`decide`
looks at a :class:`StageState` (a value: residuals, tolerances, weights against their
limit, dt against dt_max, refinements used, and named measurements) and answers with a
:class:`Decision`:

- ``GROW``: grow Q (:mod:`tocopt.solver.steps.continuation`) and run the next stage;
- ``REFINE``: halve the RK4 substep and run the next stage;
- ``STOP``: end the solve with a :class:`~tocopt.solver.solution.Status` and its message;
- ``MEASURE``: a rule needs a measurement the state does not hold yet (the DOP853
  re-simulation, the optimality QP): the solver makes it, adds it to
  ``state.measurements`` and asks again. Costly checks are thus made only when a rule
  needs them.

The decision is the first answer of an ordered list of rules, each a pure function
``StageState -> Decision | None`` (:data:`RULES`); a new stopping rule (a constraint
check, a multi-start) is one more function in that list, reading its own entries of
``state.measurements``. Every status message of a solve is built here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from tocopt.solver.solution import Status

__all__ = [
    "Action",
    "Decision",
    "StageState",
    "Rule",
    "RULES",
    "decide",
    "RESIMULATED_RESIDUAL",
    "GAUSS_NEWTON_GAIN",
    "PATH_LIMITS",
    "abandoned",
    "interrupted",
    "not_verified",
    "stage_stalled",
    "STALL_RTOL",
    "STATIONARITY_EPS",
    "DT_MAX_RTOL",
    "REFINE_GAP",
]

#: A stage whose goal is met ends once J fell by at most this share of ``max(1, |J|)`` over
#: the last ``SwitchingSettings.stall_window`` iterations (:func:`stage_stalled`).
STALL_RTOL = 1e-5
#: The optimality QP (``SwitchingSettings.stationarity_tol``) uses an eps of at least this:
#: any eps > 0 gives a descent step wherever one exists, and a large one keeps the QP well
#: conditioned at the largest weights (the paper's eps).
STATIONARITY_EPS = 1e-3
#: dt counts as at its upper bound within this relative distance (the clip into the
#: bounds leaves it within rounding of dt_max).
DT_MAX_RTOL = 1e-9
#: Halve the substep when the fixed-step final state meets the tolerance but differs from
#: the DOP853 one by more than this share of it (:func:`integration_gap`).
REFINE_GAP = 0.5

#: measurement: ``x_N - x_f`` of the DOP853 re-simulation, shape (n,)
RESIMULATED_RESIDUAL = "resimulated_residual"
#: measurement: the decrease of J one more Gauss-Newton step predicts (inf: the QP was
#: not solved, so nothing is certified)
GAUSS_NEWTON_GAIN = "gauss_newton_gain"
#: measurement: the path constraints (joint ranges, speeds; :mod:`tocopt.problem.constraints`)
#: over the DOP853 re-simulation sampled at 20 points per interval: a dict with ``ok``
#: (every row within its tolerance), ``where`` (the worst row, by how much, when) and
#: ``tightenable`` (a margin can still be raised)
PATH_LIMITS = "path_limits"


class Action(Enum):
    """What the solver does next."""

    GROW = "grow"
    """Grow the penalty weights and run the next stage from the current iterate."""
    REFINE = "refine"
    """Halve the RK4 substep and run the next stage from the current iterate."""
    STOP = "stop"
    """End the solve with ``Decision.status``."""
    MEASURE = "measure"
    """Measure ``Decision.needs`` at the current iterate and decide again."""
    TIGHTEN = "tighten"
    """Hold the path constraints that the re-simulation found violated between their
    samples further inside their limits (a margin), and run the next stage."""


@dataclass(frozen=True)
class Decision:
    """The answer of :func:`decide`: an action, and for ``STOP`` a status and message,
    for ``MEASURE`` the name of the measurement needed."""

    action: Action
    status: Status | None = None
    message: str = ""
    needs: str | None = None

    @classmethod
    def stop(cls, status: Status, message: str) -> "Decision":
        return cls(Action.STOP, status, message)

    @classmethod
    def measure(cls, name: str) -> "Decision":
        return cls(Action.MEASURE, needs=name)


@dataclass(frozen=True)
class StageState:
    """Everything the stopping rules look at when a stage ends.

    Attributes
    ----------
    terminated : bool
        The switching rule terminated (False: the iteration limit struck first).
    residual : ndarray, shape (n,)
        ``x_N - x_f`` of the fixed-step integration at the current iterate.
    tol : ndarray, shape (n,)
        Tolerance on each final state [rad, rad/s].
    J : float
        Objective at the current iterate.
    horizon : float
        ``N dt`` [s].
    at_dt_max : bool
        dt is at its upper bound (within :data:`DT_MAX_RTOL`).
    weight : float
        Largest penalty weight in force.
    weight_limit : float
        ``PenaltySettings.q_max``.
    refinements : int
        RK4 substep halvings made so far in this solve.
    max_refinements : int
        How many are allowed (``StoppingSettings.max_refinements``).
    refine_gap : float
        Refine when the fixed-step and DOP853 final states differ by more than this share
        of the tolerance (default :data:`REFINE_GAP`).
    stationarity_tol : float
        ``SwitchingSettings.stationarity_tol``.
    method : str
        ``SolverSettings.method`` (for the messages).
    max_iterations : int
        ``SolverSettings.max_iterations`` (for the messages).
    path_constraints : bool
        The problem has path constraints (joint ranges, speed limits) to check.
    binding : str
        The path-constraint rows with the largest multipliers in the last Gauss-Newton
        QP, for the messages ("" if none).
    measurements : mapping str -> value
        The measurements made so far at this iterate (:data:`RESIMULATED_RESIDUAL`,
        :data:`GAUSS_NEWTON_GAIN`, and whatever added rules ask for).
    """

    terminated: bool
    residual: np.ndarray
    tol: np.ndarray
    J: float
    horizon: float
    at_dt_max: bool
    weight: float
    weight_limit: float
    refinements: int = 0
    max_refinements: int = 3
    refine_gap: float = REFINE_GAP
    stationarity_tol: float = 1e-5
    method: str = "switching"
    max_iterations: int = 500
    path_constraints: bool = False
    binding: str = ""
    measurements: Mapping[str, Any] = field(default_factory=dict)
    stalled: bool = False
    """The stage was ended by :func:`stage_stalled` (goal met, J no longer falling)
    rather than by the switching rule."""

    def with_measurement(self, name: str, value: Any) -> "StageState":
        """A copy with one more measurement."""
        return replace(self, measurements={**self.measurements, name: value})


Rule = Callable[[StageState], "Decision | None"]


# ------------------------------------------------------------------ the rules
def iteration_limit(state: StageState) -> Decision | None:
    """The iteration limit struck inside the stage: stop (unreachable if dt is pinned at
    dt_max with the goal not reached, since then more iterations cannot help)."""
    if state.terminated:
        return None
    message = f"iteration limit ({state.max_iterations}) reached"
    r = np.abs(state.residual)
    if state.at_dt_max and np.any(r > state.tol):
        return Decision.stop(
            Status.UNREACHABLE,
            message + (f" with dt at its upper bound and the goal not reached "
                       f"(residual {r.max():.3g}): it is likely out of reach "
                       f"within N * dt_max = {state.horizon:.4g} s" + _binding(state)),
        )
    return Decision.stop(Status.MAX_ITERATIONS, message)


def goal_reached(state: StageState) -> Decision | None:
    """The re-simulated final state is within tolerance: converged if optimal.

    The re-simulated state decides; the fixed-step one can only differ from it by the
    integration error."""
    r_ref = state.measurements.get(RESIMULATED_RESIDUAL)
    if r_ref is None:
        return Decision.measure(RESIMULATED_RESIDUAL)
    if not np.all(np.abs(r_ref) <= state.tol):
        return None
    how = ("J stopped improving (optimality checked)" if state.stalled
           else "switching rule terminated")
    return _optimality(state) or Decision.stop(
        Status.CONVERGED, f"{how}; final state within tolerance"
    )


def integration_gap(state: StageState) -> Decision | None:
    """The fixed-step map meets the tolerance but is off the DOP853 one by a share of it
    (fast friction transients of large amplitude): no weight can fix that, a finer
    substep can."""
    r_ref = state.measurements.get(RESIMULATED_RESIDUAL)
    if r_ref is None:
        return Decision.measure(RESIMULATED_RESIDUAL)
    gap = np.abs(state.residual - r_ref)
    if (np.all(np.abs(state.residual) <= state.tol)
            and np.any(gap > state.refine_gap * state.tol)
            and state.refinements < state.max_refinements):
        return Decision(Action.REFINE)
    return None


def largest_weight(state: StageState) -> Decision | None:
    """The weights are at their limit with the goal not reached: stop, as unreachable if
    dt is pinned at dt_max, else as stalled (unless the optimality check already says the
    point is no optimum, which is the more useful message)."""
    if state.weight < state.weight_limit:
        return None
    r_ref = state.measurements.get(RESIMULATED_RESIDUAL)
    if r_ref is None:
        return Decision.measure(RESIMULATED_RESIDUAL)
    not_optimal = _optimality(state)
    if not_optimal is not None:
        return not_optimal
    r = np.maximum(np.abs(state.residual), np.abs(r_ref))
    if state.at_dt_max:
        return Decision.stop(
            Status.UNREACHABLE,
            f"goal not reached within N * dt_max = {state.horizon:.4g} s: "
            f"residual {r.max():.3g} with dt at its upper bound" + _binding(state),
        )
    return Decision.stop(
        Status.STALLED,
        f"final-state residual {r.max():.3g} above tolerance at the "
        f"largest penalty weight {state.weight_limit:g}",
    )


def within_limits(state: StageState) -> Decision | None:
    """Where the goal is reached at an optimum, the path constraints must hold over the
    re-simulated motion too: tighten the rows that overshoot between their samples, or
    stop as stalled if no margin can be raised any more. (None: no path constraints, not
    at a converged point, or within the limits; then :func:`goal_reached` answers.)"""
    if not state.path_constraints:
        return None
    verdict = goal_reached(state)
    if verdict is None or verdict.status is not Status.CONVERGED:
        return verdict if verdict is not None and verdict.action is Action.MEASURE else None
    check = state.measurements.get(PATH_LIMITS)
    if check is None:
        return Decision.measure(PATH_LIMITS)
    if check["ok"]:
        return None
    if check["tightenable"]:
        return Decision(Action.TIGHTEN, message=check["where"])
    return Decision.stop(Status.STALLED,
                         f"the re-simulated motion leaves a limit: {check['where']}")


def unreachable_uncertified(state: StageState) -> Decision | None:
    """At the largest weight with dt pinned at dt_max and the goal missed, an optimality
    QP that could not be certified (degenerate: a speed limit held at every substep of a
    cruise) leaves the verdict as clear as it was: unreachable."""
    if not state.path_constraints or state.weight < state.weight_limit or not state.at_dt_max:
        return None
    gain = state.measurements.get(GAUSS_NEWTON_GAIN)
    r_ref = state.measurements.get(RESIMULATED_RESIDUAL)
    if gain is None or r_ref is None or np.isfinite(gain):
        return None
    r = np.maximum(np.abs(state.residual), np.abs(r_ref))
    if np.all(r <= state.tol):
        return None
    return Decision.stop(
        Status.UNREACHABLE,
        f"goal not reached within N * dt_max = {state.horizon:.4g} s: residual "
        f"{r.max():.3g} with dt at its upper bound" + _binding(state),
    )


def _binding(state: StageState) -> str:
    return f"; binding: {state.binding}" if state.binding else ""


def grow_weights(state: StageState) -> Decision:
    """Otherwise: the residual is above tolerance and Q can still grow."""
    return Decision(Action.GROW)


def _optimality(state: StageState) -> Decision | None:
    """None if no Gauss-Newton step still predicts a real decrease of J; else the
    decision (stop as stalled, or measure the gain first)."""
    gain = state.measurements.get(GAUSS_NEWTON_GAIN)
    if gain is None:
        return Decision.measure(GAUSS_NEWTON_GAIN)
    if not np.isfinite(gain):
        return Decision.stop(Status.STALLED, (
            f"the {state.method} rule stopped on small steps, but optimality "
            "could not be checked (the Gauss-Newton QP did not converge)"
        ))
    if gain > state.stationarity_tol * max(1.0, abs(state.J)):
        return Decision.stop(Status.STALLED, (
            f"the {state.method} rule stopped on small steps, but a Gauss-Newton "
            f"step still predicts J lower by {gain:.3g}: not an optimum"
        ))
    return None


#: The stopping rules in the order they are asked; the last always answers.
RULES: tuple[Rule, ...] = (iteration_limit, within_limits, goal_reached, integration_gap,
                           unreachable_uncertified, largest_weight, grow_weights)


def decide(state: StageState, rules: Sequence[Rule] = RULES) -> Decision:
    """The first answer of ``rules`` for ``state`` (see the module docstring)."""
    for rule in rules:
        decision = rule(state)
        if decision is not None:
            return decision
    raise ValueError("no stopping rule answered (the last rule must always answer)")


# ------------------------------------------------------------------ inside a stage
def stage_stalled(J_history: Sequence[float], residual: np.ndarray, tol: np.ndarray,
                  window: int, rtol: float) -> bool:
    """End the stage early: the goal is met and J stopped improving.

    True when the fixed-step final state is within tolerance and J fell by at most
    ``rtol * max(1, |J|)`` over the last ``window`` iterations (``J_history``: J after
    each iteration of the stage, oldest first). Near a bang-bang optimum at large Q the
    Gauss-Newton steps can stay above the step tolerance while J creeps by 1e-7 an
    iteration, to the iteration limit. The solver ends the stage only if the optimality
    QP also finds no real decrease there (else it judges again after another window), and
    the rules above then decide on the point (the DOP853 check, the optimality QP).
    ``window = 0`` switches the rule off.
    """
    if window <= 0 or len(J_history) <= window:
        return False
    if not np.all(np.abs(residual) <= tol):
        return False
    J = float(J_history[-1])
    return float(J_history[-1 - window]) - J <= rtol * max(1.0, abs(J))


def newton_landed(method: str, alpha: float, residual: np.ndarray, tol: np.ndarray) -> bool:
    """End the stage early after a full Newton step that met the goal.

    True when the last iteration was the Newton step on the Lagrangian
    (:mod:`tocopt.solver.steps.newton`, ``method == "NT"``) taken whole (``alpha == 1``) and the
    fixed-step final state is within tolerance: the SQP step of the constrained problem
    landed on its linearised optimum. As for :func:`stage_stalled`, the solver ends the
    stage only if the optimality QP then finds no real decrease, and the rules above
    decide on the point.
    """
    return method == "NT" and alpha >= 1.0 and bool(np.all(np.abs(residual) <= tol))


# ------------------------------------------------------------------ other endings
def abandoned(iteration: int, residual: np.ndarray, reach: np.ndarray) -> Decision:
    """A start given up by :func:`tocopt.multistart.policy.far_from_goal`: its iterate is
    returned as stalled."""
    i = int(np.argmax(np.abs(residual) / reach))
    return Decision.stop(
        Status.STALLED,
        f"abandoned after {iteration} iterations: state {i} of the final state is still "
        f"{abs(float(residual[i])):.3g} from the goal (more than {float(reach[i]):.3g}, "
        f"100 times its tolerance)",
    )


def interrupted() -> Decision:
    """Ctrl-C: the best iterate so far is returned."""
    return Decision.stop(Status.INTERRUPTED, "interrupted by the user; best iterate so far")


def not_verified() -> Decision:
    """A converged claim that the re-simulated final state contradicts."""
    return Decision.stop(Status.STALLED, "re-simulated final state above tolerance")
