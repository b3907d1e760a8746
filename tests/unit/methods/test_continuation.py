"""The penalty continuation (tocopt.solver.steps.continuation) against hand-computed growth."""

import numpy as np
import pytest

from tocopt.solver.steps.continuation import PenaltyContinuation, grown_weights
from tocopt.solver.settings import PenaltySettings


def test_growth_per_state():
    pen = PenaltySettings(q_initial=1e4, q_max=1e7, target=0.3, growth_min=3.0, growth_max=1000.0)
    tol = np.array([1e-4, 1e-4, 1e-4, 1e-4, 1e-4])
    aim = 0.3e-4
    r = np.array([
        0.5 * aim,    # within target * tol: unchanged
        1.5 * aim,    # growth 1.5, raised to growth_min 3
        30 * aim,     # growth 30
        1e6 * aim,    # growth capped at 1000
        1e6 * aim,    # capped at 1000, then at q_max
    ])
    w = np.array([1e4, 1e4, 1e4, 1e3, 1e5])
    expected = np.array([1e4, 3e4, 3e5, 1e6, 1e7])
    np.testing.assert_allclose(grown_weights(w, r, tol, pen), expected, rtol=1e-12)


def test_continuation_keeps_its_weights():
    cont = PenaltyContinuation(PenaltySettings(q_initial=[1.0, 2.0], q_max=10.0), 2)
    np.testing.assert_array_equal(cont.weights, [1.0, 2.0])
    tol = np.array([1.0, 1.0])
    new = cont.grow(np.array([100.0, 0.1]), tol)  # 100 / 0.3 -> clipped to 1000 -> q_max
    np.testing.assert_array_equal(new, [10.0, 2.0])
    assert cont.weights is new and cont.largest == 10.0


def test_scalar_initial_weight_fills_every_state():
    cont = PenaltyContinuation(PenaltySettings(q_initial=5.0), 3)
    np.testing.assert_array_equal(cont.weights, [5.0, 5.0, 5.0])
    assert cont.largest == pytest.approx(5.0)
