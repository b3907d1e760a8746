"""What the independent method reaches from one start: each IPOPT start of a
``reference.json`` alone, against the best-known t_f of that file.

``make_reference.py`` runs IPOPT from four starts on every problem and keeps the best.
This prints, for each start, on how many problems that start alone ended within 0.1 % of
the kept t_f (a run that did not succeed counts as a miss), and the iterations it took
(median, 90th percentile, largest). A problem's first run from each start counts: on the
costly problems that is the coarse-RK4 run, whose t_f is within about 1e-5 of the fine
re-solve's.

    python benchmarks/suite/reference_starts.py [--holdout | --set DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from suite import add_set_options, problem_set  # noqa: E402

WITHIN = 1e-3  # the suite's "within 0.1 %"


def start_table(problems: dict) -> dict[str, dict]:
    """``{start: {"within": k, "problems": n, "iterations": [...]}}`` over the problems of
    a reference file (its ``"problems"`` mapping), in the order the starts first appear."""
    table: dict[str, dict] = {}
    for entry in problems.values():
        best, seen = float(entry["t_final"]), set()
        for run in entry["runs"]:
            start = run["start"].split(" (")[0]  # "simulated (M = 33)": the fine re-solve
            if start in seen:
                continue
            seen.add(start)
            row = table.setdefault(start, {"within": 0, "problems": 0, "iterations": []})
            row["problems"] += 1
            row["iterations"].append(int(run["iterations"]))
            if run["success"] and float(run["t_final"]) <= best * (1.0 + WITHIN):
                row["within"] += 1
    return table


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_options(ap)
    args = ap.parse_args()
    _, reference = problem_set(args.holdout, args.set)
    problems = json.loads(Path(reference).read_text())["problems"]
    print(f"{reference}: {len(problems)} problems")
    for start, row in start_table(problems).items():
        its = np.array(row["iterations"])
        print(f"  {start:13s} within 0.1 % {row['within']:3d}/{row['problems']}   iterations "
              f"median {np.median(its):.0f}, 90th pct {np.percentile(its, 90):.0f}, max {its.max()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
