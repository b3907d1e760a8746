"""The robots tocopt knows by name: the URDFs it ships, and the arms of example-robot-data.

- ``ROBOTS``: the mesh-free URDFs of the paper's cases (``mk2``, ``two_link``). Their source
  is the top-level ``robots/`` folder of the repository; a wheel ships them inside the
  package as ``tocopt/robots/`` (the build step in ``setup.py``), found through
  :mod:`importlib.resources`.
- ``EXAMPLE_ROBOTS``: the arms of the ``example-robot-data`` package (``ur3``, ``ur5``,
  ``ur10``, ``panda``), read from the folder its wheel installs, with the SRDF it ships
  beside each URDF (its collision pairs to ignore).
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.metadata
from importlib import resources
from pathlib import Path

from tocopt.errors import InputError

__all__ = ["ROBOTS", "ROBOTS_DIR", "robot_file", "EXAMPLE_ROBOTS", "example_robot_data_root",
           "example_srdf"]

#: The URDFs tocopt ships, by short name. They are mesh-free (cylinders and boxes), so
#: they need no ``package://`` folders.
ROBOTS: dict[str, str] = {"mk2": "mk2.urdf", "two_link": "two_link.urdf"}

# Pinocchio reads URDFs by file name. A package installed from a wheel or a checkout is
# a folder on disk and its resources are plain files; only an import from a zip archive
# needs them extracted, kept until exit.
_extracted = contextlib.ExitStack()
atexit.register(_extracted.close)


def _source_robots() -> Path | None:
    """The top-level ``robots/`` folder of a source checkout (``src/tocopt`` beside it), or
    None when tocopt runs from an installed wheel."""
    package = resources.files("tocopt")
    if isinstance(package, Path) and package.parent.name == "src":
        folder = package.parent.parent / "robots"
        if folder.is_dir():
            return folder
    return None


def robot_file(name: str) -> Path:
    """The path of a URDF shipped with tocopt: ``tocopt/robots/`` inside an installed
    package, the top-level ``robots/`` folder in a source checkout.

    Parameters
    ----------
    name : str
        A key of :data:`ROBOTS` (``"mk2"``, ``"two_link"``) or a file name in it
        (``"mk2.urdf"``).

    Raises
    ------
    InputError
        No such robot ships with tocopt.
    """
    file = ROBOTS.get(name, name)
    if file not in ROBOTS.values():
        raise InputError(
            f"no robot {name!r} ships with tocopt; choose one of {sorted(ROBOTS)}"
        )
    resource = resources.files("tocopt").joinpath("robots", file)
    if not resource.is_file():
        source = _source_robots()
        if source is not None:
            return source / file
    if isinstance(resource, Path):
        return resource
    return _extracted.enter_context(resources.as_file(resource))  # pragma: no cover - zip imports


#: The folder of the shipped URDFs (see :func:`robot_file`).
ROBOTS_DIR = robot_file("mk2").parent


# name -> (package folder, URDF inside it, joints to lock at their neutral value)
EXAMPLE_ROBOTS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "ur3": ("ur_description", "urdf/ur3_robot.urdf", ()),
    "ur5": ("ur_description", "urdf/ur5_robot.urdf", ()),
    "ur10": ("ur_description", "urdf/ur10_robot.urdf", ()),
    "panda": (
        "panda_description",
        "urdf/panda.urdf",
        ("panda_finger_joint1", "panda_finger_joint2"),
    ),
}


def example_robot_data_root() -> Path:
    """The ``robots`` folder that the ``example-robot-data`` wheel installs."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        raise InputError(
            "example-robot-data is not installed: `pip install example-robot-data`"
        ) from None
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not root.is_dir():  # pragma: no cover - depends on the wheel's layout
        raise InputError(f"example-robot-data's robots folder is missing: {root}")
    return root


def example_srdf(robot) -> str | None:
    """The SRDF example-robot-data ships next to an example robot's URDF, or None."""
    src = str(getattr(robot, "source", ""))
    if not src.startswith("example-robot-data:") or not robot.urdf_path:
        return None
    urdf = Path(robot.urdf_path)
    cand = urdf.parent.parent / "srdf" / (urdf.stem.replace("_robot", "") + ".srdf")
    return str(cand) if cand.is_file() else None
