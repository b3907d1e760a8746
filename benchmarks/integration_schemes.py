"""Integration schemes for the MK2's stiff friction: the error of each against DOP853.

The default MK2 answer's controls (``tocopt.solve(example_problem("mk2"))``) are rolled
out with each scheme at several substep counts, and the final state is compared with
scipy's DOP853 (rtol 1e-11, atol 1e-12). The schemes:

- ``rk4``: classical RK4 (tocopt's default; it needs 33 substeps here);
- ``lawson``: Lawson's integrating-factor RK4 with the friction operator frozen at the
  midpoint configuration (a sketch, here only);
- ``etdrk4``: Krogstad's exponential RK4 on the same frozen operator, tocopt's
  ``Integrator(scheme="etdrk4")``;
- ``etdrk4-interval`` and ``etdrk4-substep``: the same scheme with the velocity block of
  the operator, ``-M(q)^-1 K``, frozen at each interval's or each substep's start
  configuration instead: sketches whose exact Jacobians would need the derivatives of
  the matrix functions with respect to q.

Then the default solve with ``Integrator(scheme="etdrk4", max_substep=h)`` for a few h,
alternated with the default RK4 solve (CPU time, medians), with t_f and the DOP853
final-state errors of each answer.

Run: ``python benchmarks/integration_schemes.py`` (about two minutes; ``--rounds`` the
alternated solves, default 3).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import tocopt
from tocopt.model.exponential import ExponentialRobotDynamics, friction_operator, phi_functions

SUBSTEPS = (8, 10, 12, 16, 23, 33)


def lawson_step(f, L, x, u, h, E, P):
    g = lambda y: f(y, u) - L @ y  # noqa: E731
    k1 = g(x)
    k2 = g(P @ (x + 0.5 * h * k1))
    k3 = g(P @ x + 0.5 * h * k2)
    k4 = g(E @ x + h * (P @ k3))
    return E @ x + h / 6 * (E @ k1 + 2 * P @ (k2 + k3) + k4)


def krogstad_step(f, L, x, u, h):
    """One ETD-RK4 (Krogstad) substep with the operator L, from the formulas directly."""
    E, p1, p2, p3 = phi_functions(h * L)
    Eh, q1, q2, _ = phi_functions(0.5 * h * L)
    g = lambda y: f(y, u) - L @ y  # noqa: E731
    N1 = g(x)
    a = Eh @ x + 0.5 * h * (q1 @ N1)
    Na = g(a)
    b = a + h * (q2 @ (Na - N1))
    Nb = g(b)
    c = E @ x + h * (p1 @ N1) + 2 * h * (p2 @ (Nb - N1))
    Nc = g(c)
    return E @ x + h * ((p1 - 3 * p2 + 4 * p3) @ N1 + 2 * (p2 - 2 * p3) @ (Na + Nb)
                        + (4 * p3 - p2) @ Nc)


def frozen_at(robot, q):
    """The velocity block only, -M(q)^-1 K, as the sketches freeze it."""
    L = friction_operator(robot, q)
    L[: robot.nq, robot.nq :] = 0.0
    return L


def roll(scheme, robot, dyn, x0, U, dt, S, q_ref):
    f = dyn.f
    h = dt / S
    x = np.array(x0, dtype=float)
    if scheme == "rk4":
        return dyn.rollout(x0, U, dt, S)[-1]
    if scheme == "etdrk4":
        return ExponentialRobotDynamics(robot, q_ref).rollout(x0, U, dt, S)[-1]
    if scheme == "lawson":
        L = frozen_at(robot, q_ref)
        E, P = phi_functions(h * L)[0], phi_functions(0.5 * h * L)[0]
    for u in U:
        if scheme == "etdrk4-interval":
            L = frozen_at(robot, x[: robot.nq])
        for _ in range(S):
            if scheme == "lawson":
                x = lawson_step(f, L, x, u, h, E, P)
            else:
                if scheme == "etdrk4-substep":
                    L = frozen_at(robot, x[: robot.nq])
                x = krogstad_step(f, L, x, u, h)
    return x


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    problem = tocopt.example_problem("mk2")
    robot = problem.robot
    sol = tocopt.solve(problem)
    U, dt = np.asarray(sol.controls), float(sol.dt)
    x0 = np.array(problem.x0)
    q_ref = 0.5 * (x0[: robot.nq] + np.array(problem.xf)[: robot.nq])
    dyn = problem.workspace().dynamics
    X_ref, _, _ = problem.resimulate(U, dt)
    print(f"MK2 default answer: t_f = {sol.t_final:.9f} s, dt = {dt:.6f} s; final-state error "
          "against DOP853 (max abs over q [rad] and v [rad/s])")
    print(f"{'scheme':16s}" + "".join(f"{S:>10d}" for S in SUBSTEPS))
    for scheme in ("rk4", "lawson", "etdrk4", "etdrk4-interval", "etdrk4-substep"):
        with np.errstate(all="ignore"):
            errs = [np.abs(roll(scheme, robot, dyn, x0, U, dt, S, q_ref) - X_ref[-1]).max()
                    for S in SUBSTEPS]
        print(f"{scheme:16s}" + "".join(f"{e:10.2e}" for e in errs))

    variants = [("rk4", tocopt.Integrator())] + [
        (f"etdrk4 {h * 1e3:g} ms", tocopt.Integrator(scheme="etdrk4", max_substep=h))
        for h in (0.002, 0.0015, 0.001)]
    times = {name: [] for name, _ in variants}
    out = {}
    for _ in range(args.rounds):
        for name, integ in variants:
            p = problem.replace(integrator=integ)
            t = time.process_time()
            out[name] = (p, tocopt.solve(p))
            times[name].append(time.process_time() - t)
    base = float(np.median(times["rk4"]))
    t_base = out["rk4"][1].t_final
    print(f"\ndefault solve, {args.rounds} alternated rounds (CPU medians)")
    print(f"{'integrator':14s} {'substeps':>8s} {'t_f [s]':>12s} {'rel. to rk4':>11s} "
          f"{'position':>9s} {'velocity':>9s} {'integr.':>9s} {'CPU [s]':>8s} {'of rk4':>7s}")
    for name, (p, s) in out.items():
        e = s.final_state_error
        cpu = float(np.median(times[name]))
        print(f"{name:14s} {p.substeps(s.dt):8d} {s.t_final:12.9f} {abs(s.t_final / t_base - 1):11.1e} "
              f"{e.position:9.2e} {e.velocity:9.2e} {e.integration:9.2e} {cpu:8.3f} {cpu / base:7.2f}")


if __name__ == "__main__":
    main()
