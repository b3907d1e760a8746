"""tocopt's own pass over a URDF, before Pinocchio reads it: one streaming read that refuses
what the dynamics cannot take, naming the link or joint and the attribute.

It checks the root element, the joint types (revolute, but for joints to be locked), the
counts of movable joints and of links and joints (:data:`MAX_JOINTS`, :data:`MAX_LINKS`),
and every inertial, limit, axis, origin and shape value: finite, of the right sign and
within :data:`MAX_MAGNITUDE`, each link's own inertia physical (a fixed joint would merge it
into its parent's and hide it).
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Sequence

import numpy as np

from tocopt.errors import InputError

__all__ = ["MAX_JOINTS", "MAX_LINKS", "MAX_MAGNITUDE", "check_urdf", "principal_moments",
           "physical_inertia"]


# Joints tocopt accepts in one arm: its memory grows like N S (3 m)^2 (the interval
# Jacobians of every RK4 substep), so a 1000-joint chain needs tens of GB. Arms have
# fewer than 50; this cap refuses a runaway file before Pinocchio builds it.
MAX_JOINTS = 200

# <link> and <joint> elements (fixed ones included) tocopt reads from one URDF. Pinocchio's
# URDF parser recurses once per link along a chain: a chain of 6000 fixed joints overflows
# its stack and kills the process (3000 load). Real arms, with their sensor and tool
# frames, have under 100 links; this cap keeps a margin of 3 below the crash.
MAX_LINKS = 1000

# The largest magnitude of a URDF value, per unit. Beyond these the products of the
# dynamics (m l^2 and the inverse of the joint-space inertia) lose every digit in float64
# and the re-simulation fails (izz="1e308" or an origin at 1e308 m gave "DOP853 failed");
# the largest industrial arms are a few metres across and a few tonnes.
MAX_MAGNITUDE = {"m": 1e3, "rad": 1e3, "kg": 1e6, "kg m^2": 1e6, "1": 1e3}

_FLOAT = re.compile(r"\s+")


def principal_moments(inertia: np.ndarray) -> np.ndarray:
    """The principal moments [kg m^2] of a symmetric (3, 3) inertia, ascending."""
    return np.sort(np.linalg.eigvalsh(inertia))


def physical_inertia(mass: float, moments: np.ndarray) -> bool:
    """A real body: mass >= 0 [kg] and ascending principal moments >= 0 that satisfy the
    triangle inequality I1 + I2 >= I3 (to 1e-9 of the largest)."""
    scale = max(float(np.abs(moments).max()), 1e-300)
    return bool(mass >= 0 and moments[0] >= -1e-9 * scale
                and moments[0] + moments[1] >= moments[2] - 1e-9 * scale)


def _numbers(text: str | None, count: int) -> list[float] | None:
    """``count`` numbers from an attribute, or None if it does not hold exactly that."""
    if text is None:
        return None
    parts = [p for p in _FLOAT.split(text.strip()) if p]
    if len(parts) != count:
        return None
    try:
        values = [float(p) for p in parts]
    except ValueError:
        return None
    return values if all(math.isfinite(v) for v in values) else None


class _URDFChecker:
    """Every number of a URDF that the dynamics or the replay use, checked in one pass
    before Pinocchio (whose parser, urdfdom, prints an error for ``mass="nan"`` and then
    loads the link with mass 0) sees it; messages name the element and the attribute."""

    def __init__(self, path: Path, locked: Sequence[str]):
        self.path = path
        self.locked = set(locked)
        self.joints = 0
        self.elements = {"link": 0, "joint": 0}
        self.inertials: dict[str, tuple[float, list[float]]] = {}  # link -> (mass, 6 moments)
        self.moved_by: dict[str, str] = {}  # child link -> joint

    def count(self, tag: str) -> None:
        """Refuse a URDF of more than :data:`MAX_LINKS` links or joints, while it is read."""
        self.elements[tag] += 1
        if self.elements[tag] > MAX_LINKS:
            self.fail(
                f"more than {MAX_LINKS} <{tag}> elements; Pinocchio's URDF parser recurses "
                f"once per link and a chain of a few thousand crashes it, so tocopt reads "
                f"URDFs of up to {MAX_LINKS} links and {MAX_LINKS} joints (fixed ones included)"
            )

    def finish(self) -> None:
        """Every link's own inertia physical: a negative mass merged by a fixed joint into
        a heavier link hides in the merged body, which is all the built model shows."""
        for link, (mass, (ixx, iyy, izz, ixy, ixz, iyz)) in self.inertials.items():
            moments = principal_moments(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
            if not physical_inertia(mass, moments):
                joint = self.moved_by.get(link)
                by = f" (moved by joint '{joint}')" if joint else ""
                self.fail(
                    f"link '{link}'{by} has a non-physical inertia (mass {mass:g} kg, "
                    f"principal moments {', '.join(f'{x:.4g}' for x in moments)} kg m^2); a "
                    "real body needs mass >= 0 and moments >= 0 with each at most the sum of "
                    "the other two"
                )

    def fail(self, message: str):
        raise InputError(f"{self.path}: {message}")

    def vector(self, elem, attr: str, count: int, where: str, unit: str, default_ok=True):
        text = elem.get(attr)
        if text is None:
            return None
        values = _numbers(text, count)
        if values is None:
            self.fail(f"{where} <{elem.tag} {attr}=\"{text}\">: needs {count} finite numbers [{unit}]")
        self.magnitude(values, elem, attr, text, where, unit)
        return values

    def magnitude(self, values, elem, attr, text, where, unit, capped=True):
        cap = MAX_MAGNITUDE.get(unit) if capped else None
        if cap is not None and max(abs(v) for v in values) > cap:
            self.fail(f"{where} <{elem.tag} {attr}=\"{text}\">: magnitudes above {cap:g} {unit} "
                      "are beyond what the dynamics represent in float64; give the real value")

    def scalar(self, elem, attr: str, where: str, unit: str, *, minimum=None, positive=False,
               capped=True):
        text = elem.get(attr)
        if text is None:
            return None
        values = _numbers(text, 1)
        if values is None:
            self.fail(f"{where} <{elem.tag} {attr}=\"{text}\">: needs a finite number [{unit}]")
        self.magnitude(values, elem, attr, text, where, unit, capped)
        x = values[0]
        if positive and not x > 0:
            self.fail(f"{where} <{elem.tag} {attr}=\"{text}\">: must be > 0 {unit}")
        if minimum is not None and x < minimum:
            self.fail(f"{where} <{elem.tag} {attr}=\"{text}\">: must be >= {minimum:g} {unit}")
        return x

    def origin(self, parent, where: str):
        o = parent.find("origin")
        if o is not None:
            self.vector(o, "xyz", 3, where, "m")
            self.vector(o, "rpy", 3, where, "rad")

    def link(self, link):
        where = f"link '{link.get('name')}'"
        inertial = link.find("inertial")
        if inertial is not None:
            w = f"{where} <inertial>"
            self.origin(inertial, w)
            mass = inertial.find("mass")
            if mass is not None:
                if mass.get("value") is None:
                    self.fail(f"{w} <mass>: needs value=\"...\" [kg]")
                # finite here; its sign is checked with the moments, by finish()
                value = self.scalar(mass, "value", w, "kg")
            inertia = inertial.find("inertia")
            if inertia is not None:
                moments = [self.scalar(inertia, attr, w, "kg m^2") or 0.0
                           for attr in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
                if mass is not None:
                    self.inertials[str(link.get("name"))] = (value, moments)
        for kind in ("visual", "collision"):
            for shape in link.findall(kind):
                w = f"{where} <{kind}>"
                self.origin(shape, w)
                geometry = shape.find("geometry")
                if geometry is None:
                    continue
                for g in geometry:
                    if g.tag == "box":
                        size = self.vector(g, "size", 3, w, "m")
                        if size is not None and min(size) < 0:
                            self.fail(f"{w} <box size=\"{g.get('size')}\">: sizes must be >= 0 m")
                    elif g.tag == "cylinder":
                        self.scalar(g, "radius", w, "m", minimum=0.0)
                        self.scalar(g, "length", w, "m", minimum=0.0)
                    elif g.tag == "sphere":
                        self.scalar(g, "radius", w, "m", minimum=0.0)
                    elif g.tag == "mesh":
                        self.vector(g, "scale", 3, w, "1")

    def joint(self, joint):
        name = joint.get("name")
        jtype = joint.get("type")
        where = f"joint '{name}'"
        locked = name in self.locked
        child = joint.find("child")
        if child is not None and child.get("link") is not None:
            self.moved_by[child.get("link")] = str(name)
        if jtype in ("continuous", "prismatic", "floating", "planar") and not locked:
            self.fail(
                f"joint '{name}' is {jtype}; tocopt supports revolute joints only "
                "(type=\"revolute\" with <limit lower upper effort>), "
                f"or freeze it with locked_joints=['{name}']"
            )
        if jtype != "fixed" and not locked:
            self.joints += 1
            if self.joints > MAX_JOINTS:
                self.fail(
                    f"more than {MAX_JOINTS} movable joints; tocopt's memory grows like the "
                    "square of the joint count (about N x substeps x (3 m)^2 numbers), so it "
                    f"handles arms of up to {MAX_JOINTS} joints (lock the others with locked_joints=)"
                )
        self.origin(joint, where)
        axis = joint.find("axis")
        if axis is not None:
            xyz = self.vector(axis, "xyz", 3, where, "1")
            if xyz is not None and math.sqrt(sum(v * v for v in xyz)) < 1e-12:
                self.fail(f"{where} has <axis xyz=\"{axis.get('xyz')}\">: a joint axis needs a "
                          "nonzero direction, e.g. xyz=\"0 0 1\"")
        limit = joint.find("limit")
        if limit is not None:
            for attr, unit in (("lower", "rad"), ("upper", "rad"), ("velocity", "rad/s")):
                self.scalar(limit, attr, where, unit, capped=False)
        dynamics = joint.find("dynamics")
        if dynamics is not None:
            self.scalar(dynamics, "damping", where, "N m s/rad", minimum=0.0)
            self.scalar(dynamics, "friction", where, "N m", minimum=0.0)
        if jtype == "revolute" and not locked:
            # Pinocchio's URDF parser refuses these without naming the joint.
            effort = None if limit is None else limit.get("effort")
            if effort is None:
                self.fail(
                    f"joint '{name}' has no <limit effort=...>; a "
                    "revolute joint needs <limit effort lower upper velocity> (effort is "
                    "its torque bound in N m)"
                )
            if limit.get("velocity") is None:
                self.fail(
                    f"joint '{name}' has no <limit velocity=...>; URDF parsers require it "
                    "(rad/s): give the joint's speed limit, or velocity=\"0\" for none"
                )
            values = _numbers(effort, 1)
            if values is None or values[0] < 0:
                self.fail(
                    f"joint '{name}' has <limit effort=\"{effort}\">; "
                    "effort is the joint's torque bound and must be a finite number > 0 N m"
                )


_CHUNK = 64 << 10
_MAX_CHUNK = 64 << 20


def check_urdf(path: Path, locked: Sequence[str] = ()) -> None:
    """One streaming pass over the URDF (linear in its size: each <link> and <joint> is
    checked when it closes, then dropped): a <robot> root, revolute joints only (joints in
    ``locked`` are frozen before the dynamics see them, e.g. a gripper's prismatic
    fingers), at most :data:`MAX_JOINTS` movable joints, and every inertial, limit, axis,
    origin and shape value a finite number in its range, named by link or joint and
    attribute."""
    checker = _URDFChecker(path, locked)
    depth = 0
    parser = ET.XMLPullParser(events=("start", "end"))
    try:
        with open(path, "rb") as f:
            size = _CHUNK
            while True:
                chunk = f.read(size)
                if not chunk:
                    break
                parser.feed(chunk)
                events = 0
                for event, elem in parser.read_events():
                    events += 1
                    if event == "start":
                        if depth == 0 and elem.tag != "robot":
                            raise InputError(f"{path}: the top element is <{elem.tag}>, a URDF needs <robot>")
                        depth += 1
                        continue
                    depth -= 1
                    if depth == 1:  # a direct child of <robot>: checked, then its memory freed
                        if elem.tag == "link":
                            checker.count("link")
                            checker.link(elem)
                        elif elem.tag == "joint":
                            checker.count("joint")
                            checker.joint(elem)
                        elem.clear()
                # expat rescans a token that spans chunks from its start at every chunk:
                # fed in fixed small pieces, a 50 MB comment or attribute cost time
                # quadratic in its size (34 s). Inside such a token (a chunk that completed
                # no element) the next chunk doubles, so the rescans sum to about twice
                # the token: linear; ordinary elements keep small chunks.
                size = min(2 * size, _MAX_CHUNK) if events == 0 else _CHUNK
        parser.close()
    except ET.ParseError as exc:
        raise InputError(f"{path}: the URDF is not well-formed XML ({exc})") from None
    checker.finish()
