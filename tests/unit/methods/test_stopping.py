"""The stopping rules (tocopt.solver.stopping) from a table of stage outcomes.

Each row is the state a penalty stage can end in and the decision the paper's method
calls for there: stop at the iteration limit (unreachable if dt is pinned at dt_max with
the goal missed), measure before deciding, converge only when the DOP853 final state is
within tolerance and no Gauss-Newton step predicts a decrease, refine the integrator when
only the fixed-step map meets the tolerance, grow Q otherwise, and at the largest Q stop
as unreachable (dt at dt_max) or stalled.
"""

import numpy as np
import pytest

from tocopt import Status
from tocopt.solver import stopping
from tocopt.solver.stopping import Action, Decision, StageState, decide
from tocopt.multistart.policy import far_from_goal

TOL = np.full(4, 1e-4)
INSIDE = np.array([5e-5, -5e-5, 1e-5, 0.0])      # within tolerance
OUTSIDE = np.array([3e-3, -1e-5, 0.0, 2e-4])      # above tolerance (max 3e-3)
RES = stopping.RESIMULATED_RESIDUAL
GAIN = stopping.GAUSS_NEWTON_GAIN


def state(**changes) -> StageState:
    base = dict(terminated=True, residual=INSIDE, tol=TOL, J=0.5, horizon=0.46,
                at_dt_max=False, weight=1e4, weight_limit=1e7, refinements=0,
                max_refinements=3, refine_gap=0.5, stationarity_tol=1e-6,
                method="switching", max_iterations=500, measurements={})
    base.update(changes)
    return StageState(**base)


# (id, state changes, expected action, expected status, text the message must hold)
CASES = [
    ("limit", dict(terminated=False, residual=OUTSIDE),
     Action.STOP, Status.MAX_ITERATIONS, "iteration limit (500) reached"),
    ("limit-inside-at-dt-max", dict(terminated=False, at_dt_max=True),
     Action.STOP, Status.MAX_ITERATIONS, "iteration limit (500) reached"),
    ("limit-at-dt-max", dict(terminated=False, at_dt_max=True, residual=OUTSIDE, horizon=0.08),
     Action.STOP, Status.UNREACHABLE, "out of reach within N * dt_max = 0.08 s"),
    ("needs-dop853", dict(),
     Action.MEASURE, None, ""),
    ("reached-needs-gain", dict(measurements={RES: INSIDE}),
     Action.MEASURE, None, ""),
    ("converged", dict(measurements={RES: INSIDE, GAIN: 1e-7}),
     Action.STOP, Status.CONVERGED, "final state within tolerance"),
    ("converged-gain-scaled-by-J", dict(J=100.0, measurements={RES: INSIDE, GAIN: 9e-5}),
     Action.STOP, Status.CONVERGED, "final state within tolerance"),
    ("not-optimal", dict(measurements={RES: INSIDE, GAIN: 2e-6}),
     Action.STOP, Status.STALLED, "predicts J lower by 2e-06"),
    ("not-optimal-scaled", dict(J=100.0, measurements={RES: INSIDE, GAIN: 2e-4}),
     Action.STOP, Status.STALLED, "not an optimum"),
    ("gain-unknown", dict(measurements={RES: INSIDE, GAIN: np.inf}),
     Action.STOP, Status.STALLED, "could not be checked"),
    ("integration-gap", dict(measurements={RES: OUTSIDE}),
     Action.REFINE, None, ""),
    ("integration-gap-refinements-used", dict(refinements=3, measurements={RES: OUTSIDE}),
     Action.GROW, None, ""),
    ("small-gap", dict(residual=np.array([9e-5, 0, 0, 0]),
                       measurements={RES: np.array([1.2e-4, 0, 0, 0])}),
     Action.GROW, None, ""),
    ("above-tol", dict(residual=OUTSIDE, measurements={RES: OUTSIDE}),
     Action.GROW, None, ""),
    ("largest-weight-needs-gain", dict(residual=OUTSIDE, weight=1e7, measurements={RES: OUTSIDE}),
     Action.MEASURE, None, ""),
    ("largest-weight-stalled", dict(residual=OUTSIDE, weight=1e7,
                                    measurements={RES: OUTSIDE, GAIN: 0.0}),
     Action.STOP, Status.STALLED, "residual 0.003 above tolerance at the largest penalty weight 1e+07"),
    ("largest-weight-unreachable", dict(residual=OUTSIDE, weight=1e7, at_dt_max=True, horizon=0.08,
                                        measurements={RES: OUTSIDE, GAIN: 0.0}),
     Action.STOP, Status.UNREACHABLE, "goal not reached within N * dt_max = 0.08 s"),
    ("largest-weight-not-optimal", dict(residual=OUTSIDE, weight=1e7, at_dt_max=True,
                                        measurements={RES: OUTSIDE, GAIN: 1.0}),
     Action.STOP, Status.STALLED, "not an optimum"),
    ("largest-weight-reports-larger-residual",
     dict(residual=np.array([2e-4, 0, 0, 0]), weight=1e7,
          measurements={RES: np.array([-7e-3, 0, 0, 0]), GAIN: 0.0}),
     Action.STOP, Status.STALLED, "residual 0.007"),
    ("goal-reached-at-largest-weight", dict(weight=1e7, measurements={RES: INSIDE, GAIN: 0.0}),
     Action.STOP, Status.CONVERGED, "final state within tolerance"),
]


