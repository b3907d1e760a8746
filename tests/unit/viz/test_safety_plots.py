"""The state plots' legend covers no curve: every drawn point of every curve lies outside
the legend's box on the rendered figure."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

import tocopt.viz



@pytest.mark.parametrize("plot", ["plot_positions", "plot_velocities"])
def test_legend_covers_no_curve(mk2_result, plot):
    fig = getattr(tocopt.viz, plot)(mk2_result)
    FigureCanvasAgg(fig).draw()
    renderer = fig.canvas.get_renderer()
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1
    box = legends[0].get_window_extent(renderer)
    ax = fig.axes[0]
    inside = 0
    for line in ax.get_lines():
        xy = np.column_stack(line.get_data())
        if len(xy) == 0:
            continue
        pts = ax.transData.transform(xy)
        inside += int(np.sum((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1)
                             & (pts[:, 1] >= box.y0) & (pts[:, 1] <= box.y1)))
    assert inside == 0
    # and the legend still names every joint
    texts = [t.get_text() for t in legends[0].get_texts()]
    assert sum(t.startswith("axis ") for t in texts) == 5
