"""A fingerprint of the solver's behaviour: 16 solves whose every bit must survive a change
that is meant to change no behaviour (a move of code, a rename, a docs pass).

Each case is solved with the default settings (one with two starts); the fingerprint keeps
the status, the iteration count, t_f and dt to the last bit (``float.hex``) and a SHA-256 of
the controls' bytes. Two fingerprints are equal only if every solve took the same path.

Run: ``python benchmarks/fingerprint.py --out before.json`` on one revision,
``python benchmarks/fingerprint.py --out after.json`` on the other, then
``python benchmarks/fingerprint.py --compare before.json after.json`` (about two minutes a
run). Only tocopt's public API is used.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

import tocopt

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "suite"))
import suite  # noqa: E402  (benchmarks/suite/suite.py: the suite's problems as data)

# fast suite problems of every kind of robot, the paper's MK2 case, and a joint-limited move
CASES = ["mk2-paper", "mk2-n12", "mk2-random-04", "mk2-link5-com-x5", "ur5-random-06",
         "panda-random-02", "chain-05", "chain-07", "chain-10", "two-link-nofriction-03",
         "two-link-nofriction-01", "planar2-nofriction-01", "planar2-friction-03",
         "planar3-friction-01", "limits-mk2-ranges"]
TWO_STARTS = "planar3-nofriction-01"  # the 16th: solved from two starts, one after the other


def _fingerprint(solution: tocopt.Solution) -> dict:
    controls = np.ascontiguousarray(np.asarray(solution.controls, dtype=np.float64))
    return {"status": solution.status.value, "iterations": int(solution.iterations),
            "t_final": float(solution.t_final).hex(), "dt": float(solution.dt).hex(),
            "controls_sha256": hashlib.sha256(controls.tobytes()).hexdigest()}


def run() -> dict:
    entries = {e["id"]: e for e in suite.load_problems()}
    out = {}
    for case in CASES + [TWO_STARTS]:
        _, problem, _, _ = suite.build(entries[case])
        settings = tocopt.SolverSettings(starts=2) if case == TWO_STARTS else None
        sol = tocopt.solve(problem, settings)
        out[case] = _fingerprint(sol)
        print(f"{case:26s} {sol.status.value:10s} {sol.iterations:4d} it  "
              f"t_f = {sol.t_final:.9f} s", flush=True)
    return out


def compare(a: Path, b: Path) -> int:
    one, two = json.loads(Path(a).read_text()), json.loads(Path(b).read_text())
    differ = [k for k in sorted(set(one) | set(two)) if one.get(k) != two.get(k)]
    for k in differ:
        print(f"DIFFERS {k}: {one.get(k)} -> {two.get(k)}")
    print(f"{len(one) - len(differ)} of {len(one)} cases identical")
    return 1 if differ else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="write this revision's fingerprint here (JSON)")
    ap.add_argument("--compare", nargs=2, metavar=("A", "B"), help="compare two fingerprints")
    args = ap.parse_args()
    if args.compare:
        return compare(*args.compare)
    data = run()
    if args.out:
        Path(args.out).write_text(json.dumps(data, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
