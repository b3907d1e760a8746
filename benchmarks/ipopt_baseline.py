"""Baseline: the MK2 time-optimal move solved by CasADi + IPOPT, next to tocopt.

The same discrete problem as ``tocopt.solve(example_problem("mk2"))``: N = 20 intervals
of a common width dt in [0.005, 0.25] s, controls u_k held on each interval within the
torque bounds, fixed-step RK4 with M substeps per interval, the hard terminal constraint
x_N = x_f, objective t_f = N dt. It is transcribed by multiple shooting (the states x_1 ..
x_{N-1} are decision variables, with one defect constraint per interval) and solved by
IPOPT, with the exact Hessian and with limited-memory (L-BFGS) Hessian approximations,
each with the CasADi functions interpreted (the SX/MX virtual machines) and with them
code-generated to C and compiled (``jit``). tocopt's default solve runs interleaved with
the IPOPT runs, so that their ratios are measured under the same machine load.

The dynamics ``M(q) a + C(q, v) v + g(q) = u - K v`` are built symbolically in CasADi from
the Pinocchio model (joint placements, link inertias, joint axes, gravity, armature) by
the articulated-body algorithm, and checked against ``pinocchio.aba`` at random states.
Each solution's final state is re-simulated with scipy's DOP853 (rtol 1e-11, atol 1e-12),
interval by interval, from the returned controls and dt.

Run: ``python benchmarks/ipopt_baseline.py`` (needs the ``bench`` extra: ``pip install
-e .[bench]``). ``--repeat`` sets the runs per timing (default 3). It takes about 20
minutes on 2 cores: gcc spends about 6.5 minutes on the generated exact-Hessian code
(about 20 MB of C) and the interpreted exact-Hessian IPOPT solve about 2 minutes a run.
"""

from __future__ import annotations

import argparse
import atexit
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is sys.path[0] when run as a script

import numpy as np

try:
    import casadi as ca
except ImportError:  # casadi is an optional extra, not a dependency
    print(
        "benchmarks/ipopt_baseline.py needs CasADi, which tocopt does not depend on: "
        "`pip install casadi` (or `pip install -e .[bench]`). Skipping."
    )
    sys.exit(0)

import pinocchio as pin
import scipy
from scipy.integrate import solve_ivp

import tocopt
from tocopt.examples import robot_file
from tocopt.examples import example_problem

ROOT = Path(__file__).resolve().parents[1]
MK2 = robot_file("mk2")  # shipped inside the package

_AXES = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


# --------------------------------------------------------------------------- machine
def machine() -> str:
    cpu = cpu_model()
    try:
        load = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load = "?"
    return (
        f"{cpu}, {os.cpu_count()} cores (load average {load}), {platform.platform()}\n"
        f"Python {platform.python_version()}, numpy {np.__version__}, scipy "
        f"{scipy.__version__}, pinocchio {pin.__version__}, casadi {ca.__version__} "
        f"(IPOPT {ipopt_version()}), tocopt {getattr(tocopt, '__version__', '?')}, "
        f"{gcc_version()}"
    )


def ipopt_version() -> str:
    try:
        return ca.Nlpsol.ipopt_version()  # not in every CasADi build
    except Exception:
        return "bundled"


def gcc_version() -> str:
    import subprocess

    try:
        out = subprocess.run(["gcc", "--version"], capture_output=True, text=True, check=True)
        return out.stdout.splitlines()[0]
    except Exception:
        return "gcc not found"


# --------------------------------------------------------------------------- spatial algebra
# Spatial motion vectors are (linear, angular), Pinocchio's order; 6x6 matrices below act
# on them. An SE3 placement (R, p) maps child coordinates to parent ones: x_p = R x_c + p.
def _skew(p):
    return ca.vertcat(
        ca.horzcat(0, -p[2], p[1]),
        ca.horzcat(p[2], 0, -p[0]),
        ca.horzcat(-p[1], p[0], 0),
    )


def _motion_to_child(R, p):
    """6x6 X with m_child = X m_parent for a motion vector (Pinocchio's M.actInv)."""
    Rt = R.T
    Z = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(Rt, -Rt @ _skew(p)), ca.horzcat(Z, Rt))


def _cross_motion(v, m):
    """v x m for two motion vectors."""
    vl, va, ml, ma = v[:3], v[3:], m[:3], m[3:]
    return ca.vertcat(ca.cross(va, ml) + ca.cross(vl, ma), ca.cross(va, ma))


def _cross_force(v, f):
    """v x* f for a motion v and a force f."""
    vl, va, fl, fa = v[:3], v[3:], f[:3], f[3:]
    return ca.vertcat(ca.cross(va, fl), ca.cross(va, fa) + ca.cross(vl, fl))


