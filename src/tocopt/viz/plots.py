"""The paper's Figures 1-3: controls, joint positions and joint velocities against time.

The figures are plain :class:`matplotlib.figure.Figure` objects, made without pyplot: no
GUI backend is touched (they render with Agg), no window opens, and they are freed when
the last reference goes. Positions and velocities between the control knots come from
re-simulating the piecewise-constant controls with DOP853
(:meth:`TimeOptimalProblem.resimulate`), so the curves are the motion itself, not a
spline through the knots; the knots (the solver's fixed-step states) are marked.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, NamedTuple

import numpy as np
from matplotlib.figure import Figure

from tocopt.io.atomic import atomic_write
from tocopt.viz.limit_lines import draw_limits

__all__ = ["plot_controls", "plot_positions", "plot_velocities", "save_plots", "DenseMotion", "dense_motion"]

# The paper tells the axes apart by line style (Figures 1-3: solid, dotted, dash-dot,
# dashed, crosses); colours are added for screens.
_STYLES = ["-", ":", "-.", "--", "-"]
_MARKERS = [None, None, None, None, "x"]


def _style(i: int) -> dict:
    return {"linestyle": _STYLES[i % len(_STYLES)], "marker": _MARKERS[i % len(_MARKERS)],
            "color": f"C{i % 10}"}


class DenseMotion(NamedTuple):
    """The motion sampled between the knots.

    Attributes
    ----------
    t : ndarray, shape (N * k + 1,)
        Sample times [s].
    q : ndarray, shape (N * k + 1, m)
        Joint positions [rad].
    v : ndarray, shape (N * k + 1, m)
        Joint velocities [rad/s].
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray


def dense_motion(solution, dense_points: int = 20) -> DenseMotion:
    """Re-simulate the solution's controls with DOP853 at ``dense_points`` per interval.

    Parameters
    ----------
    solution : tocopt.Solution
    dense_points : int
        Samples per control interval (>= 1).

    Returns
    -------
    DenseMotion
    """
    _, t, X = solution.problem.resimulate(solution.controls, solution.dt,
                                          dense_points=max(1, int(dense_points)))
    m = solution.controls.shape[1]
    return DenseMotion(np.asarray(t), np.asarray(X[:, :m]), np.asarray(X[:, m:]))


def _labels(solution) -> list[str]:
    robot = solution.problem.robot
    names = getattr(robot, "joint_names", None) or [f"u{i}" for i in range(solution.controls.shape[1])]
    return [f"axis {i + 1} ({name})" for i, name in enumerate(names)]


def _title(solution, what: str) -> str:
    name = getattr(solution.problem.robot, "name", "")
    return (f"{what} of {name}: t_f = {solution.t_final:.4f} s, N = {solution.problem.N}, "
            f"dt = {solution.dt:.4f} s ({solution.status.value})")


def plot_controls(solution, *, figsize: tuple[float, float] | None = None) -> Figure:
    """Figure 1: each joint's torque as a step function of time, with its bounds dashed.

    One panel per joint (the bounds differ from joint to joint), sharing the time axis.

    Parameters
    ----------
    solution : tocopt.Solution
    figsize : (width, height) in inches, optional

    Returns
    -------
    matplotlib.figure.Figure
        Axes ``fig.axes[i]`` for joint i: the step line ``u_i(t)`` [N m] over ``[0, t_f]`` [s]
        and two dashed horizontal lines at the lower and upper torque bounds; with a
        torque margin these are the planned bounds, and two dotted lines mark the
        physical ones.
    """
    U = np.asarray(solution.controls)
    N, m = U.shape
    edges = solution.times
    lo, hi = solution.problem.u_lower, solution.problem.u_upper
    # with a torque margin the plan stays inside the physical bounds: draw both
    plo = getattr(solution.problem, "u_lower_physical", lo)
    phi = getattr(solution.problem, "u_upper_physical", hi)
    margin = bool(getattr(solution.problem, "torque_margin", 0.0))
    labels = _labels(solution)
    fig = Figure(figsize=figsize or (7.5, 1.5 + 1.35 * m), layout="constrained")
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axes):
        color = f"C{i % 10}"
        ax.stairs(U[:, i], edges, baseline=None, color=color, linewidth=1.8, label="u")
        ax.axhline(lo[i], color="0.35", linestyle="--", linewidth=1.0,
                   label="planned bounds" if margin else "bounds")
        ax.axhline(hi[i], color="0.35", linestyle="--", linewidth=1.0)
        if margin:
            ax.axhline(plo[i], color="C3", linestyle=":", linewidth=1.2, label="physical bounds")
            ax.axhline(phi[i], color="C3", linestyle=":", linewidth=1.2)
        span = phi[i] - plo[i]
        ax.set_ylim(plo[i] - 0.12 * span, phi[i] + 0.12 * span)
        ax.set_ylabel("[N m]")
        ax.set_title(labels[i], fontsize="small", loc="left")
        ax.grid(True, alpha=0.3)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", fontsize="small", ncols=2)
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0.0, solution.t_final)
    fig.suptitle(_title(solution, "Controls"), fontsize="medium")
    return fig


