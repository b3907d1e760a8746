"""Scripts that start worker processes: the ``if __name__ == "__main__":`` guard.

An embedded cluster starts its worker processes with multiprocessing's ``spawn``: each
new process imports the main script again (as ``__mp_main__``) to find what the script
defines. A script that calls :func:`tocopt.solve_many` at its top level, outside the
guard, would start a cluster again in each worker, and Dask stops with ``Nanny failed to
start``. :func:`check_script_guard` finds that case before any worker starts.
"""

from __future__ import annotations

import ast
import inspect
import sys
from pathlib import Path
from types import FrameType

from tocopt.errors import InputError

__all__ = ["check_script_guard", "guarded"]


def _is_guard(test: ast.expr) -> bool:
    """``__name__ == "__main__"`` (either way round)."""
    if not (isinstance(test, ast.Compare) and len(test.ops) == 1
            and isinstance(test.ops[0], ast.Eq)):
        return False
    sides = [test.left, test.comparators[0]]
    names = [s for s in sides if isinstance(s, ast.Name) and s.id == "__name__"]
    mains = [s for s in sides if isinstance(s, ast.Constant) and s.value == "__main__"]
    return len(names) == 1 and len(mains) == 1


def guarded(source: str, line: int) -> bool:
    """Whether line ``line`` (1-based) of a module's ``source`` runs only under an
    ``if __name__ == "__main__":`` guard (in that ``if``'s body, at any depth of
    compound statements). Code that cannot be parsed counts as guarded (nothing to
    say about it)."""
    try:
        tree = ast.parse(source)
    except (SyntaxError, ValueError):
        return True

    def inside(body: list[ast.stmt]) -> bool | None:
        for stmt in body:
            end = getattr(stmt, "end_lineno", stmt.lineno)
            if not stmt.lineno <= line <= end:
                continue
            if isinstance(stmt, ast.If) and _is_guard(stmt.test):
                if any(s.lineno <= line <= getattr(s, "end_lineno", s.lineno) for s in stmt.body):
                    return True
            for name in ("body", "orelse", "finalbody", "handlers"):
                found = inside(getattr(stmt, name, []) or [])
                if found:
                    return True
            return False
        return None

    return bool(inside(tree.body))


def _main_module_frame() -> FrameType | None:
    """The frame of the main script's module-level code on this thread's stack."""
    main = sys.modules.get("__main__")
    frame = inspect.currentframe()
    while frame is not None:
        if frame.f_code.co_name == "<module>" and main is not None and frame.f_globals is vars(main):
            return frame
        frame = frame.f_back
    return None


def check_script_guard(what: str) -> None:
    """Raise :class:`tocopt.InputError` if ``what`` (e.g. ``solve_many``) is being called
    from the main script's top level outside an ``if __name__ == "__main__":`` guard, in
    a script that the worker processes would import again.

    Nothing is checked for code without a script file (an interactive session, a
    notebook, ``python -c``), for ``python -m pkg`` of a package's ``__main__`` (which
    multiprocessing does not import again), or when called from another thread.
    """
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    spec = getattr(main, "__spec__", None)
    if path is None or (spec is not None and (spec.name == "__main__"
                                              or spec.name.endswith(".__main__"))):
        return
    frame = _main_module_frame()
    if frame is None:
        return
    try:
        source = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return
    if guarded(source, frame.f_lineno):
        return
    raise InputError(
        f"{what} is called at the top level of {path} (line {frame.f_lineno}), outside an "
        "`if __name__ == \"__main__\":` guard. Its worker processes import the script "
        "again, and would each start the run again; put the call under the guard "
        "(`if __name__ == \"__main__\": main()`)")
