"""The sample clock of Solution.sample: ticks merged with the control switches."""

import numpy as np
import pytest

import tocopt
from tocopt.execution.sampling import check_rate, sample_times


def test_a_tick_on_a_switch_is_the_switch_once():
    # 4 Hz over two intervals of 0.5 s: ticks 0, .25, .5, .75, 1; switches 0, .5, 1
    t, knots = sample_times(2, 0.5, 4.0)
    np.testing.assert_array_equal(t, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(knots, [0, 2, 4])


def test_switches_between_ticks_are_added():
    # dt = 0.3 s at 10 Hz: switches 0.3, 0.6, 0.9 fall on ticks only up to rounding
    t, knots = sample_times(3, 0.3, 10.0)
    np.testing.assert_array_equal(t[knots], 0.3 * np.arange(4))
    assert t.shape == (10,)  # ticks 0..0.9 (10), each switch merged with its tick
    assert np.all(np.diff(t) > 0)
    t, knots = sample_times(3, 0.0333, 100.0)
    ticks = np.arange(10) / 100.0  # t_f = 0.0999 s: ticks 0 .. 0.09
    assert np.all(np.diff(t) > 0)
    assert set(np.round(ticks, 12)) <= set(np.round(t, 12))
    np.testing.assert_array_equal(t[knots], 0.0333 * np.arange(4))
    assert t.shape == (10 + 3,)  # 3 switches besides 0, none on a tick


@pytest.mark.parametrize("rate", [0, -1.0, 1e6 + 1, float("nan"), float("inf"), "1000", True, None])
def test_bad_rates_are_refused(rate):
    with pytest.raises(tocopt.InputError, match="sample rate"):
        check_rate(rate)


def test_rate_up_to_one_megahertz_is_accepted():
    assert check_rate(1e6) == 1e6
    assert check_rate(500) == 500.0
