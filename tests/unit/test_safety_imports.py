"""Layering: the core never imports the viewer, the plots or the command line, and the
tocopt modules import each other without cycles."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from fixtures import ROOT

SRC = ROOT / "src" / "tocopt"

CORE = [
    "tocopt",
    "tocopt.io.atomic",
    "tocopt.errors",
    "tocopt.model.robot",
    "tocopt.model.dynamics",
    "tocopt.model.integration",
    "tocopt.problem.time_optimal",
    "tocopt.solver.steps",
    "tocopt.solver.settings",
    "tocopt.solver.entry",
    "tocopt.solver.solution",
    "tocopt.io.reading",
    "tocopt.io.writing",
    "tocopt.batch",
    "tocopt.multistart.starts",
    "tocopt.problem.scene",
    "tocopt.problem.constraints",
    "tocopt.problem.paper_cases",
]

FORBIDDEN = ("tocopt.viz", "matplotlib", "tocopt.cli", "meshcat")

# the two layers above the core: everything else under src/tocopt is core
UPPER = ("tocopt.viz", "tocopt.cli")



@pytest.mark.parametrize("module", CORE)
def test_core_module_imports_no_viewer_plots_or_cli(module):
    code = (
        "import importlib, json, sys; importlib.import_module(%r); "
        "print(json.dumps(sorted(k for k in sys.modules if k.startswith(%r))))" % (module, FORBIDDEN)
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_replay_module_imports_no_plotting_stack():
    code = ("import sys, tocopt.viz.meshcat_replay, tocopt.viz.outputs, tocopt.cli; "
            "print(sorted(k for k in sys.modules if k.startswith('matplotlib')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_viewer_package_still_offers_its_names():
    import tocopt.viz

    for name in tocopt.viz.__all__:
        assert callable(getattr(tocopt.viz, name))


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(current: str, is_package: bool, node: ast.ImportFrom, known: set[str]) -> list[str]:
    if node.level:
        base = current.split(".")
        if not is_package:
            base = base[:-1]
        base = base[: len(base) - (node.level - 1)]
        mod = ".".join(base + ([node.module] if node.module else []))
    else:
        mod = node.module or ""
    # `from . import solve` / `from .viz import plots`: the names may be submodules; a
    # name that is a submodule is an edge to it alone (every submodule's import of its
    # own package is implicit, and not a cycle of the code's making)
    subs = [f"{mod}.{a.name}" for a in node.names]
    if node.module is None and all(s in known for s in subs):
        return subs
    return [mod] + subs


def _imports(path: Path, known: set[str], *, outside: bool = False) -> set[str]:
    """The tocopt modules ``path`` imports anywhere in it (also inside functions); with
    ``outside``, every imported name, third-party ones included."""
    name = _module_name(path)
    is_package = path.name == "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"))
    edges: set[str] = set()

    def visit(node, cls=None, func=None):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                visit(child, child.name, func)
                continue
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, cls, child.name)
                continue
            if (isinstance(child, ast.If) and isinstance(child.test, ast.Name)
                    and child.test.id == "TYPE_CHECKING"):
                continue  # annotations only: never imported at run time
            if isinstance(child, ast.Import):
                edges.update(a.name for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                edges.update(_resolve(name, is_package, child, known))
            visit(child, cls, func)

    visit(tree)
    if outside:
        return {e for e in edges if e != name}
    return {e for e in edges if e in known and e != name}


def _is_upper(name: str) -> bool:
    return any(name == u or name.startswith(u + ".") for u in UPPER)


def test_no_core_module_imports_the_viewer_or_cli_even_inside_a_function():
    files = sorted(SRC.rglob("*.py"))
    known = {_module_name(p) for p in files}
    core = [p for p in files if not _is_upper(_module_name(p))]
    assert len(core) > 20 and SRC / "solver" / "solution.py" in core and SRC / "io" / "reading.py" in core
    bad = {_module_name(p): sorted(e for e in _imports(p, known, outside=True)
                                   if any(e == f or e.startswith(f + ".") for f in FORBIDDEN))
           for p in core}
    assert {k: v for k, v in bad.items() if v} == {}


def test_no_import_cycles_even_through_function_level_imports():
    files = sorted(SRC.rglob("*.py"))
    known = {_module_name(p) for p in files}
    graph = {_module_name(p): _imports(p, known) for p in files}
    state: dict[str, int] = {}
    cycle: list[str] = []

    def dfs(u, stack):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                cycle.extend(stack[stack.index(v):] + [v])
                return True
            if state.get(v) is None and dfs(v, stack):
                return True
        stack.pop()
        state[u] = 2
        return False

    for u in sorted(graph):
        if state.get(u) is None and dfs(u, []):
            break
    assert cycle == [], " -> ".join(cycle)


def test_atomic_writing_is_a_leaf_and_io_keeps_its_names():
    known = {_module_name(p) for p in SRC.rglob("*.py")}
    assert _imports(SRC / "io" / "atomic.py", known) == set()
    import tocopt.io.writing
    import tocopt.viz
    from tocopt.io.atomic import atomic_write
    from tocopt.viz.outputs import write_outputs

    assert tocopt.io.writing.atomic_write is atomic_write
    assert tocopt.viz.write_outputs is write_outputs