def _plot_states(solution, which: str, dense: DenseMotion | None, degrees: bool,
                 figsize) -> Figure:
    if dense is None:
        dense = dense_motion(solution)
    m = solution.controls.shape[1]
    if which == "q":
        curves, knots, what = dense.q, solution.positions, "Joint positions"
        unit = "deg" if degrees else "rad"
        goal = np.asarray(solution.problem.xf[:m])
    else:
        curves, knots, what = dense.v, solution.velocities, "Joint velocities"
        unit = "deg/s" if degrees else "rad/s"
        goal = np.asarray(solution.problem.xf[m:])
    scale = 180.0 / np.pi if degrees else 1.0
    labels = _labels(solution)
    fig = Figure(figsize=figsize or (7.5, 4.8), layout="constrained")
    ax = fig.subplots()
    for i in range(m):
        st = _style(i)
        ax.plot(dense.t, scale * curves[:, i], color=st["color"], linestyle=st["linestyle"],
                marker=st["marker"], markevery=max(1, len(dense.t) // 12), linewidth=1.6,
                label=labels[i])
        ax.plot(solution.times, scale * knots[:, i], linestyle="none", marker="o",
                markersize=3.5, color=st["color"])
        ax.plot([solution.t_final], [scale * goal[i]], linestyle="none", marker="*",
                markersize=9, color=st["color"])
    ax.plot([], [], linestyle="none", marker="o", markersize=3.5, color="0.3", label="knots t_k = k dt")
    ax.plot([], [], linestyle="none", marker="*", markersize=9, color="0.3", label="goal")
    draw_limits(ax, solution, which, scale, m, unit)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"[{unit}]")
    ax.set_xlim(0.0, solution.t_final * 1.02)
    ax.grid(True, alpha=0.3)
    # below the axes, not inside: with m curves spread over the whole height, "best"
    # still covers one of them (the MK2's velocities)
    handles, labels = ax.get_legend_handles_labels()
    # the limits' entries carry their values: with one that long, three columns fit the width
    ncols = min(4 if max(map(len, labels)) <= 30 else 3, len(labels))
    fig.legend(handles, labels, loc="outside lower center", fontsize="small", ncols=ncols)
    ax.set_title(_title(solution, what), fontsize="medium")
    return fig


def plot_positions(solution, *, degrees: bool = False, dense: DenseMotion | None = None,
                   figsize: tuple[float, float] | None = None) -> Figure:
    """Figure 2: joint positions against time.

    Parameters
    ----------
    solution : tocopt.Solution
    degrees : bool
        Plot in degrees instead of radians.
    dense : DenseMotion, optional
        A re-simulation to reuse (from :func:`dense_motion`); computed at 20 points per
        interval if not given.
    figsize : (width, height) in inches, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes: per joint, the re-simulated curve ``q_i(t)``, the knots ``q_i(t_k)``
        (circles) and the goal at ``t_f`` (star).
    """
    return _plot_states(solution, "q", dense, degrees, figsize)


def plot_velocities(solution, *, degrees: bool = False, dense: DenseMotion | None = None,
                    figsize: tuple[float, float] | None = None) -> Figure:
    """Figure 3: joint velocities against time.

    Parameters and return as :func:`plot_positions`, for ``v_i(t)`` [rad/s] (or deg/s).
    """
    return _plot_states(solution, "v", dense, degrees, figsize)


def save_plots(solution, folder: str | os.PathLike, *, dpi: int = 120,
               dense_points: int = 20, between: Callable[[dict], None] | None = None) -> dict[str, Path]:
    """Write ``controls.png``, ``positions.png`` and ``velocities.png`` into ``folder``.

    Each file is written atomically (temporary file, fsync, rename); the folder is
    created if missing. The re-simulation is done once for both state plots.

    Parameters
    ----------
    solution : tocopt.Solution
    folder : str or PathLike
    dpi : int
    dense_points : int
        Re-simulation samples per control interval.
    between : callable, optional
        Called before each figure is drawn, with the ``{name: Path}`` of the files
        written so far. An exception it raises stops the writing; those files stay,
        whole. The command line uses it to honour a stop signal between files rather
        than inside matplotlib's C extensions.

    Returns
    -------
    dict
        ``{'controls': Path, 'positions': Path, 'velocities': Path}``.
    """
    out = Path(folder)
    dense = dense_motion(solution, dense_points)
    figures = {
        "controls": lambda: plot_controls(solution),
        "positions": lambda: plot_positions(solution, dense=dense),
        "velocities": lambda: plot_velocities(solution, dense=dense),
    }
    written = {}
    for name, make in figures.items():
        if between is not None:
            between(dict(written))
        fig = make()
        written[name] = atomic_write(out / f"{name}.png",
                                     lambda f, fig=fig: fig.savefig(f, format="png", dpi=dpi),
                                     binary=True)
    return written
