"""The default MK2 solve at several git revisions of tocopt, alternated in one run.

Each revision is checked out into a temporary git worktree and timed in its own Python
process (``PYTHONPATH=<worktree>/src``), the revisions taking turns round after round so
that machine load falls on all of them alike. This is how a change's effect on the
headline figure is measured before and after.

Run: ``python benchmarks/revisions.py REV [REV ...] [--rounds 5]``, e.g.
``python benchmarks/revisions.py f709c69 4d90446 19e6cb3 HEAD`` (about a minute).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# one solve in a fresh process; the URDF is the checkout's own
CHILD = r"""
import json, sys, time
import numpy as np
import tocopt
robot = tocopt.Robot.from_urdf(sys.argv[1])
problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=20)
tocopt.solve(problem)  # warm-up: imports, first allocations
t, c = time.perf_counter(), time.process_time()
sol = tocopt.solve(problem)
print(json.dumps({"wall": time.perf_counter() - t, "cpu": time.process_time() - c,
                  "t_f": sol.t_final, "iterations": sol.iterations,
                  "status": sol.status.value}))
"""


def _mk2_urdf(tree: Path) -> Path:
    """The MK2 URDF of a checked-out revision: inside the package since the robots ship
    with it, in the top-level ``robots`` folder before."""
    packaged = tree / "src" / "tocopt" / "robots" / "mk2.urdf"
    return packaged if packaged.is_file() else tree / "robots" / "mk2.urdf"


@contextlib.contextmanager
def checked_out(revisions, prefix="tocopt-revisions-"):
    """Each revision in a temporary detached git worktree: yields {revision: path}, and
    removes the worktrees afterwards."""
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        trees = {}
        try:
            for rev in revisions:
                path = Path(tmp) / rev.replace("/", "_")
                subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-f",
                                str(path), rev], check=True, capture_output=True)
                trees[rev] = path
            yield trees
        finally:
            for path in trees.values():
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(path)], capture_output=True)


def module_at(rev: str, relpath: str, tmp: Path, name: str):
    """The module ``relpath`` (a path in the repository) as it is at git revision ``rev``,
    loaded from its source under the module name ``name`` (its own imports resolve to
    the running checkout's tocopt)."""
    import importlib.util

    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{relpath}"],
                         check=True, capture_output=True, text=True).stdout
    path = Path(tmp) / f"{name}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("revisions", nargs="+", help="git revisions (hashes, tags, HEAD)")
    ap.add_argument("--rounds", type=int, default=5, help="timed solves per revision")
    args = ap.parse_args()
    with checked_out(args.revisions) as trees:
        results = {rev: [] for rev in args.revisions}
        for _ in range(args.rounds):
            for rev, path in trees.items():
                env = dict(os.environ, PYTHONPATH=str(path / "src"))
                out = subprocess.run(
                    [sys.executable, "-c", CHILD, str(_mk2_urdf(path))],
                    env=env, check=True, capture_output=True, text=True,
                )
                results[rev].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"## MK2 default solve (N = 20) by revision, {args.rounds} alternated rounds")
    print(f"{'revision':12s} {'wall [s]':>22s} {'process CPU [s]':>22s} {'t_f [s]':>10s} "
          f"{'iters':>6s}  status")
    first = first_cpu = None
    for rev, runs in results.items():
        walls = [r["wall"] for r in runs]
        cpus = [r["cpu"] for r in runs]
        med, med_cpu = float(np.median(walls)), float(np.median(cpus))
        first = first or med
        first_cpu = first_cpu or med_cpu
        print(f"{rev:12s} {med:8.3f} [{min(walls):.3f}-{max(walls):.3f}] "
              f"{med_cpu:8.3f} [{min(cpus):.3f}-{max(cpus):.3f}] "
              f"{runs[-1]['t_f']:10.6f} {runs[-1]['iterations']:6d}  {runs[-1]['status']}"
              f"   ({med / first:.3f} of the first's wall, {med_cpu / first_cpu:.3f} of its CPU)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
