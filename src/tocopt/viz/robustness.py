"""The robustness figure: final error per perturbed model, open loop against feedback,
and the tracked joint paths (:func:`tocopt.robustness`'s report)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from tocopt.io.atomic import atomic_write

__all__ = ["plot_robustness", "save_robustness_plot"]


def plot_robustness(report, *, title: str = "", figsize: tuple[float, float] = (8.0, 6.0)) -> Figure:
    """Final error against sample (top) and joint paths (bottom, open loop | feedback).

    Parameters
    ----------
    report : tocopt.RobustnessReport
    title : str
        Above the panels (e.g. the robot and the margin).
    figsize : (width, height) in inches

    Returns
    -------
    matplotlib.figure.Figure
        ``fig.axes[0]``: ``max |x_N - x_f|`` per model, log scale, both controllers, with
        their 95th percentiles and the tolerance as horizontal lines; ``fig.axes[1]`` and
        ``fig.axes[2]``: every run's joint positions [rad] against time [s] (open loop,
        feedback), one colour per joint, the plan dashed black.
    """
    fig = Figure(figsize=figsize, layout="constrained")
    grid = fig.add_gridspec(2, 2, height_ratios=(1.0, 1.2))
    top = fig.add_subplot(grid[0, :])
    idx = np.arange(1, report.samples + 1)
    for loop, name, colour, marker in ((report.open_loop, "open loop", "C3", "o"),
                                       (report.feedback, "feedback", "C0", "s")):
        top.semilogy(idx, loop.final_error, linestyle="none", marker=marker, markersize=3.5,
                     color=colour, label=f"{name} (95th percentile {loop.p95:.2e})")
        top.axhline(loop.p95, color=colour, linewidth=0.9, linestyle="--")
    top.axhline(report.tolerance, color="0.3", linewidth=0.9, linestyle=":",
                label=f"tolerance {report.tolerance:g}")
    top.set_xlabel("perturbed model")
    top.set_ylabel("final error [rad, rad/s]")
    top.grid(True, which="both", alpha=0.3)
    top.legend(fontsize="small", loc="best")
    for col, (loop, name) in enumerate(((report.open_loop, "open loop"), (report.feedback, "feedback"))):
        ax = fig.add_subplot(grid[1, col], sharey=None if col == 0 else fig.axes[1])
        for j in range(report.nominal_path.shape[1]):
            colour = f"C{j % 10}"
            for path in loop.paths:
                ax.plot(report.t, path[:, j], color=colour, linewidth=0.5, alpha=0.25)
            ax.plot(report.t, report.nominal_path[:, j], color="k", linewidth=0.9, linestyle="--")
        ax.set_title(f"joint paths, {name}", fontsize="small", loc="left")
        ax.set_xlabel("t [s]")
        ax.set_xlim(report.t[0], report.t[-1])
        ax.grid(True, alpha=0.3)
        if col == 0:
            ax.set_ylabel("q [rad]")
    fig.suptitle(title or (f"{report.samples} models, masses +-{100 * report.mass_error:g} %, "
                           f"friction +-{100 * report.friction_error:g} %"), fontsize="medium")
    return fig


def save_robustness_plot(report, path: str | os.PathLike, *, title: str = "", dpi: int = 72) -> Path:
    """Write :func:`plot_robustness` as a PNG, atomically; returns the path."""
    fig = plot_robustness(report, title=title)
    return atomic_write(Path(path), lambda f: fig.savefig(f, format="png", dpi=dpi), binary=True)