def _spatial_inertia(inertia: pin.Inertia) -> np.ndarray:
    """6x6 inertia (linear, angular) in the joint frame from mass, lever, rotational inertia."""
    m = float(inertia.mass)
    c = np.asarray(inertia.lever, dtype=float)
    Ic = np.asarray(inertia.inertia, dtype=float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return np.block([[m * np.eye(3), -m * cx], [m * cx, Ic - m * cx @ cx]])


def _axis_rotation(axis: int, q):
    c, s = ca.cos(q), ca.sin(q)
    if axis == 0:
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    if axis == 1:
        return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def symbolic_aba(model: pin.Model, q, v, tau):
    """Joint accelerations of a revolute chain by the articulated-body algorithm, in SX.

    Follows Featherstone's ABA in each joint's local frame, with the model's joint
    placements, link inertias, joint axes (RX, RY, RZ), armature and gravity; the same
    algorithm and conventions as ``pinocchio.aba``.
    """
    n = model.njoints
    nv = model.nv
    X, S, vel, c, IA, pA = {}, {}, {}, {}, {}, {}
    # forward pass: velocities, bias accelerations, bias forces
    for i in range(1, n):
        kind = model.joints[i].shortname()
        if kind not in _AXES:
            raise ValueError(f"joint {model.names[i]!r}: {kind} is not supported (RX/RY/RZ)")
        iv = model.idx_vs[i]
        axis = _AXES[kind]
        Mp = model.jointPlacements[i]
        R = ca.SX(np.asarray(Mp.rotation)) @ _axis_rotation(axis, q[iv])
        X[i] = _motion_to_child(R, ca.SX(np.asarray(Mp.translation)))
        s = np.zeros(6)
        s[3 + axis] = 1.0
        S[i] = ca.SX(s)
        vj = S[i] * v[iv]
        parent = model.parents[i]
        vel[i] = vj if parent == 0 else X[i] @ vel[parent] + vj
        c[i] = _cross_motion(vel[i], vj)
        I6 = ca.SX(_spatial_inertia(model.inertias[i]))
        IA[i] = I6
        pA[i] = _cross_force(vel[i], I6 @ vel[i])
    # backward pass: articulated inertias and bias forces
    U, D, uu = {}, {}, {}
    for i in range(n - 1, 0, -1):
        iv = model.idx_vs[i]
        U[i] = IA[i] @ S[i]
        D[i] = ca.dot(S[i], U[i]) + float(model.armature[iv])
        uu[i] = tau[iv] - ca.dot(S[i], pA[i])
        parent = model.parents[i]
        if parent > 0:
            Ia = IA[i] - (U[i] @ U[i].T) / D[i]
            pa = pA[i] + Ia @ c[i] + U[i] * (uu[i] / D[i])
            IA[parent] = IA[parent] + X[i].T @ Ia @ X[i]
            pA[parent] = pA[parent] + X[i].T @ pa
    # forward pass: accelerations; the base accelerates upwards by -gravity
    g = model.gravity
    a0 = ca.SX(np.concatenate([-np.asarray(g.linear), -np.asarray(g.angular)]))
    acc = {0: a0}
    qdd = [None] * nv
    for i in range(1, n):
        iv = model.idx_vs[i]
        ap = X[i] @ acc[model.parents[i]] + c[i]
        qdd[iv] = (uu[i] - ca.dot(U[i], ap)) / D[i]
        acc[i] = ap + S[i] * qdd[iv]
    return ca.vertcat(*qdd)


def dynamics_function(robot: tocopt.Robot) -> ca.Function:
    """f(x, u) = (v, ABA(q, v, u - K v)) as a CasADi SX function."""
    m = robot.nq
    x = ca.SX.sym("x", 2 * m)
    u = ca.SX.sym("u", m)
    q, v = x[:m], x[m:]
    K = ca.SX(np.asarray(robot.friction, dtype=float))
    a = symbolic_aba(robot.model, q, v, u - K * v)
    return ca.Function("f", [x, u], [ca.vertcat(v, a)], ["x", "u"], ["xdot"])


def check_dynamics(robot: tocopt.Robot, f: ca.Function, samples: int = 200) -> tuple[float, float]:
    """Largest absolute and relative gap between f and pinocchio.aba at random states."""
    model, data = robot.model, robot.model.createData()
    m = robot.nq
    rng = np.random.default_rng(1)
    worst_abs, worst_rel = 0.0, 0.0
    for _ in range(samples):
        q = rng.uniform(-np.pi, np.pi, m)
        v = rng.uniform(-10, 10, m)
        u = rng.uniform(robot.torque_lower, robot.torque_upper)
        ref = pin.aba(model, data, q, v, u - robot.friction * v)
        got = np.asarray(f(np.concatenate([q, v]), u)).ravel()[m:]
        gap = float(np.max(np.abs(got - ref)))
        worst_abs = max(worst_abs, gap)
        worst_rel = max(worst_rel, gap / max(1.0, float(np.max(np.abs(ref)))))
    return worst_abs, worst_rel


# --------------------------------------------------------------------------- the NLP
def interval_map(f: ca.Function, nx: int, nu: int, M: int, max_dir: int = 64) -> ca.Function:
    """F(x, u, dt): RK4 with M equal substeps of dt / M over one interval, u held."""
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", nu)
    h = ca.SX.sym("h")
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    opts = {"max_num_dir": max_dir}
    step = ca.Function("rk4", [x, u, h], [x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)], opts)
    steps = step.mapaccum("rk4_steps", M, opts)  # accumulates x; u and h are given per substep
    xm = ca.MX.sym("x", nx)
    um = ca.MX.sym("u", nu)
    dtm = ca.MX.sym("dt")
    traj = steps(xm, ca.repmat(um, 1, M), ca.repmat(dtm / M, 1, M))
    return ca.Function("F", [xm, um, dtm], [traj[:, -1]], ["x", "u", "dt"], ["xnext"], opts)


