"""What a ``ROBOT`` argument means: a robot's name, or the path of a URDF file.

A bare word (``ur5``, ``mk2``) is a name, even where a file or a folder of that name
sits in the working directory; an argument is a path only when it looks like one: it
contains a path separator or ends in ``.urdf``. So ``./ur5`` is the folder, ``ur5`` the
arm, and a URDF without the extension is given as ``./robot.xml``.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["looks_like_path", "not_found_message"]

#: How the messages state the rule.
PATH_RULE = "a URDF path must end in .urdf or contain /"


def looks_like_path(spec: str) -> bool:
    """Whether the ``ROBOT`` argument ``spec`` is a file path rather than a robot name.

    Parameters
    ----------
    spec : str
        The argument as typed.

    Returns
    -------
    bool
        True if it contains ``/`` (or the platform's other separator, ``\\`` on Windows)
        or ends in ``.urdf`` (in any case).
    """
    separators = {"/", os.sep, os.altsep} - {None}
    return spec.lower().endswith(".urdf") or any(s in spec for s in separators)


def not_found_message(spec: str, known: list[str]) -> str:
    """The error for a ``ROBOT`` argument that names no robot and no URDF file.

    Parameters
    ----------
    spec : str
        The argument as typed.
    known : list of str
        The robot names that are accepted.

    Returns
    -------
    str
        For a path: which file was looked for and that it was taken as a path. For a
        name: the known names and the path rule, plus the ``./`` spelling when a file
        or folder of that name is in the working directory.
    """
    if looks_like_path(spec):
        path = Path(spec)
        if path.is_dir():
            return (f"ROBOT {spec!r} is a folder; give a .urdf file in it, or a robot name "
                    f"({', '.join(known)})")
        return (f"URDF file not found: {spec!r} (taken as a path, as it contains a path "
                f"separator or ends in .urdf; robot names are {', '.join(known)})")
    message = f"no robot named {spec!r} (known: {', '.join(known)}); {PATH_RULE}"
    here = Path(spec)
    if here.is_dir():
        message += f"; {spec!r} here is a folder: give the .urdf file in it"
    elif here.exists():
        message += f"; to read the file {spec!r} here, write ./{spec}"
    return message
