"""Looking at a solution: the paper's Figures 1-3 and a 3D replay in meshcat.

Plots (matplotlib; each returns a :class:`matplotlib.figure.Figure` not registered with
pyplot, so nothing opens a window and nothing leaks; save it with ``fig.savefig`` or end a
Jupyter cell with it)::

    tocopt.viz.plot_controls(solution)     Figure 1: torques (steps) against their bounds
    tocopt.viz.plot_positions(solution)    Figure 2: joint angles against time
    tocopt.viz.plot_velocities(solution)   Figure 3: joint velocities against time
    tocopt.viz.save_plots(solution, dir)   controls.png, positions.png, velocities.png

Replay (meshcat)::

    tocopt.viz.to_html(solution, path)     a standalone HTML page with the animation
    tocopt.viz.play(solution)              a live viewer on 127.0.0.1 (returns a Replay)

A results folder (:mod:`tocopt.viz.outputs`)::

    tocopt.viz.write_outputs(solution, dir)   result.json, result.csv, the plots, replay.html

The core (``tocopt``, ``tocopt.io`` and the rest) never imports this package: a solve, a
result file and a batch run need neither matplotlib nor meshcat.
"""

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names' homes, for type checkers and the API reference only
    from tocopt.viz.meshcat_replay import Replay, play, to_html
    from tocopt.viz.outputs import write_outputs
    from tocopt.viz.plots import plot_controls, plot_positions, plot_velocities, save_plots

# Names resolved on first use (PEP 562), so that importing the replay module does not
# import matplotlib (0.8 s) and the plots do not import meshcat: `tocopt solve` writes
# result.json before either is loaded.
_WHERE = {
    "plot_controls": "plots",
    "plot_positions": "plots",
    "plot_velocities": "plots",
    "save_plots": "plots",
    "to_html": "meshcat_replay",
    "play": "meshcat_replay",
    "Replay": "meshcat_replay",
    "write_outputs": "outputs",
}


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(_WHERE))


__all__ = [
    "plot_controls",
    "plot_positions",
    "plot_velocities",
    "save_plots",
    "to_html",
    "play",
    "Replay",
    "write_outputs",
]