class Transcription:
    """Multiple shooting of the tocopt problem: w = (u_0..u_{N-1}, x_1..x_{N-1}, dt)."""

    def __init__(self, problem: tocopt.TimeOptimalProblem, f: ca.Function, M: int):
        self.problem = problem
        self.N = N = problem.N
        self.m = m = problem.m
        self.nx = nx = 2 * m
        self.M = M
        self.x0 = np.asarray(problem.x0, dtype=float)
        self.xf = np.asarray(problem.xf, dtype=float)
        F = interval_map(f, nx, m, M)
        U = ca.MX.sym("U", m, N)
        X = ca.MX.sym("X", nx, N - 1)
        dt = ca.MX.sym("dt")
        starts = ca.horzcat(ca.DM(self.x0), X)
        ends = ca.horzcat(X, ca.DM(self.xf))  # x_N = x_f: the hard terminal constraint
        shot = F.map(N)(starts, U, ca.repmat(dt, 1, N))
        self.w = ca.vertcat(ca.vec(U), ca.vec(X), dt)
        self.g = ca.vec(shot - ends)
        self.J = N * dt
        lo, hi = problem.dt_bounds
        self.lbw = np.concatenate(
            [np.tile(problem.u_lower, N), np.full(nx * (N - 1), -np.inf), [lo]]
        )
        self.ubw = np.concatenate(
            [np.tile(problem.u_upper, N), np.full(nx * (N - 1), np.inf), [hi]]
        )
        self.nlp = {"x": self.w, "f": self.J, "g": self.g}

    def pack(self, U: np.ndarray, X: np.ndarray, dt: float) -> np.ndarray:
        """w from controls (N, m), interior states (N - 1, nx) and dt."""
        return np.concatenate([np.asarray(U).ravel(), np.asarray(X).ravel(), [dt]])

    def unpack(self, w) -> tuple[np.ndarray, np.ndarray, float]:
        w = np.asarray(w, dtype=float).ravel()
        N, m, nx = self.N, self.m, self.nx
        U = w[: N * m].reshape(N, m)
        X = w[N * m : N * m + nx * (N - 1)].reshape(N - 1, nx)
        return U, X, float(w[-1])

    def paper_guess(self) -> np.ndarray:
        """u = 0, dt = dt_min, states linearly interpolated between x_0 and x_f."""
        N = self.N
        s = np.arange(1, N)[:, None] / N
        X = (1 - s) * self.x0 + s * self.xf
        U = np.clip(np.zeros((N, self.m)), self.problem.u_lower, self.problem.u_upper)
        return self.pack(U, X, float(self.problem.dt_bounds[0]))

    def solver(self, hessian: str, compiled: bool, tol: float = 1e-8) -> ca.Function:
        opts = {
            "ipopt.tol": tol,
            "ipopt.max_iter": 3000,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.hessian_approximation": hessian,
        }
        if compiled:
            opts.update(
                {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"], "verbose": False}}
            )
        return ca.nlpsol("ipopt", "ipopt", self.nlp, opts)


# --------------------------------------------------------------------------- re-simulation
def dop853_final_state(robot: tocopt.Robot, x0, U, dt) -> np.ndarray:
    """x(t_f) of the piecewise-constant controls by DOP853, one IVP per interval."""
    model, data = robot.model, robot.model.createData()
    m = robot.nq
    K = np.asarray(robot.friction, dtype=float)
    x = np.asarray(x0, dtype=float).copy()
    for u in np.asarray(U, dtype=float):

        def rhs(_t, y, u=u):
            q, v = y[:m], y[m:]
            return np.concatenate([v, pin.aba(model, data, q, v, u - K * v)])

        sol = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12)
        x = sol.y[:, -1]
    return x


