"""The paper's Figures 1-3: what is drawn is the solution, checked against the data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import StepPatch
from PIL import Image

import tocopt.viz as viz
from _fixtures_user import mk2_result, temp_files  # noqa: F401 - fixture


def test_controls_are_steps_between_their_bounds(mk2_result):
    fig = viz.plot_controls(mk2_result)
    assert isinstance(fig, Figure)
    m = mk2_result.controls.shape[1]
    assert len(fig.axes) == m
    for i, ax in enumerate(fig.axes):
        steps = [p for p in ax.patches if isinstance(p, StepPatch)]
        assert len(steps) == 1
        data = steps[0].get_data()
        assert np.array_equal(data.values, mk2_result.controls[:, i])
        assert np.allclose(data.edges, mk2_result.dt * np.arange(mk2_result.problem.N + 1))
        dashed = sorted(float(l.get_ydata()[0]) for l in ax.get_lines() if l.get_linestyle() == "--")
        assert dashed == [mk2_result.problem.u_lower[i], mk2_result.problem.u_upper[i]]


def _curves(fig, m):
    """(dense lines, knot lines) of a state figure, one each per joint."""
    lines = [l for l in fig.axes[0].get_lines() if len(l.get_xdata()) > 1]
    dense = [l for l in lines if l.get_linestyle() != "None"]
    knots = [l for l in lines if l.get_linestyle() == "None"]
    assert len(dense) == m and len(knots) == m
    return dense, knots


def test_positions_follow_the_resimulated_motion(mk2_result):
    fig = viz.plot_positions(mk2_result)
    m = 5
    dense, knots = _curves(fig, m)
    for i in range(m):
        t, q = dense[i].get_xdata(), dense[i].get_ydata()
        assert len(t) == 20 * mk2_result.problem.N + 1  # 20 samples per interval
        # smooth curve and knots agree at the knots (DOP853 vs the solver's RK4)
        at_knots = np.interp(mk2_result.times, t, q)
        assert np.max(np.abs(at_knots - mk2_result.positions[:, i])) < 1e-5
        assert np.array_equal(knots[i].get_ydata(), mk2_result.positions[:, i])
        assert abs(q[0]) == 0.0 and abs(q[-1] - mk2_result.problem.xf[i]) < 1e-4


def test_velocities_in_degrees(mk2_result):
    fig = viz.plot_velocities(mk2_result, degrees=True)
    dense, knots = _curves(fig, 5)
    for i in range(5):
        assert np.allclose(knots[i].get_ydata(), np.degrees(mk2_result.velocities[:, i]))
        v = dense[i].get_ydata()
        assert abs(v[0]) == 0.0 and abs(v[-1]) < np.degrees(1e-4)
    assert "deg/s" in fig.axes[0].get_ylabel()


@pytest.mark.slow
def test_save_plots_writes_three_pngs(mk2_result, tmp_path):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    out = viz.save_plots(mk2_result, tmp_path / "plots")
    assert sorted(out) == ["controls", "positions", "velocities"]
    for name, path in out.items():
        assert path.name == f"{name}.png"
        with Image.open(path) as im:
            assert im.format == "PNG" and im.size[0] > 400 and im.size[1] > 300
            assert np.asarray(im.convert("L")).std() > 5  # not a blank canvas
    assert temp_files(tmp_path / "plots") == []
    assert plt.get_fignums() == before  # nothing registered with pyplot
