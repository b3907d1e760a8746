"""A replay's frame count is bounded before any frame is made: a slow --speed asked for
an array beyond numpy's size limit (1e-300), 90 GiB of frames (1e-9), or minutes of
recording (1e-5)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

import tocopt
from tocopt.viz.meshcat_replay import MAX_FRAMES, frame_configurations


@pytest.mark.parametrize("speed", [1e-300, 1e-9, 1e-5])
def test_slow_speeds_are_refused_before_any_frame(speed):
    # only t_final is read before the refusal: no frame, no dense re-simulation
    motion = SimpleNamespace(t_final=0.457)
    with pytest.raises(tocopt.InputError) as info:
        frame_configurations(motion, speed=speed)
    message = str(info.value)
    assert f"cap of {MAX_FRAMES}" in message and "give a speed of at least" in message


def test_the_slowest_speed_named_is_accepted(mk2_result):
    fps, hold = 30.0, 0.5
    with pytest.raises(tocopt.InputError) as info:
        frame_configurations(mk2_result, speed=1e-6, fps=fps, hold=hold)
    slowest = float(str(info.value).rsplit(" ", 1)[1])
    frames = frame_configurations(mk2_result, speed=slowest, fps=fps, hold=hold)
    # the count is the formula's: ceil(t_f / speed * fps) + 1 motion frames, then the hold
    expected = math.ceil(mk2_result.t_final / (slowest) * fps) + 1 + math.ceil(hold * fps)
    assert frames.shape == (expected, 5)
    assert expected <= MAX_FRAMES