def state_error(robot, x0, xf, U, dt) -> tuple[float, float]:
    """(max |q - q_f|, max |v - v_f|) of the DOP853 re-simulation."""
    m = robot.nq
    gap = dop853_final_state(robot, x0, U, dt) - xf
    return float(np.max(np.abs(gap[:m]))), float(np.max(np.abs(gap[m:])))


# --------------------------------------------------------------------------- runs
def median(ts):
    return float(np.median(ts)), float(min(ts)), float(max(ts))


def run_ipopt(solver, tr: Transcription, w0):
    t = time.perf_counter()
    res = solver(x0=w0, lbx=tr.lbw, ubx=tr.ubw, lbg=0.0, ubg=0.0)
    wall = time.perf_counter() - t
    st = solver.stats()
    U, X, dt = tr.unpack(res["x"])
    return dict(
        wall=wall,
        t_final=tr.N * dt,
        dt=dt,
        U=U,
        X=X,
        iterations=int(st.get("iter_count", -1)),
        status=str(st.get("return_status", "?")),
        success=bool(st.get("success", False)),
        defect=float(np.max(np.abs(np.asarray(res["g"])))),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    ap.add_argument("--tol", type=float, default=1e-8, help="IPOPT tol")
    args = ap.parse_args(argv)
    repeat = max(1, args.repeat)
    t_start = time.perf_counter()

    print("# CasADi + IPOPT baseline on the MK2 (multiple shooting), next to tocopt")
    print(machine())

    problem = example_problem("mk2")
    robot = problem.robot
    m = robot.nq

    # ---- symbolic dynamics and their check
    f = dynamics_function(robot)
    gap_abs, gap_rel = check_dynamics(robot, f)
    print(
        f"\n## Dynamics: symbolic ABA (CasADi SX, {f.n_instructions()} instructions) from the "
        f"Pinocchio model vs pinocchio.aba(q, v, u - K v), 200 random states "
        f"(|q| < pi, |v| < 10 rad/s, u within bounds): max gap {gap_abs:.1e} rad/s^2 "
        f"(relative {gap_rel:.1e}) -> {'OK' if gap_rel < 1e-10 else 'MISMATCH'}"
    )

    # ---- substeps: tocopt's rule at its optimum
    ref = tocopt.solve(problem)  # warm-up run; also fixes M from tocopt's optimum
    lam = robot.fastest_rate(ref.positions)
    M = problem.integrator.substeps(ref.dt, lam)
    print(
        f"\n## Transcription: N = {problem.N}, dt in {problem.dt_bounds} s, |u| <= "
        f"{tuple(float(x) for x in robot.torque_upper)} N m, K = {robot.friction[0]} N m s/rad"
    )
    print(
        f"RK4 with M = {M} fixed substeps per interval: tocopt's rule ceil(dt / (0.5 / "
        f"lambda)) at its optimum dt = {ref.dt:.6f} s, lambda = {lam:.1f} 1/s (fastest "
        f"friction rate along the motion). Hard terminal constraint x_N = x_f; objective N dt."
    )
    print(
        "Initial guess (the paper's): u = 0, dt = dt_min = "
        f"{problem.dt_bounds[0]} s, x_1..x_{{N-1}} linearly interpolated between x_0 and x_f."
    )
    tr = Transcription(problem, f, M)
    w0 = tr.paper_guess()
    print(
        f"NLP: {tr.w.numel()} variables, {tr.g.numel()} equality constraints, IPOPT tol "
        f"{args.tol:g} (defaults otherwise: MUMPS, monotone mu)"
    )

    # ---- solvers: interpreted and compiled, exact and limited-memory Hessian
    variants = [("exact", False), ("limited-memory", False), ("exact", True), ("limited-memory", True)]
    solvers, build = {}, {}
    # jit writes its C files and shared objects into tmp; CasADi deletes them when the
    # solvers are destroyed (after main returns), the folder goes at exit.
    tmp = tempfile.mkdtemp(prefix="tocopt_ipopt_")
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    if True:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            for hess, comp in variants:
                t = time.perf_counter()
                solvers[hess, comp] = tr.solver(hess, comp, args.tol)
                build[hess, comp] = time.perf_counter() - t
        finally:
            os.chdir(cwd)

        print("\n## Setup (once)")
        for hess, comp in variants:
            what = "code generation + gcc -O2" if comp else "construction"
            print(f"IPOPT {hess:14s} {'compiled' if comp else 'interpreted':11s} {what}: "
                  f"{build[hess, comp]:.1f} s")

        # ---- interleaved timed runs
        times = {k: [] for k in variants}
        times["tocopt"] = []
        results = {}
        for r in range(repeat):
            t = time.perf_counter()
            sol = tocopt.solve(problem)
            times["tocopt"].append(time.perf_counter() - t)
            results["tocopt"] = sol
            for key in variants:
                out = run_ipopt(solvers[key], tr, w0)
                times[key].append(out["wall"])
                results[key] = out
            print(f"  round {r + 1}/{repeat} done ({time.perf_counter() - t_start:.0f} s elapsed)")

        # ---- IPOPT started from tocopt's solution (same local optimum?)
        sol = results["tocopt"]
        Xs = np.asarray(sol.states)[1:-1]
        warm = run_ipopt(solvers["exact", True], tr, tr.pack(sol.controls, Xs, sol.dt))

    # ---- report
    print(f"\n## Results, median [min-max] wall time over {repeat} interleaved runs")
    print(f"{'solver':38s} {'t_f [s]':>10s} {'iter':>5s} {'|dq| DOP853':>12s} "
          f"{'|dv| DOP853':>12s} {'wall [s]':>22s}  status")
    rows = []
    sol = results["tocopt"]
    eq, ev = state_error(robot, problem.x0, problem.xf, sol.controls, sol.dt)
    med = median(times["tocopt"])
    rows.append(("tocopt.solve (default settings)", sol.t_final, sol.iterations, eq, ev, med,
                 sol.status.value))
    for hess, comp in variants:
        out = results[hess, comp]
        eq, ev = state_error(robot, problem.x0, problem.xf, out["U"], out["dt"])
        name = f"IPOPT {hess}, {'compiled' if comp else 'interpreted'}"
        rows.append((name, out["t_final"], out["iterations"], eq, ev, median(times[hess, comp]),
                     out["status"]))
    for name, tf, it, eq, ev, (md, lo, hi), status in rows:
        print(f"{name:38s} {tf:10.6f} {it:5d} {eq:12.1e} {ev:12.1e} "
              f"{md:8.3f} [{lo:.3f}-{hi:.3f}]  {status}")

    t_toc = median(times["tocopt"])[0]
    print("\n## Ratios (tocopt wall time / IPOPT wall time, medians; < 1: tocopt faster)")
    for hess in ("exact", "limited-memory"):
        tc = median(times[hess, True])[0]
        ti = median(times[hess, False])[0]
        print(f"Hessian {hess:14s}: tocopt / IPOPT-compiled = {t_toc / tc:.3g}, "
              f"tocopt / IPOPT-interpreted = {t_toc / ti:.3g} "
              f"(compiled is {ti / tc:.1f}x faster than interpreted; compile time "
              f"{build[hess, True]:.1f} s = {build[hess, True] / tc:.0f} solves)")

    # ---- agreement
    best = results["exact", True]
    print("\n## Agreement")
    print(f"t_f: IPOPT (exact, compiled) {best['t_final']:.9f} s, tocopt {sol.t_final:.9f} s, "
          f"difference tocopt - IPOPT = {sol.t_final - best['t_final']:+.2e} s "
          f"({(sol.t_final - best['t_final']) / best['t_final']:+.1e} relative); dt "
          f"{best['dt']:.9f} vs {sol.dt:.9f} s")
    du = np.max(np.abs(best["U"] - np.asarray(sol.controls)))
    print(f"controls: max |u_IPOPT - u_tocopt| = {du:.2e} N m; IPOPT shooting defect "
          f"(RK4, M = {M}) {best['defect']:.1e}; tocopt final-state error (its own check) "
          f"{sol.final_state_error.max:.1e}")
    lm = results["limited-memory", True]
    print(f"limited-memory vs exact: t_f differs by {lm['t_final'] - best['t_final']:+.2e} s, "
          f"max |du| = {np.max(np.abs(lm['U'] - best['U'])):.2e} N m")
    print(f"IPOPT (exact, compiled) started from tocopt's solution: t_f = {warm['t_final']:.9f} s, "
          f"{warm['iterations']} iterations, {warm['status']}, max |u - u_IPOPT| = "
          f"{np.max(np.abs(warm['U'] - best['U'])):.2e} N m")
    print(f"\ntotal run time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
