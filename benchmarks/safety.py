"""What the safety checks cost, and what they save.

- URDF pre-parse (tocopt's own streaming pass over the XML, ``tocopt.model.urdf_checks.check_urdf``):
  seconds per size of a generated serial chain, the joint cap lifted so that the whole
  file is read; linear means the time per MB stays flat.
- replay.html: seconds to write the MK2 page and its size, now (no server) and, with
  ``--before PATH`` (a tocopt source tree such as a checkout of an older commit's
  ``src``), with that code in a subprocess.

    python benchmarks/safety.py [--before /path/to/old/src]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def chain_urdf(path: Path, joints: int) -> Path:
    link = ('<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/>'
            '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>')
    parts = ['<robot name="chain">', link.format(i=0)]
    for i in range(1, joints + 1):
        parts.append(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                     '<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>'
                     '<limit effort="10" lower="-1" upper="1" velocity="1"/><dynamics damping="0.1"/></joint>')
        parts.append(link.format(i=i))
    parts.append("</robot>")
    path.write_text("\n".join(parts))
    return path


def preparse(sizes=(4000, 16000, 64000), comments=(2, 8, 32)) -> None:
    import tocopt.model.urdf_checks as urdf_checks

    urdf_checks.MAX_JOINTS = 10**9  # read the whole file
    print("URDF pre-parse (best of 2):")
    with tempfile.TemporaryDirectory() as tmp:
        for joints in sizes:
            path = chain_urdf(Path(tmp) / f"c{joints}.urdf", joints)
            mb = path.stat().st_size / 1e6
            best = min(_timed(urdf_checks.check_urdf, path) for _ in range(2))
            print(f"  {joints:6d} joints, {mb:6.1f} MB: {best:6.3f} s, {best / mb * 1e3:6.1f} ms/MB")
        # one huge token (a comment): fed in small fixed chunks, expat's rescans were quadratic
        arm = (ROOT / "src" / "tocopt" / "robots" / "two_link.urdf").read_text()
        for mb in comments:
            path = Path(tmp) / f"comment{mb}.urdf"
            path.write_text(arm.replace('<robot name="two_link">', '<robot name="two_link"><!--' + "x" * (mb * 10**6) + "-->"))
            best = min(_timed(urdf_checks.check_urdf, path) for _ in range(2))
            print(f"  a {mb:3d} MB comment: {best:6.3f} s, {best / mb * 1e3:6.1f} ms/MB")


def _timed(f, *args) -> float:
    t = time.perf_counter()
    f(*args)
    return time.perf_counter() - t


PAGE = """
import sys, time, numpy as np, tocopt
robot = tocopt.Robot.from_urdf({urdf!r})
sol = tocopt.load({result!r})
from tocopt.viz.meshcat_replay import to_html
times = []
for _ in range(3):
    t = time.perf_counter(); p = to_html(sol, {page!r}); times.append(time.perf_counter() - t)
print(min(times), p.stat().st_size)
"""


def page(src: str | None, label: str, result: str) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        code = PAGE.format(urdf=str(ROOT / "src" / "tocopt" / "robots" / "mk2.urdf"), result=result, page=str(Path(tmp) / "p.html"))
        env = dict(os.environ, PYTHONPATH=src or str(ROOT / "src"))
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
        t, size = out.stdout.split()
        print(f"  {label}: {float(t):.3f} s (best of 3), {int(size) / 1e6:.2f} MB")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--before", default=None, help="an older tocopt src folder to compare the page with")
    args = parser.parse_args()
    preparse()
    sys.path.insert(0, str(ROOT / "src"))
    import tocopt

    robot = tocopt.Robot.from_urdf(ROOT / "src" / "tocopt" / "robots" / "mk2.urdf")
    problem = tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=20,
                                        dt_bounds=(0.005, 0.25))
    with tempfile.TemporaryDirectory() as tmp:
        result = str(tocopt.solve(problem).save(Path(tmp) / "result.json"))
        print("replay.html of the MK2 result:")
        if args.before:
            page(args.before, "before (meshcat server)", result)
        page(None, "now (no server)", result)


if __name__ == "__main__":
    main()
