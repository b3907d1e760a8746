"""Speed of tocopt: one rollout and one linearisation broken into phases, the MK2 solve,
a profile of it, and how it scales with N and with the number of joints.

Run: ``python benchmarks/speed.py`` (about 2 minutes; ``--quick`` for a shorter pass).

Every figure is a median over repeated runs with its spread (min-max), measured in one
process; compare ratios, not absolute times, on a shared machine.
"""

from __future__ import annotations

import argparse
import cProfile
import platform
import pstats
import resource
import time
from dataclasses import replace
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np
import pinocchio as pin
import proxsuite
import scipy

import tocopt
from tocopt.problem.paper_cases import robot_file
from tocopt.model import integration

ROOT = Path(__file__).resolve().parents[1]
MK2 = robot_file("mk2")  # shipped inside the package
TWO_LINK = robot_file("two_link")


def machine() -> str:
    cpu = cpu_model()
    import os

    return (
        f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy "
        f"{np.__version__}, scipy {scipy.__version__}, pinocchio {pin.__version__}, "
        f"proxsuite {proxsuite.__version__}"
    )


def timed(fn, repeat: int) -> tuple[float, float, float, object]:
    """(median, min, max) wall time [s] of ``fn()`` over ``repeat`` calls, and its result."""
    ts, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), float(min(ts)), float(max(ts)), out


def fmt(med, lo, hi, scale=1e3, unit="ms") -> str:
    return f"{med * scale:8.2f} {unit} [{lo * scale:.2f}-{hi * scale:.2f}]"


def mk2_problem(N=20):
    robot = tocopt.Robot.from_urdf(MK2)
    return tocopt.TimeOptimalProblem(robot, np.zeros(5), np.radians([90, -90, 90, 0, 0]), N=N)


