"""The robot's cell: fixed obstacles with shapes and poses, read from a YAML or JSON file.

A :class:`Scene` is a tuple of :class:`Obstacle` (pure data: it pickles and compares);
:meth:`Obstacle.geometry` builds the coal shape the distance queries use.

File format (YAML, or the same structure in JSON; lengths in metres, angles in rad)::

    obstacles:
      - name: table                 # unique; used in messages and reports
        box: [1.2, 0.8, 0.05]       # full side lengths x y z
        xyz: [0.4, 0.0, -0.03]      # position of the shape's centre in the robot's base frame
        rpy: [0, 0, 0]              # roll pitch yaw (fixed X-Y-Z), or quat: [x, y, z, w]
      - name: ball
        sphere: 0.1                 # radius
        xyz: [0.5, 0.2, 0.4]
      - name: pillar
        cylinder: {radius: 0.05, length: 1.0}    # axis along the shape's z
        xyz: [0.45, 0.3, 0.5]
      - name: rail
        capsule: {radius: 0.03, length: 0.6}     # cylinder with hemispherical ends, axis z
      - name: floor
        halfspace: {normal: [0, 0, 1], offset: -0.05}   # the solid n . x <= offset
      - name: fixture
        mesh: fixture.stl           # STL, OBJ, DAE (through coal's loader); relative paths
        scale: [0.001, 0.001, 0.001] # are relative to the scene file; optional scale
        xyz: [0.6, 0, 0]

``plane`` is accepted for ``halfspace``. Every entry has exactly one shape key. Meshes
are used through their convex hull (distances to a hull are signed and smooth enough for
the Gauss-Newton step, and never larger than to the mesh itself, so a clearance to the
hull holds for the mesh): split a non-convex fixture into convex parts, one entry each.

Safety of the reader: files above :data:`MAX_FILE_BYTES` are refused, YAML goes through
``yaml.safe_load``'s loader with aliases refused (no "billion laughs"), deep nesting and
numbers of thousands of digits are refused, a scene holds at most :data:`MAX_OBSTACLES`
obstacles, every number is a real number (not ``true`` nor a quoted ``'0.1'``) of
magnitude at most :data:`MAX_MAGNITUDE`, every shape but a halfspace has its ``xyz``,
names hold no control characters, and every error is an :class:`~tocopt.InputError`
naming the file, the line (YAML) or entry and the field.
"""

from __future__ import annotations

import json
import math
import os
import re
import unicodedata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from tocopt.errors import InputError

__all__ = ["Scene", "Obstacle", "SHAPES", "MAX_FILE_BYTES", "MAX_OBSTACLES", "MAX_MAGNITUDE"]

#: largest scene file read [bytes]
MAX_FILE_BYTES = 1_000_000
#: most obstacles in one scene. Pinocchio's GeometryModel.addGeometryObject takes time
#: growing with the shapes already added, so setting up the clearance rows is quadratic
#: in the count (MK2, measured: 500 obstacles 0.12 s, 1000 1.7 s, 2000 14 s), and every
#: obstacle adds one distance row per robot body to every substep of every iteration.
MAX_OBSTACLES = 500
#: largest magnitude of a number in a scene: lengths [m], angles [rad], scales. A cell is
#: metres across; at 1e308 m a position overflows to inf in the distance queries and in
#: the saved result.
MAX_MAGNITUDE = 1e3
#: the shape keys an obstacle may have (``plane`` is read as ``halfspace``)
SHAPES = ("box", "sphere", "cylinder", "capsule", "halfspace", "mesh")
_ALIASES = {"plane": "halfspace"}
_POSE_KEYS = ("xyz", "rpy", "quat")
_KNOWN = set(SHAPES) | set(_ALIASES) | set(_POSE_KEYS) | {"name", "scale", "color"}


