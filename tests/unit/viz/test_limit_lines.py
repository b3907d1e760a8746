"""The joint limits on the state plots: drawn once where joints share them, in the
joint's colour where a joint has its own, and named, not drawn, when off the plot's
scale. Checked on the figure objects against the robot's limits; the MK2 solution is
replotted against robots whose speed limits are set from its own peak speed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.patches import Polygon, Rectangle

import tocopt
import tocopt.viz as viz
from fixtures import MK2_URDF, mk2_result  # noqa: F401 - fixture
from tocopt.viz.limit_lines import group_limits
from tocopt.viz.plots import dense_motion

UR5_SPEEDS = [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]  # example-robot-data's UR5 [rad/s]


def test_the_ur5_speed_limits_are_one_group_on_its_plot():
    pairs = [(-v, v) for v in UR5_SPEEDS]
    (group,) = group_limits(pairs, (-3.2, 3.2))
    assert group.joints == tuple(range(6)) and group.on_scale
    assert group.lower == (-3.2, -3.15) and group.upper == (3.15, 3.2)


def test_limits_apart_on_a_small_plot_are_two_groups_off_scale():
    # a plot of +-0.5 rad/s: 0.05 rad/s apart is 5 % of it, more than the 2 % of one drawing
    groups = group_limits([(-v, v) for v in UR5_SPEEDS], (-0.5, 0.5))
    assert [g.joints for g in groups] == [(0, 1, 2), (3, 4, 5)]
    assert not any(g.on_scale for g in groups)


def test_joints_without_limits_are_left_out():
    groups = group_limits([(-np.inf, np.inf), (-1.0, 1.0)], (-1.0, 1.0))
    assert [g.joints for g in groups] == [(1,)]


def _legend(fig) -> list[str]:
    return [t.get_text() for t in fig.legends[0].get_texts()]


def _limit_artists(ax):
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    bands = [p for p in ax.patches if isinstance(p, (Polygon, Rectangle))]
    return lines, bands


def _heights(collection) -> list[float]:
    """The y of each horizontal segment of an hlines collection."""
    return sorted(float(seg[0][1]) for seg in collection.get_segments())


def test_mk2_speed_limits_off_scale_are_named_not_drawn(mk2_result):
    fig = viz.plot_velocities(mk2_result)
    ax = fig.axes[0]
    lines, bands = _limit_artists(ax)
    assert lines == [] and bands == []
    limits = [t for t in _legend(fig) if "limit" in t]
    assert limits == ["speed limits \u00b1100 rad/s off scale"]
    peak = np.abs(mk2_result.velocities).max()
    assert ax.get_ylim()[1] < 2 * peak  # the view stays the motion's


def test_mk2_ranges_shared_by_every_joint_are_one_pair(mk2_result):
    fig = viz.plot_positions(mk2_result)
    lines, bands = _limit_artists(fig.axes[0])
    assert len(lines) == 1 and bands == []
    robot = mk2_result.problem.robot
    assert np.allclose(robot.position_lower, -np.pi) and np.allclose(robot.position_upper, np.pi)
    assert np.allclose(_heights(lines[0]), [-np.pi, np.pi])
    assert [t for t in _legend(fig) if "range" in t] == ["ranges \u00b13.14 rad"]


def _y_span(band) -> tuple[float, float]:
    """The data y from and to of an axhspan (a Rectangle, or a Polygon in older matplotlib)."""
    if isinstance(band, Rectangle):
        y0, y1 = band.get_y(), band.get_y() + band.get_height()
    else:
        ys = np.asarray(band.get_xy())[:, 1]
        y0, y1 = ys.min(), ys.max()
    return (min(y0, y1), max(y0, y1))


def _with_speed_limits(solution, speeds):
    robot = tocopt.Robot.from_urdf(MK2_URDF, velocity_limits=speeds)
    problem = solution.problem.replace(robot=robot, state_limits=False)
    return dataclasses.replace(solution, problem=problem)


def test_nearly_equal_limits_are_one_band_labelled_once(mk2_result):
    # like the UR5: three joints at one limit, two 1 % above it, all on the plot
    peak = float(np.abs(dense_motion(mk2_result).v).max())
    speeds = [peak] * 3 + [1.01 * peak] * 2
    fig = viz.plot_velocities(_with_speed_limits(mk2_result, speeds))
    lines, bands = _limit_artists(fig.axes[0])
    assert lines == [] and len(bands) == 2
    spans = sorted(_y_span(b) for b in bands)
    assert np.allclose(spans, [(-1.01 * peak, -peak), (peak, 1.01 * peak)])
    entries = [t for t in _legend(fig) if "limit" in t]
    assert entries == [f"speed limits \u00b1{peak:.3g} to {1.01 * peak:.3g} rad/s (not enforced)"]


def test_own_limits_in_the_joints_colour_and_one_off_scale(mk2_result):
    peaks = np.abs(dense_motion(mk2_result).v).max(axis=0)
    speeds = list(1.1 * peaks)
    speeds[3] = 100.0  # joint 4's limit far off the plot
    # the others differ by more than 2 % of the plot from each other
    assert min(np.diff(sorted(speeds[:3] + speeds[4:]))) > 0.02 * 2 * peaks.max()
    fig = viz.plot_velocities(_with_speed_limits(mk2_result, speeds))
    lines, bands = _limit_artists(fig.axes[0])
    assert bands == [] and len(lines) == 4
    for line, joint in zip(lines, (0, 1, 2, 4)):
        assert np.allclose(_heights(line), [-speeds[joint], speeds[joint]])
        assert np.allclose(line.get_colors()[0][:3], _rgb(f"C{joint}"))
    entries = [t for t in _legend(fig) if "limit" in t]
    assert entries == ["speed limit \u00b1100 rad/s off scale (axis 4) (not enforced)",
                       "speed limit (dashed, axis colour) (not enforced)"]


def _rgb(name):
    from matplotlib.colors import to_rgb

    return to_rgb(name)


@pytest.mark.parametrize("plot", ["plot_positions", "plot_velocities"])
def test_degrees_carry_the_unit(mk2_result, plot):
    fig = getattr(viz, plot)(mk2_result, degrees=True)
    entries = [t for t in _legend(fig) if "limit" in t or "range" in t]
    assert entries == (["ranges \u00b1180 deg"] if plot == "plot_positions"
                       else ["speed limits \u00b15.73e+03 deg/s off scale"])