def phases(repeat: int) -> None:
    """One rollout and one linearisation of the MK2 at N = 20, dt = 0.023 s."""
    problem = mk2_problem()
    robot = problem.robot
    rng = np.random.default_rng(0)
    U = rng.uniform(-1, 1, (20, 5)) * robot.torque_upper
    dt = 0.023
    S = problem.substeps(dt)
    dyn = problem.workspace().dynamics
    x0 = np.array(problem.x0)
    calls = 20 * S * 4
    print(f"\n## One rollout / linearisation, MK2, N = 20, dt = {dt} s, {S} RK4 substeps "
          f"({calls} ABA calls)")
    ro = timed(lambda: integration.rollout(dyn, x0, U, dt, S), repeat)
    lin = timed(lambda: integration.linearize(dyn, x0, U, dt, S), repeat)
    X, A, B, c = lin[3]
    jac = timed(lambda: integration.final_state_jacobian(A, B, c), repeat)
    # the library calls alone, at the same states
    model, data = robot.model, robot.model.createData()
    q, v, tau = X[5, :5].copy(), X[5, 5:].copy(), U[5].copy()

    def aba_only():
        for _ in range(calls):
            pin.aba(model, data, q, v, tau)

    def deriv_only():
        for _ in range(calls):
            pin.computeABADerivatives(model, data, q, v, tau)

    aba = timed(aba_only, repeat)
    der = timed(deriv_only, repeat)
    # the chain rule through the stages (block by block, as the linearisation does) and
    # the substeps, on arrays of the forward pass's shapes
    per_block = max(1, min(20, integration._STAGE_BLOCK // S))
    D = np.zeros((4, per_block * S, 5, 15))
    ks = np.zeros((4, per_block * S, 10))

    def chain_only():
        G = np.empty((20 * S, 16, 16))
        chain = integration.robot_stage_chain(dyn.K, S, dt, per_block * S)
        for k0 in range(0, 20, per_block):
            nb = (min(k0 + per_block, 20) - k0) * S
            chain(D[:, :nb], ks[:, :nb], G[k0 * S : k0 * S + nb])
        return integration.chain_substeps(G.reshape(20, S, 16, 16), 10)

    chain = timed(chain_only, repeat)
    pert = timed(lambda: problem.final_state_jacobian(U, dt, method="perturbation"), max(1, repeat // 3))
    print(f"rollout                     {fmt(*ro[:3])}")
    print(f"  of which ABA calls        {fmt(*aba[:3])}  ({aba[0] / ro[0]:.0%})")
    print(f"  integration arithmetic    {fmt(ro[0] - aba[0], ro[0] - aba[0], ro[0] - aba[0])}")
    print(f"linearisation (rollout + A_k, B_k, c_k) {fmt(*lin[:3])}")
    print(f"  of which ABA derivatives  {fmt(*der[:3])}  ({der[0] / lin[0]:.0%})")
    print(f"  chaining through stages   {fmt(*chain[:3])}  ({chain[0] / lin[0]:.0%})")
    rest = lin[0] - der[0] - chain[0]
    print(f"  integration arithmetic    {fmt(rest, rest, rest)}")
    print(f"final-state Jacobian S from A, B, c {fmt(*jac[:3])}")
    print(f"S by forward perturbation   {fmt(*pert[:3])}   analytic is "
          f"{pert[0] / (lin[0] + jac[0]):.1f}x faster")


def solve_mk2(repeat: int, paper_iterations: int) -> None:
    problem = mk2_problem()
    print("\n## MK2, section 4 of the paper (N = 20, dt in [0.005, 0.25], u = 0, dt = dt_min)")
    # the default against the same settings with proxsuite alone behind the Gauss-Newton
    # step (the QP solver before the interior point), alternated run by run
    base = tocopt.SolverSettings()
    prox = replace(base, gauss_newton=replace(base.gauss_newton, qp_solver="proxsuite"))
    t_def, t_prox = [], []
    for _ in range(repeat):
        for settings, acc in ((base, t_def), (prox, t_prox)):
            t = time.perf_counter()
            out = tocopt.solve(problem, settings)
            acc.append(time.perf_counter() - t)
            if settings is base:
                sol = out
            else:
                sol_prox = out
    med, lo, hi = float(np.median(t_def)), min(t_def), max(t_def)
    print(f"default: {fmt(med, lo, hi, 1, 's')} over {repeat} runs; t_f = {sol.t_final:.6f} s, "
          f"{sol.iterations} iterations, {sol.linearizations} linearisations, {sol.rollouts} "
          f"rollouts, status {sol.status.value}, error {sol.final_state_error.max:.1e}, "
          f"QPs {sol.qp_counts}")
    mp = float(np.median(t_prox))
    print(f"default with qp_solver='proxsuite': {fmt(mp, min(t_prox), max(t_prox), 1, 's')}; "
          f"t_f = {sol_prox.t_final:.6f} s, {sol_prox.iterations} iterations "
          f"(interior point / proxsuite-only = {med / mp:.2f})")
    t = time.perf_counter()
    paper = tocopt.solve(problem, tocopt.SolverSettings.paper(max_iterations=paper_iterations))
    tp = time.perf_counter() - t
    print(f"paper preset, capped at {paper_iterations} iterations: {tp:.1f} s, t_f = "
          f"{paper.t_final:.6f} s, status {paper.status.value}, {paper.rollouts} rollouts "
          f"({tp / paper.iterations * 1e3:.0f} ms per iteration)")

    # profile of one default solve, by phase
    prof = cProfile.Profile()
    prof.enable()
    tocopt.solve(problem)
    prof.disable()
    st = pstats.Stats(prof)
    total = max(v[3] for v in st.stats.values())
    share = {}
    for (fname, _, func), v in st.stats.items():
        key = None
        if func == "linearize" and fname.endswith("integration.py"):
            key = "linearisation (rollout + Jacobians)"
        elif func == "rollout" and fname.endswith("integration.py"):
            key = "rollouts (line search)"
        elif func == "step" and fname.endswith("gauss_newton.py"):
            key = "Gauss-Newton QP"
        elif func == "resimulate" and fname.endswith("integration.py"):
            key = "DOP853 re-simulation (check)"
        elif func == "final_state_jacobian" and fname.endswith("integration.py"):
            key = "S from A, B, c"
        if key:
            share[key] = share.get(key, 0.0) + v[3]
    print("profile of the default solve (cProfile, cumulative):")
    for k, v in sorted(share.items(), key=lambda kv: -kv[1]):
        print(f"  {k:38s} {v:6.2f} s  {v / total:5.1%}")
    rest = total - sum(share.values())
    print(f"  {'other (Python glue)':38s} {rest:6.2f} s  {rest / total:5.1%}")


def scaling(repeat: int, Ns: list[int]) -> None:
    print("\n## Scaling with N (MK2; the paper's start u = 0, dt = dt_min; dt_min scaled by 20 / N so "
          "that N * dt_min stays 0.1 s)")
    print(f"{'N':>5} {'t_f [s]':>10} {'iters':>6} {'lin':>5} {'wall [s]':>24} {'lin [ms]':>10} "
          f"{'QP [ms]':>9} {'QP vars':>8}")
    for N in Ns:
        problem = mk2_problem(N).replace(dt_bounds=(0.005 * 20 / N, 0.25))
        qp_time = [0.0, 0]
        med, lo, hi, sol = timed(lambda: _solve_counting_qp(problem, qp_time), repeat)
        U = sol.controls
        lt = timed(lambda: problem.linearize(U, sol.dt), 3)[0]
        print(f"{N:5d} {sol.t_final:10.6f} {sol.iterations:6d} {sol.linearizations:5d} "
              f"{fmt(med, lo, hi, 1, 's'):>24} {lt * 1e3:10.1f} "
              f"{qp_time[0] / max(qp_time[1], 1) * 1e3:9.1f} {problem.num_variables:8d}  "
              f"{sol.status.value}, QPs {sol.qp_counts}")
        if N == Ns[-1]:
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"peak resident memory after N = {N}: {peak:.0f} MiB")

    print("\n## Scaling with joints (N = 40)")
    cases = []
    if TWO_LINK.exists():
        try:
            from tocopt.problem.paper_cases import example_problem

            cases.append(("2-DOF two_link", example_problem("2dof", N=40)))
        except Exception as exc:  # noqa: BLE001 - the example module may differ
            print(f"(2-DOF example unavailable: {exc})")
    cases.append(("5-DOF MK2", mk2_problem(40)))
    ur5 = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.0, -1.4, -1.57, 0.0])
    cases.append(("6-DOF UR5", tocopt.TimeOptimalProblem(ur5, q0, q0 + [0.8, -0.4, 0.6, 0.5, 0.5, 0.5], N=40, dt_bounds=(0.0005, 0.25))))
    panda = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    qp0 = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.9, 0.8])
    cases.append(("7-DOF Panda", tocopt.TimeOptimalProblem(panda, qp0, qp0 + [0.6, 0.4, -0.4, 0.5, 0.4, -0.4, 0.5], N=40, dt_bounds=(0.0005, 0.25))))
    print(f"{'robot':16s} {'t_f [s]':>10} {'iters':>6} {'wall [s]':>24} {'lin [ms]':>10} {'substeps':>9} status")
    for name, problem in cases:
        med, lo, hi, sol = timed(lambda: tocopt.solve(problem), repeat)
        U = sol.controls
        lt = timed(lambda: problem.linearize(U, sol.dt), 3)[0]
        print(f"{name:16s} {sol.t_final:10.6f} {sol.iterations:6d} {fmt(med, lo, hi, 1, 's'):>24} "
              f"{lt * 1e3:10.1f} {problem.substeps(sol.dt):9d} {sol.status.value} "
              f"(error {sol.final_state_error.max:.1e})")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak resident memory of this process: {peak:.0f} MiB")


