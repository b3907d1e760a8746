"""tocopt's solve from the independent method's own start: is the start or the method what
separates tocopt from CasADi + IPOPT on the local optima?

``reference_starts.py`` shows that IPOPT's ``simulated`` start alone ends within 0.1 % of
the best-known t_f on more problems than tocopt's default solve. This script gives tocopt
that very start: the controls and dt of ``ipopt_baseline.Transcription.start(NAME)``
(inverse-dynamics torques along a smoothstep path over a rough move time, clipped to the
bounds). Its states are the rollout of those controls, which is where single shooting
starts anyway, so for ``simulated`` the first iterate is the same point as IPOPT's (the
transcription's RK4 and tocopt's agree). Each torque-bounded problem of a set is solved:

- ``default``: ``tocopt.solve(problem)``, for the side-by-side figures (same run, same
  load);
- ``given``: ``tocopt.solve(problem, initial_guess=(U, dt))`` from that start, with the
  default settings (its restarts included);
- ``hybrid`` (``--hybrid``): the lifted Gauss-Newton phase of
  ``benchmarks/lifted_gn_prototype.py`` from that start (node radius 1, 25 iterations,
  full step linearised), its nodes on the rollout, then the default solve.

    python benchmarks/suite/from_ipopt_start.py [--holdout | --set DIR] [--only ID ...]
        [--start simulated] [--hybrid] [--jobs 2]

Figures: ``benchmarks/notes/2026-12-24-ipopt-start.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

try:
    import casadi  # noqa: F401
except ImportError:
    print("from_ipopt_start.py needs CasADi (`pip install -e .[bench]`).")
    sys.exit(0)

import tocopt  # noqa: E402
import ipopt_baseline as ib  # noqa: E402
import suite  # noqa: E402
from suite import add_set_options, torque_bounded  # noqa: E402

WITHIN = 0.1  # per cent, the suite's "within 0.1 %"


def ipopt_start(problem, name: str = "simulated") -> tuple[np.ndarray, float]:
    """(U (N, m) [N m], dt [s]) of the transcription's start ``name``, exactly as
    ``make_reference.py`` hands it to IPOPT (the states it carries are dropped).

    ``simulated`` has the controls and dt of ``interpolated``; the transcription is built
    again at tocopt's substep count for that dt before a start is simulated, so that its
    RK4 is tocopt's."""
    f = ib.dynamics_function(problem.robot)
    tr = ib.Transcription(problem, f, problem.substeps(problem.dt_bounds[0]))
    U, _, dt = tr.unpack(tr.start("interpolated"))
    if name != "simulated":
        tr = ib.Transcription(problem, f, problem.substeps(dt))
        U, _, dt = tr.unpack(tr.start(name))
    return U, dt


def one(job) -> dict:
    spec, best, mode, start = job
    problem = suite.build(spec)[1]
    if mode != "default":
        U, dt = ipopt_start(problem, start)  # CasADi's work, not tocopt's: not timed
    c = time.process_time()
    extra = 0
    if mode == "default":
        sol = tocopt.solve(problem)
    else:
        if mode == "hybrid":
            from lifted_gn_prototype import lifted_phase

            ph = lifted_phase(problem, 25, node_radius=1.0, linearize_full_step=True,
                              start=(U, dt))
            U, dt, extra = ph["U"], ph["dt"], ph["iterations"]
        sol = tocopt.solve(problem, initial_guess=(U, dt))
    return dict(id=spec["id"], mode=mode, status=sol.status.value,
                gap=100.0 * (sol.t_final / best - 1.0), iterations=sol.iterations + extra,
                cpu=time.process_time() - c)


def summary(rows: list[dict]) -> str:
    """One line of the counts the suite's runner prints, for the rows of one mode."""
    its = np.array([r["iterations"] for r in rows])
    return (f"converged {sum(r['status'] == 'converged' for r in rows)}/{len(rows)}, "
            f"within 0.1 % {sum(r['gap'] <= WITHIN for r in rows)}, iterations median "
            f"{np.median(its):g}, 90th pct {np.percentile(its, 90):.0f}, CPU total "
            f"{sum(r['cpu'] for r in rows):.1f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_set_options(ap)
    ap.add_argument("--only", nargs="+", default=None)
    ap.add_argument("--start", default="simulated", choices=("simulated", "bang-bang"),
                    help="the IPOPT start whose controls tocopt starts from")
    ap.add_argument("--hybrid", action="store_true",
                    help="also the lifted phase then the default solve from that start")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    specs, ref = torque_bounded(args)
    modes = ["default", "given"] + (["hybrid"] if args.hybrid else [])
    jobs = [(s, ref[s["id"]]["t_final"], md, args.start) for s in specs for md in modes]
    with Pool(args.jobs) as pool:
        rows = pool.map(one, jobs, chunksize=1)
    by: dict[str, dict] = {}
    for r in rows:
        by.setdefault(r["id"], {})[r["mode"]] = r
    for pid, d in by.items():
        print(f"{pid:30s} " + " | ".join(
            f"{md} {d[md]['status'][:10]:10s} {d[md]['gap']:+8.3f}% {d[md]['iterations']:4d}"
            f" {d[md]['cpu']:6.2f} s" for md in modes))
    for md in modes:
        print(f"{md:8s} {summary([d[md] for d in by.values()])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
