"""The summary's "limits within/VIOLATED" line says how far the worst row is from its
limit, in its unit and on which side, for motions whose peak speed and closest approach
to a range end are set by hand (so the margins are known exactly)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from tocopt.problem.constraints.report import limits_report

ROBOT = SimpleNamespace(nq=1, joint_names=["elbow"], position_lower=np.array([-2.0]),
                        position_upper=np.array([1.5]), velocity_limit=np.array([100.0]))


def _worst_line(q_peak: float, v_peak: float) -> str:
    """The worst-row line of a one-joint motion that reaches q_peak [rad] and v_peak [rad/s]."""
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros(11)
    v = np.zeros(11)
    q[4], v[6] = q_peak, v_peak
    report = limits_report(ROBOT, t, np.column_stack([q, v]))
    return report.lines()[-1]


@pytest.mark.parametrize("q_peak, v_peak, expected", [
    # the speed binds: 100 - 13.2 = 86.8 rad/s to spare
    (0.5, 13.2, "limits within: worst joint 'elbow' speed at t = 0.6000 s "
                "(86.8 rad/s under the limit of 100 rad/s)"),
    # 0.05 rad over 100 rad/s: within the tolerance of 1e-3 of the limit, 0.1 rad/s
    (0.5, 100.05, "limits within: worst joint 'elbow' speed at t = 0.6000 s "
                  "(0.05 rad/s over the limit of 100 rad/s, within the tolerance of 0.1 rad/s)"),
    (0.5, 101.0, "limits VIOLATED: worst joint 'elbow' speed at t = 0.6000 s "
                 "(1 rad/s over the limit of 100 rad/s)"),
    # the upper range end (1.5 rad) binds: 0.05 rad from it, 500 of its tolerances
    # (1e-4 rad), against 990 of the speed's (1e-3 of the limit)
    (1.45, 1.0, "limits within: worst joint 'elbow' upper range end at t = 0.4000 s "
                "(0.05 rad inside the range)"),
    (1.5 + 1.42e-5, 10.0, "limits within: worst joint 'elbow' upper range end at t = 0.4000 s "
                          "(1.42e-05 rad outside the range, within the tolerance of 0.0001 rad)"),
    (1.51, 10.0, "limits VIOLATED: worst joint 'elbow' upper range end at t = 0.4000 s "
                 "(0.01 rad outside the range)"),
])
def test_the_worst_row_in_words(q_peak, v_peak, expected):
    assert _worst_line(q_peak, v_peak) == "  " + expected
