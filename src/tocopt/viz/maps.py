"""The cycle-time map: t_f over a grid of goals for two joints, as a heat map.

Made from the rows of a batch (:func:`tocopt.batch.run_batch`, ``tocopt map``): each row's
goal ``qf`` and its t_f. Goals whose solve did not converge, or whose problem was refused
(outside the joint ranges, not holdable against gravity), are drawn grey: they have no
minimum time to show.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from tocopt.io.atomic import atomic_write

__all__ = ["map_grid", "plot_map", "save_map"]


def map_grid(rows: Sequence[dict], joints: tuple[int, int]):
    """The grid of a map: (a (ka,), b (kb,), T (kb, ka)) with the goal angles of the two
    joints [rad] and t_f [s] (NaN where the task did not converge or has no row).

    ``joints`` are 0-based joint indices.
    """
    ja, jb = joints
    a = np.unique(np.round([r["qf"][ja] for r in rows], 12))
    b = np.unique(np.round([r["qf"][jb] for r in rows], 12))
    T = np.full((len(b), len(a)), np.nan)
    for r in rows:
        if r.get("status") != "converged" or r.get("t_f") is None:
            continue
        i = int(np.argmin(np.abs(b - r["qf"][jb])))
        k = int(np.argmin(np.abs(a - r["qf"][ja])))
        T[i, k] = r["t_f"]
    return a, b, T


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges around centres c (uniform or not)."""
    if len(c) == 1:
        return np.array([c[0] - 0.5, c[0] + 0.5])
    mid = (c[1:] + c[:-1]) / 2
    return np.concatenate(([2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]))


def plot_map(rows: Sequence[dict], joints: tuple[int, int], q0: Sequence[float], *,
             joint_names: Sequence[str] | None = None, robot_name: str = "") -> Figure:
    """A heat map of t_f [s] over the goals of two joints, with a colour bar and the start.

    Parameters
    ----------
    rows : sequence of dict
        Batch rows (``qf`` [rad], ``t_f`` [s], ``status``).
    joints : (int, int)
        0-based indices of the joints on the x and y axes.
    q0 : sequence of float, shape (m,)
        The start configuration [rad] (marked).
    joint_names : sequence of str, optional
    robot_name : str

    Returns
    -------
    matplotlib.figure.Figure
        Axes in degrees.
    """
    ja, jb = joints
    a, b, T = map_grid(rows, joints)
    deg = np.degrees
    fig = Figure(figsize=(6.4, 5.2), layout="constrained")
    ax = fig.add_subplot()
    ea, eb = deg(_edges(a)), deg(_edges(b))
    missing = np.isnan(T)
    if missing.any():
        ax.pcolormesh(ea, eb, np.where(missing, 1.0, np.nan), cmap="Greys", vmin=0, vmax=4,
                      shading="flat")
    mesh = ax.pcolormesh(ea, eb, np.ma.masked_invalid(T), cmap="viridis", shading="flat")
    bar = fig.colorbar(mesh, ax=ax)
    bar.set_label("minimum motion time t_f [s]")
    ax.plot(deg(q0[ja]), deg(q0[jb]), marker="*", markersize=16, color="white",
            markeredgecolor="black", linestyle="none", label="start q0")
    if missing.any():
        from matplotlib.patches import Patch

        handles = [ax.get_legend_handles_labels()[0][0],
                   Patch(facecolor="0.85", label="not converged / refused")]
        ax.legend(handles=handles, loc="upper right", fontsize="small")
    else:
        ax.legend(loc="upper right", fontsize="small")
    names = list(joint_names) if joint_names is not None else []

    def label(j: int) -> str:
        name = f" ({names[j]})" if j < len(names) else ""
        return f"goal of joint {j + 1}{name} [deg]"

    ax.set_xlabel(label(ja))
    ax.set_ylabel(label(jb))
    others = [j for j in range(len(q0)) if j not in (ja, jb)]
    fixed = ""
    if others and rows:
        fixed = ", others " + " ".join(f"{deg(rows[0]['qf'][j]):.0f}" for j in others) + " deg"
    converged = int((~missing).sum())
    ax.set_title(f"{robot_name}: t_f over {len(a)} x {len(b)} goals{fixed}\n"
                 f"({converged} converged; t_f from {np.nanmin(T) if converged else np.nan:.3f} "
                 f"to {np.nanmax(T) if converged else np.nan:.3f} s)", fontsize="medium")
    return fig


def save_map(rows, joints, q0, path: str | os.PathLike, **options) -> Path:
    """:func:`plot_map` written to a PNG, atomically."""
    fig = plot_map(rows, joints, q0, **options)
    return atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=120), binary=True)
