"""Random serial arms as URDF text: the chains of the property tests and of the benchmark
suite, written by one function so that both draw the same kind of robot."""

from __future__ import annotations

import numpy as np

__all__ = ["LIMIT", "chain_urdf", "unit_vector"]

#: the joint ranges of a chain, [-LIMIT, LIMIT] rad
LIMIT = 2.5


def _f(x) -> str:
    """A float as URDF text, exactly (repr of a Python float round-trips)."""
    return repr(float(x))


def unit_vector(v) -> np.ndarray:
    """``v`` scaled to length 1; the z axis for a vector shorter than 1e-3."""
    v = np.asarray(v, dtype=float)
    n = np.linalg.norm(v)
    return v / n if n > 1e-3 else np.array([0.0, 0.0, 1.0])


def _perpendicular(axis, hint):
    """A unit vector perpendicular to ``axis``, near ``hint``."""
    p = np.asarray(hint, dtype=float) - axis * float(np.dot(axis, hint))
    if np.linalg.norm(p) < 1e-3:
        p = np.cross(axis, [1.0, 0.0, 0.0])
        if np.linalg.norm(p) < 1e-3:
            p = np.cross(axis, [0.0, 1.0, 0.0])
    return unit_vector(p)


def chain_urdf(links, efforts) -> str:
    """URDF text of a serial chain of revolute joints.

    Parameters
    ----------
    links : sequence of dict
        One per link, with ``axis`` (3,) its joint's axis, ``direction`` (3,) a hint for
        the direction the link extends in (made perpendicular to the axis), ``length``
        [m], ``box`` (3,) the sides of the box whose inertia it has [m], ``mass`` [kg]
        and ``damping`` (the joint's viscous friction) [N m s/rad].
    efforts : sequence of float
        The joints' torque limits [N m].

    Each joint's range is [-LIMIT, LIMIT] rad and its speed limit 100 rad/s; the link's
    centre of mass is half way along it. Floats are written exactly (``repr``).
    """
    parts = ['<?xml version="1.0"?>', '<robot name="prop_chain">', '<link name="base"/>']
    parent = "base"
    previous = np.zeros(3)
    for i, (link, effort) in enumerate(zip(links, efforts)):
        name = f"link{i + 1}"
        axis = link["axis"]
        # the link extends perpendicular to its joint axis, like an arm's upper arm
        direction = _perpendicular(axis, link["direction"])
        com = direction * link["length"] / 2
        a, b, c = link["box"]
        mass = link["mass"]
        ixx, iyy, izz = (mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12,
                         mass * (a * a + b * b) / 12)
        o = previous
        parts += [
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="{name}"/><origin xyz="{_f(o[0])} {_f(o[1])} {_f(o[2])}"/>'
            f'<axis xyz="{_f(axis[0])} {_f(axis[1])} {_f(axis[2])}"/>'
            f'<limit effort="{_f(effort)}" lower="{-LIMIT}" upper="{LIMIT}" velocity="100"/>'
            f'<dynamics damping="{_f(link["damping"])}"/></joint>',
            f'<link name="{name}"><inertial><origin xyz="{_f(com[0])} {_f(com[1])} {_f(com[2])}"/>'
            f'<mass value="{_f(mass)}"/><inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" '
            f'iyz="0" izz="{_f(izz)}"/></inertial></link>',
        ]
        previous = direction * link["length"]
        parent = name
    parts.append("</robot>")
    return "\n".join(parts)
