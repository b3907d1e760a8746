"""Looking at a solution: the paper's Figures 1-3 and a 3D replay in meshcat.

Plots (matplotlib; each returns a :class:`matplotlib.figure.Figure` not registered with
pyplot, so nothing opens a window and nothing leaks; save it with ``fig.savefig`` or end a
Jupyter cell with it)::

    tocopt.viz.plot_controls(solution)     Figure 1: torques (steps) against their bounds
    tocopt.viz.plot_positions(solution)    Figure 2: joint angles against time
    tocopt.viz.plot_velocities(solution)   Figure 3: joint velocities against time
    tocopt.viz.save_plots(solution, dir)   controls.png, positions.png, velocities.png

Replay (meshcat; also as ``solution.to_html(path)`` and ``solution.play()``)::

    tocopt.viz.to_html(solution, path)     a standalone HTML page with the animation
    tocopt.viz.play(solution)              a live viewer on 127.0.0.1 (returns a Replay)
"""

from .meshcat_replay import Replay, play, to_html
from .plots import plot_controls, plot_positions, plot_velocities, save_plots

__all__ = [
    "plot_controls",
    "plot_positions",
    "plot_velocities",
    "save_plots",
    "to_html",
    "play",
    "Replay",
]
