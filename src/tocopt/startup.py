"""The ``tocopt`` command's first seconds: a stop signal while the package is still being
imported (pinocchio, scipy, proxsuite: a second or more) ends the command with one line
and 128 + the signal number, as a stop signal does later, instead of a traceback from
inside an import.

Only the command is guarded (``tocopt ...`` or ``python -m tocopt.cli ...``, told apart by
:func:`started_as_command`): a program that imports tocopt keeps its own handlers.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import Sequence

__all__ = ["started_as_command", "guard", "release"]

_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                 if hasattr(signal, name))
_previous: dict = {}


def started_as_command(argv: Sequence[str]) -> bool:
    """Whether the interpreter's command line ``argv`` (``sys.orig_argv``: the
    interpreter, its options, then the script or ``-m`` module and its arguments) runs
    the ``tocopt`` command: its console script, or ``-m tocopt.cli``."""
    args = list(argv[1:])
    i = 0
    while i < len(args):
        arg = args[i]
        if arg == "-m":
            return i + 1 < len(args) and args[i + 1] in ("tocopt.cli", "tocopt.cli.__main__")
        if arg.startswith("-m"):
            return arg[2:] in ("tocopt.cli", "tocopt.cli.__main__")
        if arg == "-c" or arg.startswith("-c") or arg == "-":
            return False
        if arg in ("-X", "-W", "--check-hash-based-pycs"):
            i += 2  # an option with a separate value
            continue
        if arg.startswith("-"):
            i += 1
            continue
        name = os.path.basename(arg).lower()
        return name in ("tocopt", "tocopt.exe", "tocopt-script.py")
    return False


def _stop(signum, frame):
    sys.stderr.write("tocopt: interrupted while starting; nothing was done\n")
    sys.stderr.flush()
    # SystemExit unwinds the import quietly: no traceback, exit code 128 + the signal
    raise SystemExit(128 + signum)


def guard() -> None:
    """Stop signals end the command quietly until :func:`release`, if this process runs
    the command and the signals still have Python's default handlers."""
    if _previous or not started_as_command(getattr(sys, "orig_argv", sys.argv)):
        return
    for sig in _SIGNALS:
        try:
            old = signal.getsignal(sig)
            if old in (signal.default_int_handler, signal.SIG_DFL):
                _previous[sig] = signal.signal(sig, _stop)
        except (ValueError, OSError):  # pragma: no cover - not the main thread
            pass


def release() -> None:
    """Give the signals back their handlers from before :func:`guard`."""
    for sig, old in _previous.items():
        signal.signal(sig, old)
    _previous.clear()
