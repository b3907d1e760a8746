"""Atomic file writing: all of a file, or nothing (a leaf module: it imports no tocopt code).

The data go to a temporary file in the target's folder, which is flushed, ``fsync``-ed and
renamed over the target with :func:`os.replace`. An exception part-way (``KeyboardInterrupt``
and the signals the command line turns into it included) leaves the target as it was
(absent, or the previous version) and no temporary file behind.
"""

from __future__ import annotations

import os
import signal
import tempfile
from pathlib import Path
from typing import IO, Any, Callable

__all__ = ["atomic_write"]

_STOP = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


def _block_stop_signals():
    """Hold SIGINT, SIGTERM and SIGHUP (delivered when unblocked); None where that is not
    possible."""
    try:
        return signal.pthread_sigmask(signal.SIG_BLOCK, _STOP)
    except (AttributeError, OSError, ValueError):  # pragma: no cover - not POSIX
        return None


def _unblock(previous) -> None:
    if previous is not None:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _file_mode() -> int:
    """Permissions a plainly created file would get (0o666 minus the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write(path: str | os.PathLike, write: Callable[[IO], Any], *, binary: bool = False) -> Path:
    """Write a file atomically: all of it, or nothing.

    Parameters
    ----------
    path : str or PathLike
        The target. Its folder is created if missing.
    write : callable(file object)
        Writes the content into the open temporary file.
    binary : bool
        Open the temporary file in binary mode (for images) instead of UTF-8 text.

    Returns
    -------
    Path
        The target path.

    Notes
    -----
    The temporary file ``.NAME.XXXX.tmp`` sits in the target's folder (so that
    :func:`os.replace` is a rename on one file system); it is flushed and ``fsync``-ed
    before the rename, and removed if anything (``KeyboardInterrupt`` included) is raised.
    """
    target = Path(path)
    folder = target.parent
    folder.mkdir(parents=True, exist_ok=True)
    # a signal handler that raises (the command line's SIGINT/SIGTERM/SIGHUP) must not
    # land between the temporary file's creation and the `try` that removes it
    blocked = _block_stop_signals()
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".tmp")
    except BaseException:
        _unblock(blocked)
        raise
    try:
        _unblock(blocked)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": ""})) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _file_mode())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    return target