@pytest.mark.parametrize("changes, action, status, text",
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_decision_table(changes, action, status, text):
    decision = decide(state(**changes))
    assert decision.action is action
    assert decision.status is status
    assert text in decision.message


def test_measurements_asked_for_in_order():
    # the DOP853 check first (every decision after a terminated stage needs it), the
    # optimality QP only where a stop depends on it
    s = state(residual=OUTSIDE, weight=1e7)
    assert decide(s).needs == RES
    s = s.with_measurement(RES, OUTSIDE)
    assert decide(s).needs == GAIN
    s = s.with_measurement(GAIN, 0.0)
    assert decide(s).action is Action.STOP
    assert set(s.measurements) == {RES, GAIN}


def test_the_iteration_limit_needs_no_measurement():
    assert decide(state(terminated=False)).needs is None


def test_a_rule_plugs_in_before_the_others():
    def violated(s):
        if s.measurements.get("violation", 0.0) > 0:
            return Decision.stop(Status.UNREACHABLE, "limit of joint 'j2' cannot be met")
        return None

    rules = (violated,) + stopping.RULES
    s = state(measurements={"violation": 0.1})
    d = decide(s, rules)
    assert d.status is Status.UNREACHABLE and "'j2'" in d.message
    # without a violation the default rules answer as before
    assert decide(state(), rules).needs == RES


def test_no_rule_answering_is_an_error():
    with pytest.raises(ValueError):
        decide(state(), ())


def test_a_start_is_abandoned_only_far_from_the_goal_at_its_iteration():
    reach = np.full(4, 1e-2)
    far = np.array([2e-2, 0.0, 0.0, 0.0])
    near = np.array([9e-3, -9e-3, 0.0, 1e-3])
    assert far_from_goal(100, 0, far, reach, 100)
    assert not far_from_goal(100, 0, near, reach, 100)
    assert not far_from_goal(99, 0, far, reach, 100)  # judged once, at `after`
    assert not far_from_goal(101, 0, far, reach, 100)
    assert not far_from_goal(100, 1, far, reach, 100)  # the first stage only
    assert not far_from_goal(100, 0, far, reach, 0)  # 0: never
    d = stopping.abandoned(100, far, reach)
    assert d.action is Action.STOP and d.status is Status.STALLED
    assert "abandoned after 100 iterations" in d.message and "0.02" in d.message


def test_which_abandoned_start_is_resumed():
    from tocopt.multistart.policy import resume_choice

    # (abandoned, converged, t_final [s], J)
    assert resume_choice([(False, True, 0.40, 0.4)], 0.01) is None          # none abandoned
    # none converged: the abandoned one with the smallest J, whatever its t_f
    runs = [(True, False, 0.30, 5.0), (True, False, 0.50, 2.0)]
    assert resume_choice(runs, 0.01) == 1
    assert resume_choice(runs, 0.0) == 1
    # one of them resumed without converging: the other, farther, is not
    assert resume_choice([(True, False, 0.30, 5.0), (False, False, 0.50, 1.0)], 0.01,
                         resumed=True) is None
    # one converged: only an abandoned iterate more than 1 % under its t_f
    assert resume_choice([(True, False, 0.397, 1.0), (False, True, 0.40, 0.4)], 0.01) is None
    assert resume_choice([(True, False, 0.39, 1.0), (False, True, 0.40, 0.4)], 0.01) == 0
    assert resume_choice([(True, False, 0.39, 1.0), (False, True, 0.40, 0.4)], 0.0) is None
    # measured against the best converged t_f; the smallest J among those under it
    runs = [(True, False, 0.30, 9.0), (False, True, 0.40, 0.4), (True, False, 0.33, 3.0),
            (False, True, 0.34, 0.3)]
    assert resume_choice(runs, 0.01) == 2
    # a resumed start is no longer abandoned: nothing is left once both are taken
    assert resume_choice([(False, True, 0.30, 0.3), (False, True, 0.40, 0.4)], 0.01) is None