def _rpy_matrix(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the URDF convention."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def _quat_matrix(quat) -> np.ndarray:
    x, y, z, w = np.asarray(quat, float) / np.linalg.norm(quat)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


@dataclass(frozen=True, eq=False)
class Obstacle:
    """One fixed obstacle.

    Parameters
    ----------
    name : str
    shape : {'box', 'sphere', 'cylinder', 'capsule', 'halfspace', 'mesh'}
    size : tuple of float
        box: (x, y, z) full side lengths [m]; sphere: (radius,); cylinder and capsule:
        (radius, length) [m], axis along the shape's z; halfspace: (nx, ny, nz, offset),
        the solid ``n . x <= offset`` in the shape's frame; mesh: (sx, sy, sz) scale.
    xyz : (3,) position [m] of the shape's frame in the robot's base (world) frame
    rotation : (3, 3) rotation matrix of the shape's frame
    mesh : str or None
        Mesh file (absolute path) for ``shape='mesh'``.
    where : str
        Where it was defined (file and line), for messages.
    """

    name: str
    shape: str
    size: tuple
    xyz: tuple = (0.0, 0.0, 0.0)
    rotation: Any = field(default_factory=lambda: np.eye(3))
    mesh: str | None = None
    where: str = ""

    # ------------------------------------------------------------------ constructors
    @classmethod
    def box(cls, name, size, xyz=(0, 0, 0), rpy=None, quat=None) -> "Obstacle":
        """A box of full side lengths ``size`` (x, y, z) [m] centred at ``xyz``."""
        return cls.from_dict({"name": name, "box": list(size), "xyz": list(xyz),
                              **_rot(rpy, quat)})

    @classmethod
    def sphere(cls, name, radius, xyz=(0, 0, 0)) -> "Obstacle":
        return cls.from_dict({"name": name, "sphere": radius, "xyz": list(xyz)})

    @classmethod
    def cylinder(cls, name, radius, length, xyz=(0, 0, 0), rpy=None, quat=None) -> "Obstacle":
        """A cylinder of ``radius`` and ``length`` [m], axis along its frame's z."""
        return cls.from_dict({"name": name, "cylinder": {"radius": radius, "length": length},
                              "xyz": list(xyz), **_rot(rpy, quat)})

    @classmethod
    def capsule(cls, name, radius, length, xyz=(0, 0, 0), rpy=None, quat=None) -> "Obstacle":
        return cls.from_dict({"name": name, "capsule": {"radius": radius, "length": length},
                              "xyz": list(xyz), **_rot(rpy, quat)})

    @classmethod
    def halfspace(cls, name, normal, offset) -> "Obstacle":
        """The solid ``normal . x <= offset`` (e.g. a floor: normal (0, 0, 1))."""
        return cls.from_dict({"name": name, "halfspace": {"normal": list(normal), "offset": offset}})

    @classmethod
    def from_mesh(cls, name, path, xyz=(0, 0, 0), rpy=None, quat=None, scale=(1, 1, 1)) -> "Obstacle":
        """A mesh file (STL, OBJ, DAE), used through its convex hull."""
        return cls.from_dict({"name": name, "mesh": str(path), "xyz": list(xyz),
                              "scale": list(scale), **_rot(rpy, quat)})

    @classmethod
    def from_dict(cls, entry: dict, where: str = "", base: Path | None = None) -> "Obstacle":
        """An obstacle from one entry of a scene file (see the module docstring).

        Raises
        ------
        InputError
            Unknown keys or shapes, a missing or second shape, bad sizes or poses, a
            mesh that is missing or cannot be read. The message starts with ``where``.
        """
        at = f"{where}: " if where else ""
        if not isinstance(entry, dict):
            raise InputError(f"{at}an obstacle must be a mapping (name, one shape, pose), "
                             f"got {type(entry).__name__}")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{at}every obstacle needs a name (a non-empty string)")
        if any(unicodedata.category(c) in ("Cc", "Cf") for c in name):
            # names are printed in messages, progress and reports: a raw ESC or newline
            # would drive the terminal
            raise InputError(f"{at}obstacle name {name!r} holds control characters; use "
                             "printable characters only")
        at = f"{at}obstacle {name!r}: "
        unknown = sorted(str(k) for k in entry if k not in _KNOWN)
        if unknown:
            raise InputError(f"{at}unknown key(s) {unknown}; a shape is one of "
                             f"{list(SHAPES)} (or 'plane'), a pose is xyz and rpy or quat")
        shapes = [k for k in entry if k in SHAPES or k in _ALIASES]
        if len(shapes) != 1:
            raise InputError(f"{at}needs exactly one shape key of {list(SHAPES)}, "
                             f"got {shapes or 'none'}")
        key = shapes[0]
        shape = _ALIASES.get(key, key)
        spec = entry[key]

        xyz = _vec(entry.get("xyz", [0.0, 0.0, 0.0]), 3, f"{at}xyz [m]")
        if "rpy" in entry and "quat" in entry:
            raise InputError(f"{at}give either rpy or quat, not both")
        if "quat" in entry:
            q = _vec(entry["quat"], 4, f"{at}quat [x, y, z, w]")
            nq = float(np.linalg.norm(q))
            if not abs(nq - 1.0) < 1e-3:
                raise InputError(f"{at}quat [x, y, z, w] must have unit norm, got norm {nq:.6g}")
            R = _quat_matrix(q)
        else:
            R = _rpy_matrix(_vec(entry.get("rpy", [0.0, 0.0, 0.0]), 3, f"{at}rpy [rad]"))

        mesh = None
        if shape == "box":
            size = _vec(spec, 3, f"{at}box [x, y, z] side lengths [m]")
            _positive(size, f"{at}box side lengths [m]")
        elif shape == "sphere":
            r = spec.get("radius") if isinstance(spec, dict) else spec
            size = _vec([r], 1, f"{at}sphere radius [m]")
            _positive(size, f"{at}sphere radius [m]")
        elif shape in ("cylinder", "capsule"):
            if not isinstance(spec, dict) or set(spec) != {"radius", "length"}:
                raise InputError(f"{at}{shape} needs {{radius: R, length: L}} [m], got {spec!r}")
            size = _vec([spec["radius"], spec["length"]], 2, f"{at}{shape} radius and length [m]")
            _positive(size, f"{at}{shape} radius and length [m]")
        elif shape == "halfspace":
            if not isinstance(spec, dict) or set(spec) != {"normal", "offset"}:
                raise InputError(f"{at}{key} needs {{normal: [nx, ny, nz], offset: d}} "
                                 f"(the solid n . x <= d), got {spec!r}")
            n = _vec(spec["normal"], 3, f"{at}{key} normal")
            nn = float(np.linalg.norm(n))
            if nn == 0:
                raise InputError(f"{at}{key} normal must be non-zero")
            d = _vec([spec["offset"]], 1, f"{at}{key} offset [m]")
            size = tuple(np.concatenate((n / nn, d / nn)))
        else:  # mesh
            if not isinstance(spec, str) or not spec:
                raise InputError(f"{at}mesh must be a file path (STL, OBJ or DAE), got {spec!r}")
            p = Path(spec)
            if not p.is_absolute() and base is not None:
                p = base / p
            if not p.is_file():
                raise InputError(f"{at}mesh file not found: {str(p)!r}")
            size = _vec(entry.get("scale", [1.0, 1.0, 1.0]), 3, f"{at}scale")
            _positive(size, f"{at}scale")
            mesh = str(p.resolve())
        if "scale" in entry and shape != "mesh":
            raise InputError(f"{at}scale applies to meshes only")
        if "xyz" not in entry and shape != "halfspace":
            raise InputError(f"{at}xyz [m] is missing: give the position of the shape's "
                             "centre in the robot's base frame, e.g. xyz: [0.5, 0, 0.2]")
        obs = cls(name=name, shape=shape, size=tuple(float(s) for s in size),
                  xyz=tuple(float(x) for x in xyz), rotation=R, mesh=mesh, where=where)
        if mesh is not None:
            obs.geometry()  # read it now: an unreadable mesh is bad input, not a solve failure
        return obs

    # ------------------------------------------------------------------ geometry
    def geometry(self):
        """The coal collision geometry (meshes: the convex hull of the vertices)."""
        import coal

        s = self.size
        if self.shape == "box":
            return coal.Box(*s)
        if self.shape == "sphere":
            return coal.Sphere(s[0])
        if self.shape == "cylinder":
            return coal.Cylinder(s[0], s[1])
        if self.shape == "capsule":
            return coal.Capsule(s[0], s[1])
        if self.shape == "halfspace":
            return coal.Halfspace(np.array(s[:3]), s[3])
        cached = _MESH_CACHE.get((self.mesh, s))
        if cached is not None:
            return cached
        try:
            bvh = coal.MeshLoader().load(self.mesh, np.array(s))
            nv = bvh.num_vertices
            if nv < 4:
                raise ValueError(f"{nv} vertices")
            bvh.buildConvexHull(True, "Qt")
            hull = bvh.convex
        except Exception as exc:  # coal raises RuntimeError / ValueError on bad files
            text = str(exc)
            if "message:" in text:  # coal's messages start with its own source location
                text = text.split("message:", 1)[1]
            text = " ".join(text.split())[:200]
            raise InputError(
                f"{self.where + ': ' if self.where else ''}obstacle {self.name!r}: cannot read "
                f"the mesh {self.mesh!r} ({text}); give a valid STL, OBJ or DAE file"
            ) from None
        _MESH_CACHE[(self.mesh, s)] = hull
        return hull

    def placement(self):
        """The shape's pose as a ``pinocchio.SE3``."""
        import pinocchio as pin

        return pin.SE3(np.array(self.rotation, float), np.array(self.xyz, float))

    def to_dict(self) -> dict:
        """The file entry (pose as xyz + quat)."""
        import pinocchio as pin

        quat = pin.Quaternion(np.array(self.rotation, float)).coeffs().tolist()  # x y z w
        d: dict = {"name": self.name}
        s = list(self.size)
        if self.shape == "box":
            d["box"] = s
        elif self.shape == "sphere":
            d["sphere"] = s[0]
        elif self.shape in ("cylinder", "capsule"):
            d[self.shape] = {"radius": s[0], "length": s[1]}
        elif self.shape == "halfspace":
            d["halfspace"] = {"normal": s[:3], "offset": s[3]}
            return d
        else:
            d["mesh"] = self.mesh
            d["scale"] = s
        d["xyz"] = list(self.xyz)
        d["quat"] = quat
        return d

    def bounding_radius(self) -> float:
        """Radius of a sphere about ``xyz`` holding the shape [m] (inf for a halfspace)."""
        s = self.size
        if self.shape == "box":
            return 0.5 * float(np.linalg.norm(s))
        if self.shape == "sphere":
            return s[0]
        if self.shape == "cylinder":
            return float(np.hypot(s[0], 0.5 * s[1]))
        if self.shape == "capsule":
            return s[0] + 0.5 * s[1]
        if self.shape == "halfspace":
            return math.inf
        pts = np.asarray(self.geometry().points(), float)
        return float(np.linalg.norm(pts, axis=1).max())


_MESH_CACHE: dict = {}


def _rot(rpy, quat) -> dict:
    out = {}
    if rpy is not None:
        out["rpy"] = list(rpy)
    if quat is not None:
        out["quat"] = list(quat)
    return out


def _real(x) -> bool:
    """A real number as YAML, JSON or numpy give one: not a bool, not a string."""
    return (isinstance(x, (int, float, np.integer, np.floating))
            and not isinstance(x, (bool, np.bool_)))


def _vec(value, n, what) -> np.ndarray:
    if isinstance(value, (str, bytes, dict)) or value is None:
        raise InputError(f"{what} must be {n} number(s), got {value!r:.80}")
    if isinstance(value, (list, tuple)) and not all(_real(x) for x in value):
        raise InputError(f"{what} must be {n} number(s) (not true/false nor quoted), got {value!r:.80}")
    if isinstance(value, np.ndarray) and value.dtype.kind not in "iuf":
        raise InputError(f"{what} must be {n} number(s), got an array of {value.dtype}")
    try:
        a = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {n} number(s), got {value!r}") from None
    if a.size != n or isinstance(value, bool) or not np.all(np.isfinite(a)):
        raise InputError(f"{what} must be {n} finite number(s), got {value!r:.80}")
    if np.any(np.abs(a) > MAX_MAGNITUDE):
        raise InputError(f"{what}: {value!r:.80} is beyond the {MAX_MAGNITUDE:g} cap on a "
                         "scene's numbers (a cell is metres across); give the real value")
    return a


def _positive(a, what) -> None:
    if not np.all(a > 0):
        raise InputError(f"{what} must be > 0, got {a.tolist()}")


class Scene:
    """Fixed obstacles in the robot's base frame.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        Names must be unique.
    source : str
        Where the scene came from (a file path, or ``"python"``).
    """

    def __init__(self, obstacles: Sequence[Obstacle] = (), source: str = "python") -> None:
        obs = tuple(obstacles)
        _check_count(len(obs), source)
        seen: dict[str, str] = {}
        for o in obs:
            if not isinstance(o, Obstacle):
                raise InputError(f"a Scene holds tocopt.problem.scene.Obstacle objects, got {type(o).__name__}")
            if o.name in seen:
                raise InputError(f"{o.where or source}: obstacle name {o.name!r} is used twice "
                                 f"(first at {seen[o.name] or 'an earlier entry'}); names must be unique")
            seen[o.name] = o.where
        self.obstacles = obs
        self.source = source

    def __len__(self) -> int:
        return len(self.obstacles)

    def __iter__(self):
        return iter(self.obstacles)

    def __getitem__(self, name: str) -> Obstacle:
        for o in self.obstacles:
            if o.name == name:
                return o
        raise KeyError(name)

    def __repr__(self) -> str:
        return f"Scene({', '.join(f'{o.name}: {o.shape}' for o in self.obstacles)})"

    def to_dict(self) -> dict:
        return {"obstacles": [o.to_dict() for o in self.obstacles]}

    @classmethod
    def from_dict(cls, data: dict, source: str = "python") -> "Scene":
        """From ``{"obstacles": [entry, ...]}`` (see the module docstring)."""
        entries = _entries(data, source)
        return cls([Obstacle.from_dict(e, f"{source} entry {i + 1}") for i, e in enumerate(entries)],
                   source)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> "Scene":
        """Read a scene from a ``.yaml``/``.yml`` or ``.json`` file.

        Raises
        ------
        InputError
            Missing, too large or malformed file; YAML aliases; bad entries (the message
            names the line for YAML, the entry number for JSON).
        """
        p = Path(path)
        if not p.is_file():
            raise InputError(f"scene file not found: {str(p)!r} (give a .yaml or .json file)")
        size = p.stat().st_size
        if size > MAX_FILE_BYTES:
            raise InputError(f"{p}: scene file of {size} bytes is above the {MAX_FILE_BYTES} byte cap")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(f"{p}: cannot read the scene file ({exc})") from None
        base = p.resolve().parent
        if p.suffix.lower() == ".json":
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                raise InputError(f"{p}:{exc.lineno}: not valid JSON ({exc.msg})") from None
            except (RecursionError, ValueError) as exc:
                raise InputError(f"{p}: not a scene file: {_parse_limit(exc)}") from None
            entries = _entries(data, str(p))
            return cls([Obstacle.from_dict(e, f"{p} entry {i + 1}", base)
                        for i, e in enumerate(entries)], str(p))
        if p.suffix.lower() not in (".yaml", ".yml"):
            raise InputError(f"{p}: a scene file ends in .yaml, .yml or .json")
        return cls(_read_yaml(text, p, base), str(p))


def _entries(data, source) -> list:
    if not isinstance(data, dict) or "obstacles" not in data:
        raise InputError(f"{source}: a scene is a mapping with the key 'obstacles' (a list)")
    extra = sorted(str(k) for k in data if k != "obstacles")
    if extra:
        raise InputError(f"{source}: unknown top-level key(s) {extra}; only 'obstacles' is read")
    entries = data["obstacles"]
    if entries is None or entries == []:
        # an empty scene has no clearance row: the whole solve would run, then its
        # clearance report fail
        raise InputError(f"{source}: 'obstacles' is empty; list at least one obstacle, or "
                         "leave out the scene")
    if not isinstance(entries, list):
        raise InputError(f"{source}: 'obstacles' must be a list of entries")
    _check_count(len(entries), source)
    return entries


def _check_count(count: int, source: str) -> None:
    if count > MAX_OBSTACLES:
        raise InputError(
            f"{source}: {count} obstacles, above the cap of {MAX_OBSTACLES}: setting up the "
            "clearance rows takes time growing with the square of the count (2000 "
            "obstacles: 14 s) and each obstacle adds a distance row per robot body to "
            "every substep; merge small obstacles into boxes or meshes"
        )


def _parse_limit(exc: BaseException) -> str:
    """The message for a file past the parser's own limits (nesting, digits)."""
    if isinstance(exc, RecursionError):
        return "nesting too deep (a scene is a list of flat entries)"
    return " ".join(str(exc).split())[:200]


def _read_yaml(text: str, p: Path, base: Path) -> list[Obstacle]:
    import yaml

    class _Loader(yaml.SafeLoader):
        """safe_load's loader, refusing aliases (they make small files expand without bound)."""

        def compose_node(self, parent, index):
            if self.check_event(yaml.AliasEvent):
                ev = self.peek_event()
                raise InputError(f"{p}:{ev.start_mark.line + 1}: YAML aliases (*{ev.anchor}) "
                                 "are not accepted in scene files; write the values out")
            return super().compose_node(parent, index)

    # YAML 1.1 (PyYAML) reads a plain 1e-3 or 1e5 as a string; YAML 1.2 and JSON read a
    # number. Read them as numbers, so that strings ('0.1', quoted) can be refused.
    _Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
        list("-+0123456789"))

    try:
        loader = _Loader(text)
        try:
            root = loader.get_single_node()
            if root is None:
                raise InputError(f"{p}: the scene file is empty; it needs 'obstacles:'")
            data = loader.construct_document(root)
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = f":{mark.line + 1}" if mark is not None else ""
        raise InputError(f"{p}{line}: not valid YAML ({getattr(exc, 'problem', None) or exc})") from None
    except InputError:
        raise
    except (RecursionError, ValueError) as exc:
        raise InputError(f"{p}: not a scene file: {_parse_limit(exc)}") from None
    entries = _entries(data, str(p))
    # the line of each entry, from the composed node tree
    seq = next(v for k, v in root.value if k.value == "obstacles")
    lines = [n.start_mark.line + 1 for n in seq.value] if isinstance(seq, yaml.SequenceNode) else []
    return [Obstacle.from_dict(e, f"{p}:{lines[i] if i < len(lines) else '?'}", base)
            for i, e in enumerate(entries)]