def _solve_counting_qp(problem, acc):
    """tocopt.solve, adding the time spent in the Gauss-Newton QP into acc = [s, calls]."""
    from tocopt.solver.steps import gauss_newton

    original = gauss_newton.GaussNewtonQP.step

    def step(self, *args, **kwargs):
        t = time.perf_counter()
        try:
            return original(self, *args, **kwargs)
        finally:
            acc[0] += time.perf_counter() - t
            acc[1] += 1

    gauss_newton.GaussNewtonQP.step = step
    try:
        return tocopt.solve(problem)
    finally:
        gauss_newton.GaussNewtonQP.step = original


def exponential(repeat: int) -> None:
    """The exponential RK4 scheme against RK4 on the MK2: one rollout and linearisation
    at each scheme's substeps, and the default solve with each, alternated (CPU time)."""
    rk4 = mk2_problem()
    etd = rk4.replace(integrator=tocopt.Integrator(scheme="etdrk4"))
    rng = np.random.default_rng(0)
    U = rng.uniform(-1, 1, (20, 5)) * rk4.robot.torque_upper
    dt = 0.023
    x0 = np.array(rk4.x0)
    print(f"\n## Exponential RK4 (Integrator(scheme='etdrk4')) against RK4, MK2, N = 20, dt = {dt} s "
          "(CPU time)")
    rows = {}
    for name, problem in (("rk4", rk4), ("etdrk4", etd)):
        dyn, S = problem.workspace().dynamics, problem.substeps(dt)
        rows[name] = (S, cpu_timed(lambda: dyn.rollout(x0, U, dt, S), repeat),
                      cpu_timed(lambda: dyn.linearize(x0, U, dt, S), repeat))
    for name, (S, ro, lin) in rows.items():
        print(f"{name:7s} {S:3d} substeps: rollout {fmt(*ro)}, linearisation {fmt(*lin)}")
    times = {"rk4": [], "etdrk4": []}
    sols = {}
    for _ in range(repeat):
        for name, problem in (("rk4", rk4), ("etdrk4", etd)):
            t = time.process_time()
            sols[name] = tocopt.solve(problem)
            times[name].append(time.process_time() - t)
    for name, sol in sols.items():
        e = sol.final_state_error
        ts = times[name]
        print(f"{name:7s} solve: CPU {fmt(float(np.median(ts)), min(ts), max(ts), 1, 's')}, t_f = "
              f"{sol.t_final:.9f} s, DOP853 final-state error: position {e.position:.2e}, velocity "
              f"{e.velocity:.2e}, integration {e.integration:.2e}")
    print(f"etdrk4 / rk4 solve CPU (medians): {np.median(times['etdrk4']) / np.median(times['rk4']):.3f}; "
          f"t_f relative difference {abs(sols['etdrk4'].t_final / sols['rk4'].t_final - 1):.1e}")


def cpu_timed(fn, repeat: int) -> tuple[float, float, float]:
    """(median, min, max) CPU time [s] of ``fn()`` over ``repeat`` calls."""
    ts = []
    for _ in range(repeat):
        t = time.process_time()
        fn()
        ts.append(time.process_time() - t)
    return float(np.median(ts)), float(min(ts)), float(max(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats in the phase timings and the scaling tables")
    ap.add_argument("--paper-iterations", type=int, default=40)
    args = ap.parse_args()
    rep = 3 if args.quick else 5
    print("machine:", machine())
    phases(rep)
    exponential(rep)
    solve_mk2(5, args.paper_iterations)  # the headline figure: a median of 5 either way
    scaling(1 if args.quick else 5, [20, 40, 80, 160])


if __name__ == "__main__":
    main()
