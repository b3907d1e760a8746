"""One writer at a time into an output folder, and a check that the folder can be written.

The folder itself is locked (``flock`` on its descriptor, so no lock file is left behind)
while a solve or a writer works in it: two solves into one folder never mix their files.
``tocopt solve`` holds the lock for the whole solve; :func:`tocopt.viz.write_outputs` holds
it while it writes.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import tempfile
import threading
from pathlib import Path
from typing import Iterator

from tocopt.errors import InputError

__all__ = ["check_output_folder", "lock_folder", "FolderBusyError"]


class FolderBusyError(InputError):
    """Another process is writing into the output folder."""


def check_output_folder(out: str | os.PathLike) -> Path:
    """Create ``out`` if missing and check that files can be written into it.

    Parameters
    ----------
    out : path

    Returns
    -------
    Path

    Raises
    ------
    InputError
        ``out`` is an existing file, or a folder that cannot be created or written into.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"the output folder {str(out)!r} is an existing file; give a folder (--out DIR)")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}") from None
    try:  # a real write, not os.access: root, ACLs and read-only mounts answer it truly
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise InputError(
            f"the output folder {str(out)!r} is not writable ({exc.strerror or exc}); give "
            "another (--out DIR)"
        ) from None
    return out


# Locks held by this process, by resolved folder: flock locks belong to an open file
# description, so a second flock on a new descriptor of the same folder would wait for
# ourselves. The lock is re-entrant within a process instead.
_held: dict[str, list] = {}
_held_guard = threading.Lock()


@contextlib.contextmanager
def lock_folder(out: str | os.PathLike, *, wait: bool = True) -> Iterator[Path]:
    """Hold an exclusive lock on the folder ``out`` (created if missing).

    Parameters
    ----------
    out : path
    wait : bool
        Wait for another process's lock to be released; with False, raise
        :class:`FolderBusyError` at once.

    Raises
    ------
    FolderBusyError
        ``wait=False`` and another process holds the lock.
    InputError
        The folder cannot be created or written into (see :func:`check_output_folder`).
    """
    out = check_output_folder(out)
    key = str(out.resolve())
    with _held_guard:
        entry = _held.get(key)
        if entry is not None:
            entry[1] += 1
    if entry is not None:
        try:
            yield out
        finally:
            with _held_guard:
                entry[1] -= 1
        return
    fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise FolderBusyError(
                    f"another tocopt process is writing into {str(out)!r}; wait for it or "
                    "give another folder (--out DIR)"
                ) from None
            raise
        entry = [fd, 1]
        with _held_guard:
            _held[key] = entry
        try:
            yield out
        finally:
            with _held_guard:
                entry[1] -= 1
                if entry[1] == 0:
                    del _held[key]
    finally:
        if _held.get(key) is None:
            os.close(fd)  # closing the descriptor releases the lock
