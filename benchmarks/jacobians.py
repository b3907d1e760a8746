"""Speed and accuracy of the final-state Jacobian S = dx_N/dp: analytic vs perturbation.

For the MK2, the UR5 and the 7-DoF Panda at N = 20, one full linearisation (rollout plus
S) is timed with each of tocopt's three methods:

- ``analytic``: the chain rule through every RK4 stage with Pinocchio's ABA derivatives;
- ``perturbation``: the paper's way, forward differences of each interval map
  (n + m + 1 extra interval integrations per interval);
- ``perturbation-central``: central differences of each interval map (twice that).

Timings are the median of ``REPEATS`` runs, the methods interleaved in the same process so
that their ratio is measured under the same conditions; the spread is min-max.

Accuracy references (two, because they answer different questions):

``same map``
    Richardson-extrapolated central differences of the *whole* final-state map
    ``problem.final_state`` with the problem's own substep count:
    ``R = (4 D(h/2) - D(h)) / 3`` per column, which cancels the h^2 term of the central
    difference (truncation O(h^4) ~ 1e-13 at the steps used, round-off ~ eps / h). This is
    independent of both the chain-rule code and the per-interval perturbation code, and
    it is the derivative of the map the solver actually evaluates, so it measures how
    exactly each method *differentiates* that map. The step of dt is chosen so that
    ``problem.substeps(dt +- h)`` does not change (the map jumps where it does).
``flow``
    ``perturbation-central`` computed with a much finer ``Integrator(substeps_fixed=8 S)``
    (S the default substep count): RK4's error falls by 8^4 ~ 4000, so this approximates
    the sensitivity of the exact ODE flow. The gap of any S at the default substeps to it
    is the integration error of the sensitivities, which no differentiation method can
    remove; it is shown to put the "same map" figures in proportion. (Fixed-step RK4
    differences at the *same* step count would not be independent of the map under test,
    and DOP853 is not smooth in its inputs, so neither is used.)

Errors are ``max |S - S_ref| / max |S_ref|`` over the matrix, and in brackets the worst
column measured against that column's own largest entry.

Run: ``python benchmarks/jacobians.py`` (about 1-2 minutes on 2 cores).
"""

from __future__ import annotations

import importlib.metadata
import platform
import time
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np
import pinocchio as pin
import scipy

import tocopt
from tocopt.problem.paper_cases import robot_file
from tocopt.model.integration import Integrator

N = 20
REPEATS = 7
METHODS = tocopt.JacobianMethod.names()
ROOT = Path(__file__).parents[1]


def machine() -> str:
    cpu = cpu_model()
    import os

    versions = ", ".join(
        f"{name} {version}"
        for name, version in (
            ("python", platform.python_version()),
            ("numpy", np.__version__),
            ("scipy", scipy.__version__),
            ("pinocchio", pin.__version__),
            ("tocopt", tocopt.__version__),
        )
    )
    try:
        blas = importlib.metadata.version("scipy-openblas64")
        versions += f", scipy-openblas64 {blas}"
    except importlib.metadata.PackageNotFoundError:
        pass
    return f"{cpu}, {os.cpu_count()} logical cores; {platform.system()} {platform.machine()}; {versions}"


def cases():
    """(label, problem, controls, dt) for the three arms."""
    rng = np.random.default_rng(2024)
    mk2 = tocopt.Robot.from_urdf(robot_file("mk2"))
    q0, qf = np.zeros(5), np.deg2rad([90.0, -90.0, 90.0, 0.0, 0.0])
    # random feasible torques anywhere within the bounds (the MK2 is direct-drive and light)
    U = rng.uniform(mk2.torque_lower, mk2.torque_upper, (N, 5))
    yield "MK2 (5)", tocopt.TimeOptimalProblem(mk2, q0, qf, N=N), U, 0.023

    poses = {
        "ur5": np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]),
        "panda": np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]),
    }
    for name, label, dt in (("ur5", "UR5 (6)", 0.025), ("panda", "Panda (7)", 0.025)):
        robot = tocopt.Robot.from_example_robot_data(name)
        q = poses[name]
        # a realistic pose and torques near gravity compensation (+-5 % of the range), so
        # the arm moves by a fraction of a radian over N intervals, as in a real motion
        g = robot.gravity_torque(q)
        U = g + rng.uniform(-0.05, 0.05, (N, robot.nq)) * robot.torque_upper
        yield label, tocopt.TimeOptimalProblem(robot, q, q, N=N), U, dt


