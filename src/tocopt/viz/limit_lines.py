"""The joint limits on the position and velocity plots.

A limit is drawn where it is on the plot's scale: within half the curves' span of them
(a UR5 range of +-2 pi under a 1 rad move is not, and would squash the curves). Joints
whose limits coincide, on the scale of the plot, share one drawing labelled once: a
dashed pair where they are equal, a shaded band from the lowest to the highest where
they differ a little (the UR5's speed limits, 3.15 and 3.2 rad/s). A joint of its own
limits is drawn dashed in its colour. Limits off the scale are not drawn; the legend
names them, with their values ("speed limits +-100 rad/s off scale").
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

__all__ = ["LimitGroup", "group_limits", "draw_limits", "NEAR", "REACH"]

#: Limits closer than this share of the curves' span are drawn as one.
NEAR = 0.02
#: Limits within this share of the curves' span beyond them are on the plot's scale.
REACH = 0.5


class LimitGroup(NamedTuple):
    """Joints whose limits are drawn (or named) together.

    Attributes
    ----------
    joints : tuple of int
        0-based joint indices, in order.
    lower, upper : (float, float)
        The lowest and highest of the joints' lower ends, and of their upper ends, in the
        plot's units (``-inf`` / ``inf`` for none).
    on_scale : bool
        Some finite end lies within ``REACH`` times the curves' span of them.
    """

    joints: tuple
    lower: tuple
    upper: tuple
    on_scale: bool


def _close(a: float, b: float, tol: float) -> bool:
    if np.isinf(a) or np.isinf(b):
        return a == b
    return abs(a - b) <= tol


def group_limits(pairs: Sequence[tuple[float, float]], view: tuple[float, float], *,
                 near: float = NEAR, reach: float = REACH) -> list[LimitGroup]:
    """Group the joints whose limits coincide on a plot of the curves' range ``view``.

    Parameters
    ----------
    pairs : sequence of (float, float), one per joint
        Each joint's (lower, upper) limit in the plot's units; infinite for none.
    view : (float, float)
        The lowest and highest value of the curves.
    near : float
        Joints join a group when every lower end of it and theirs lie within
        ``near * span`` of each other, and so do the upper ends.
    reach : float
        A group is on the scale when one of its finite ends is within ``reach * span``
        of ``view``.

    Returns
    -------
    list of LimitGroup
        In the order of their first joint; joints without a finite limit are left out.
    """
    y0, y1 = view
    span = max(y1 - y0, 1e-12)
    tol = near * span
    members: list[list[int]] = []
    for i, (lo, hi) in enumerate(pairs):
        if not (np.isfinite(lo) or np.isfinite(hi)):
            continue
        for group in members:
            if all(_close(lo, pairs[k][0], tol) and _close(hi, pairs[k][1], tol) for k in group):
                group.append(i)
                break
        else:
            members.append([i])
    groups = []
    for group in members:
        lows = [float(pairs[k][0]) for k in group]
        highs = [float(pairs[k][1]) for k in group]
        ends = [y for y in lows + highs if np.isfinite(y)]
        on_scale = any(y0 - reach * span <= y <= y1 + reach * span for y in ends)
        groups.append(LimitGroup(tuple(group), (min(lows), max(lows)), (min(highs), max(highs)),
                                 on_scale))
    return groups


def _values(group: LimitGroup, unit: str) -> str:
    """``+-100 rad/s``, ``+-3.15 to 3.2 rad/s`` or ``[-1.5, 2.5] rad``."""
    def one(lo: float, hi: float) -> str:
        return f"{lo:.3g}" if lo == hi else f"{lo:.3g} to {hi:.3g}"

    (l0, l1), (h0, h1) = group.lower, group.upper
    if np.isfinite([l0, l1, h0, h1]).all() and np.isclose(l0, -h1) and np.isclose(l1, -h0):
        return f"\u00b1{one(h0, h1)} {unit}"
    return f"[{one(l0, l1)}, {one(h0, h1)}] {unit}"


def _axes(joints: tuple, m: int) -> str:
    """`` (axes 1, 2, 4-6)``, `` (axis 3)``, or nothing for every joint."""
    if len(joints) == m:
        return ""
    runs, start = [], joints[0]
    for a, b in zip(joints, joints[1:] + (None,)):
        if b != a + 1:
            if a - start >= 2:
                runs.append(f"{start + 1}-{a + 1}")
            else:
                runs.extend(str(k + 1) for k in range(start, a + 1))
            start = b
    return f" ({'axis' if len(joints) == 1 else 'axes'} {', '.join(runs)})"


def draw_limits(ax, solution, which: str, scale: float, m: int, unit: str) -> None:
    """Draw the joint ranges (``which='q'``) or speed limits (``'v'``) of ``solution``'s
    robot on ``ax``, whose curves are drawn already (their range sets the scale), and add
    their legend entries; nothing for a problem without a robot.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    solution : tocopt.Solution
    which : {'q', 'v'}
    scale : float
        Plot units per rad (180 / pi in degrees).
    m : int
        Number of joints.
    unit : str
        The plot's unit, for the legend (``rad``, ``deg/s``, ...).
    """
    problem = solution.problem
    robot = getattr(problem, "robot", None)
    if not getattr(problem, "is_robot", False) or robot is None:
        return
    if which == "q":
        lower = np.asarray(robot.position_lower, float)[:m]
        upper = np.asarray(robot.position_upper, float)[:m]
        word, words = "range", "ranges"
    else:
        upper = np.asarray(robot.velocity_limit, float)[:m]
        lower = -upper
        word, words = "speed limit", "speed limits"
    note = "" if bool(getattr(problem, "state_limits", False)) else " (not enforced)"
    view = ax.get_ylim()
    groups = group_limits(list(zip(scale * lower, scale * upper)), view)
    t_end = solution.t_final * 1.02
    lo_view, hi_view = view
    own_colour = drawn = False
    for g in groups:
        if not g.on_scale:
            # named, not drawn: an entry without a handle
            ax.plot([], [], linestyle="none",
                    label=f"{words if len(g.joints) > 1 else word} {_values(g, unit)} off "
                    f"scale{_axes(g.joints, m)}{note}")
            continue
        drawn = True
        # the ends within reach widen the view; the others stay out of it
        ends = [y for y in (*g.lower, *g.upper) if np.isfinite(y)
                and view[0] - REACH * (view[1] - view[0]) <= y <= view[1] + REACH * (view[1] - view[0])]
        lo_view, hi_view = min(lo_view, *ends), max(hi_view, *ends)
        if len(g.joints) == 1:
            colour = f"C{g.joints[0] % 10}"
            # a LineCollection, not a Line2D: the axes' lines stay the motion's curves
            ax.hlines([y for y in (g.lower[0], g.upper[0]) if np.isfinite(y)], 0.0, t_end,
                      colors=colour, linestyles="--", linewidth=0.9, alpha=0.8)
            own_colour = True
            continue
        label = f"{words} {_values(g, unit)}{_axes(g.joints, m)}{note}"
        equal = g.lower[0] == g.lower[1] and g.upper[0] == g.upper[1]
        if equal:
            ax.hlines([y for y in (g.lower[0], g.upper[0]) if np.isfinite(y)], 0.0, t_end,
                      colors="0.3", linestyles="--", linewidth=0.9, label=label)
        else:
            for k, (a, b) in enumerate((g.lower, g.upper)):
                if np.isfinite(a) and np.isfinite(b):
                    ax.axhspan(a, b, color="0.3", alpha=0.25, linewidth=0,
                               label=label if k == 0 or not np.isfinite(g.lower[0]) else None)
    if own_colour:
        ax.plot([], [], color="0.3", linestyle="--", linewidth=0.9,
                label=f"{word} (dashed, axis colour){note}")
    if drawn:
        pad = 0.03 * (hi_view - lo_view)
        ax.set_ylim(lo_view - pad, hi_view + pad)
