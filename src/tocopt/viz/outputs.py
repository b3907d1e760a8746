"""Writing a results folder: result.json, result.csv, the three plots and replay.html.

It belongs to the viewer's side (it draws the plots and the replay page) and sits above
the file format (:mod:`tocopt.io`): the core never imports it. ``tocopt.viz.write_outputs``
is this function.

Safety of the folder:

- ``result.json`` is written first, before the plotting stack is even imported, so that an
  interruption while the plots are drawn still leaves the complete result on disk;
- every file is written atomically (:func:`tocopt.atomic.atomic_write`);
- one writer at a time: the folder is locked (``flock`` on the folder itself, no lock file
  is left behind) while it is written, so two solves into one folder never mix their
  files. :func:`lock_folder` is also what ``tocopt solve`` holds for the whole solve.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import tempfile
import threading
from pathlib import Path
from typing import Callable, Iterator

from ..errors import InputError

__all__ = ["write_outputs", "check_output_folder", "lock_folder", "FolderBusyError"]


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


def write_outputs(solution, out: str | os.PathLike, *, replay: bool = True,
                  checkpoint: Callable[[list[Path]], None] | None = None) -> list[Path]:
    """Write result.json, result.csv, the three plots and replay.html into ``out``.

    ``result.json`` is written first and before the plotting stack is imported, so that
    the result is on disk even if a later file fails or the run is interrupted. Each file
    is written atomically, and the folder is locked while it is written (see
    :func:`lock_folder`).

    Parameters
    ----------
    solution : tocopt.Solution
    out : path
        The folder, created if missing.
    replay : bool
        Also write replay.html (built without starting any server).
    checkpoint : callable, optional
        Called with the files written so far after the plotting stack is imported, before
        each later file and once at the end. An exception it raises stops the writing and
        the files written stay, whole: the command line honours its held stop signals
        there, between files, rather than inside matplotlib's or meshcat's code.

    Returns
    -------
    list of Path
        The files written, result.json first.

    Raises
    ------
    InputError
        ``out`` is a file or not writable.
    """
    from ..io import save, save_csv

    step = checkpoint if checkpoint is not None else (lambda done: None)
    with lock_folder(out) as folder:
        written = [save(solution, folder / "result.json")]
        # late: the plotting (and replay) stack is only needed here, after result.json
        from .plots import save_plots

        if replay:
            from .meshcat_replay import to_html
        step(list(written))
        written.append(save_csv(solution, folder / "result.csv"))
        plots = save_plots(solution, folder,
                           between=lambda done: step(written + list(done.values())))
        written += list(plots.values())
        if replay:
            step(list(written))
            written.append(to_html(solution, folder / "replay.html"))
        step(list(written))
    return written
