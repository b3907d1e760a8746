"""The cases of section 4 of the paper, with the paper's settings and the default ones.

For each case and preset: t_f, dt, iterations, rollouts, the final-state error
re-simulated with DOP853, the wall time and the status, next to the paper's figures
(MK2: t_f = 0.56 s, 21 min; MK2 with dt in [0.0275, 0.0285]: 4 min; 2-DOF: 0.389 s,
32 s with dt in [0.0385, 0.04]). The paper ran Matlab + ode45 on 2006 hardware, so wall
times compare only loosely.

The paper preset (``settings="paper"``: 21 + 21 grid line search on every iteration,
eps = 1e-3) creeps on the MK2's singular arcs, so it runs under an iteration cap
(``--paper-iterations``) and the script prints how far it got (MAX_ITERATIONS status).

Usage::

    python benchmarks/paper.py                       # all cases, ~10 min on 2 cores
    python benchmarks/paper.py --cases 2dof mk2 --paper-iterations 100
"""

from __future__ import annotations

import argparse
import sys
import time

import tocopt
from tocopt.problem.paper_cases import EXAMPLES, example_problem

CASES = ("2dof", "2dof-narrow", "mk2", "mk2-narrow")


def _fmt(x, spec):
    return "-" if x is None else format(x, spec)


def run(cases, paper_iterations: int, default_iterations: int) -> list[dict]:
    rows = []
    for name in cases:
        case = EXAMPLES[name]
        problem = example_problem(name)
        for preset in ("default", "paper"):
            cap = default_iterations if preset == "default" else paper_iterations
            settings = tocopt.SolverSettings.preset(preset).replace(max_iterations=cap)
            t0 = time.perf_counter()
            sol = tocopt.solve(problem, settings)
            wall = time.perf_counter() - t0
            err = sol.final_state_error
            row = dict(
                case=name, preset=preset, cap=cap, t_final=sol.t_final, dt=sol.dt,
                iterations=sol.iterations, rollouts=sol.rollouts,
                linearizations=sol.linearizations, pos=err.position, vel=err.velocity,
                wall=wall, status=sol.status.value, paper=case["paper"],
                dt_bounds=problem.dt_bounds,
            )
            rows.append(row)
            _print_row(row)
    return rows


HEADER = (
    f"{'case':<12} {'preset':<8} {'t_f [s]':>9} {'dt [s]':>9} {'iter':>5} {'roll':>6} "
    f"{'lin':>5} {'pos err':>8} {'vel err':>8} {'wall [s]':>9}  {'status':<15}| "
    f"{'paper t_f':>9} {'paper dt':>8} {'paper wall':>10}"
)


def _print_row(r):
    p = r["paper"]
    pw = None if p["wall_time"] is None else (
        f"{p['wall_time'] / 60:.0f} min" if p["wall_time"] >= 60 else f"{p['wall_time']:.0f} s")
    status = r["status"] + (f" ({r['cap']})" if r["status"] == "max_iterations" else "")
    print(
        f"{r['case']:<12} {r['preset']:<8} {r['t_final']:9.6f} {r['dt']:9.6f} "
        f"{r['iterations']:5d} {r['rollouts']:6d} {r['linearizations']:5d} {r['pos']:8.1e} "
        f"{r['vel']:8.1e} {r['wall']:9.2f}  {status:<15}| {_fmt(p['t_final'], '9.3f')} "
        f"{_fmt(p['dt'], '8.4f')} {pw or '-':>10}",
        flush=True,
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=sorted(EXAMPLES))
    ap.add_argument("--paper-iterations", type=int, default=300,
                    help="iteration cap of the paper preset (default 300)")
    ap.add_argument("--default-iterations", type=int, default=500,
                    help="iteration cap of the default preset (default 500)")
    args = ap.parse_args(argv)
    print(f"tocopt {tocopt.__version__}: section 4 of the paper, N = 20")
    for name in args.cases:
        c = EXAMPLES[name]
        print(f"  {name}: {c['description']}; q0 = {c['q0_deg']} deg -> qf = {c['qf_deg']} deg, "
              f"dt in {c['dt_bounds']} s")
    print(HEADER)
    print("-" * len(HEADER))
    run(args.cases, args.paper_iterations, args.default_iterations)
    print("\nError columns: max |q_N - q_f| [rad] and max |v_N - v_f| [rad/s], re-simulated "
          "with DOP853.\nThe narrow dt windows were set by the paper around its own optima "
          "(0.028 s MK2, 0.0389 s 2-DOF,\nwhich suggests N = 10 for its 2-DOF run); on these "
          "models they lie above the optimal dt, so those solves\nend at dt = dt_min and "
          "measure the cost of a solve with dt nearly fixed, not a minimum time.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