def richardson_S(problem, U, dt):
    """Richardson-extrapolated central differences of the whole final-state map."""
    n, m = problem.n, problem.m
    S = np.empty((n, N * m + 1))
    base_dt = dt

    def central(fun, h):
        return (fun(h) - fun(-h)) / (2 * h)

    for k in range(N):
        for j in range(m):
            h = 1e-3 * max(1.0, abs(U[k, j]))

            def fun(e, k=k, j=j):
                Up = U.copy()
                Up[k, j] += e
                return problem.final_state(Up, base_dt)

            S[:, k * m + j] = (4 * central(fun, h / 2) - central(fun, h)) / 3
    h = 1e-5 * dt
    counts = {problem.substeps(dt + s * h) for s in (-1, -0.5, 0, 0.5, 1)}
    assert len(counts) == 1, "substep count changes across the dt perturbation"
    S[:, -1] = (
        4 * central(lambda e: problem.final_state(U, dt + e), h / 2)
        - central(lambda e: problem.final_state(U, dt + e), h)
    ) / 3
    return S


def errors(S, ref):
    matrix = np.abs(S - ref).max() / np.abs(ref).max()
    column = (np.abs(S - ref).max(axis=0) / np.maximum(np.abs(ref).max(axis=0), 1e-300)).max()
    return f"{matrix:8.1e} ({column:7.1e})"


def main() -> None:
    start = time.perf_counter()
    print("tocopt: final-state Jacobian S = dx_N/dp, one linearisation (rollout + S), N = 20")
    print(f"machine: {machine()}")
    print(f"timings: median of {REPEATS} interleaved runs [ms], spread min-max; ratio = median / analytic median")
    print("errors: max|S - S_ref| / max|S_ref| (worst column); 'same map' = Richardson differences of")
    print("        the map evaluated, 'flow' = perturbation-central at 8x the substeps")
    print()
    header = (
        f"{'robot':<10} {'substeps':>8} {'method':<21} {'median ms':>10} {'spread ms':>15} "
        f"{'ratio':>6}  {'err same map':>20}  {'err flow':>20}"
    )
    print(header)
    print("-" * len(header))
    for label, problem, U, dt in cases():
        substeps = problem.substeps(dt)
        for method in METHODS:  # warm-up (first Pinocchio calls allocate)
            problem.final_state_jacobian(U, dt, method=method)
        times = {method: [] for method in METHODS}
        results = {}
        for _ in range(REPEATS):
            for method in METHODS:
                t0 = time.perf_counter()
                _, S = problem.final_state_jacobian(U, dt, method=method)
                times[method].append(time.perf_counter() - t0)
                results[method] = S
        same_map = richardson_S(problem, U, dt)
        fine = problem.replace(integrator=Integrator(substeps_fixed=8 * substeps))
        _, flow = fine.final_state_jacobian(U, dt, method="perturbation-central")
        analytic_median = np.median(times["analytic"])
        for i, method in enumerate(METHODS):
            t = 1e3 * np.array(times[method])
            med = np.median(t)
            print(
                f"{label if i == 0 else '':<10} {substeps if i == 0 else '':>8} {method:<21} "
                f"{med:10.2f} {t.min():7.2f}-{t.max():<7.2f} {med / (1e3 * analytic_median):6.1f}"
                f"  {errors(results[method], same_map):>20}  {errors(results[method], flow):>20}"
            )
        xN = problem.final_state(U, dt)
        X_ref, _, _ = problem.resimulate(U, dt)
        print(
            f"{'':<10} {'':>8} (x_N integration error vs DOP853: "
            f"{np.abs(xN - X_ref[-1]).max():.1e}; |S|max = {np.abs(same_map).max():.3g}; "
            f"same-map vs flow reference: {errors(same_map, flow).strip()})"
        )
    print()
    print(f"total wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
