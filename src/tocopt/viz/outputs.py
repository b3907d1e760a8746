"""Writing a results folder: result.json, result.csv, the three plots and replay.html.

It belongs to the viewer's side (it draws the plots and the replay page) and sits above
the file format (:mod:`tocopt.io.writing`): the core never imports it. ``tocopt.viz.write_outputs``
is this function.

Safety of the folder:

- ``result.json`` is written first, before the plotting stack is even imported, so that an
  interruption while the plots are drawn still leaves the complete result on disk;
- every file is written atomically (:func:`tocopt.io.atomic.atomic_write`);
- one writer at a time: the folder is locked while it is written
  (:func:`tocopt.io.folder_lock.lock_folder`), so two solves into one folder never mix
  their files.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from tocopt.io.folder_lock import lock_folder

__all__ = ["write_outputs"]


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
    from tocopt.io.writing import save, save_csv

    step = checkpoint if checkpoint is not None else (lambda done: None)
    with lock_folder(out) as folder:
        written = [save(solution, folder / "result.json")]
        # late: the plotting (and replay) stack is only needed here, after result.json
        from tocopt.viz.plots import save_plots

        if replay:
            from tocopt.viz.meshcat_replay import to_html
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
