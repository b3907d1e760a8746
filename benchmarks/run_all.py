"""Run every benchmark of tocopt, one after the other, in one command.

    python benchmarks/run_all.py            # about 3 minutes on 2 cores
    python benchmarks/run_all.py --full     # the long versions (paper preset to 300
                                            # iterations, proxsuite's QP at N = 160) and
                                            # the CasADi + IPOPT baseline: about 45 minutes

Each script prints its own tables and describes the machine; this one only runs them
in turn (in separate processes, so that one's memory does not weigh on the next) and
says how long each took. ``ipopt_baseline.py`` (only with ``--full``: compiling its
exact-Hessian C code alone takes gcc ~6 minutes) needs the optional ``bench`` extra
(``pip install -e '.[bench]'``) and says so if CasADi is missing.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="the long versions of each benchmark")
    args = ap.parse_args()
    runs = [
        ["jacobians.py"],
        ["speed.py"] + ([] if args.full else ["--quick"]),
        ["qp.py"] + ([] if args.full else ["--quick"]),
        ["paper.py"] + ([] if args.full else ["--paper-iterations", "60"]),
        # two starts at once against one after another: four moves, or the whole suite
        ["parallel_starts.py"] + ([] if args.full else [
            "--only", "mk2-paper", "two-link-nofriction-01", "ur5-random-01", "planar2-friction-01"]),
    ] + ([["ipopt_baseline.py"]] if args.full else [])
    failed = 0
    for cmd in runs:
        script = HERE / cmd[0]
        if not script.exists():
            print(f"\n=== {cmd[0]}: not present, skipped", flush=True)
            continue
        print(f"\n=== {' '.join(cmd)}", flush=True)
        t = time.perf_counter()
        rc = subprocess.call([sys.executable, str(script), *cmd[1:]])
        print(f"=== {cmd[0]}: exit {rc}, {time.perf_counter() - t:.0f} s", flush=True)
        failed += rc != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
