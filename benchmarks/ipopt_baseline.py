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

``--limits`` solves instead the knot-bounded moves of the joint-limits work (the UR5 move of
``examples/ur5_move.py``, a Panda move, the MK2 with ranges that forbid overshoot), with
the URDF ranges and speed limits (``model.velocityLimit``) bounding q and v at every
interior knot, best of several starts (``solve_best_of``), and writes
``benchmarks/results/limits_ipopt.json`` case by case (resumable; ``--only``, ``--force``).
With ``--samples substeps`` the same bounds also hold at the state after every RK4 substep
(where tocopt's constraint rows sample the motion), recorded as ``<case>-substeps``.

Run: ``python benchmarks/ipopt_baseline.py`` (needs the ``bench`` extra: ``pip install
-e .[bench]``). ``--repeat`` sets the runs per timing (default 3). It takes about 20
minutes on 2 cores: gcc spends about 6.5 minutes on the generated exact-Hessian code
(about 20 MB of C) and the interpreted exact-Hessian IPOPT solve about 2 minutes a run.
``--variants limited-memory-compiled`` times the fastest variant alone, in about two
minutes on a free core.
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
from tocopt.problem.paper_cases import robot_file
from tocopt.problem.paper_cases import example_problem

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


def _unit_axis_rotation(u: np.ndarray, q):
    """Rotation by q about the unit axis u (Rodrigues)."""
    K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return ca.SX(np.eye(3)) + ca.sin(q) * ca.SX(K) + (1 - ca.cos(q)) * ca.SX(K @ K)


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
        iv = model.idx_vs[i]
        Mp = model.jointPlacements[i]
        s = np.zeros(6)
        if kind in _AXES:
            axis = _AXES[kind]
            Rq = _axis_rotation(axis, q[iv])
            s[3 + axis] = 1.0
        elif kind == "JointModelRevoluteUnaligned":
            u = np.asarray(model.joints[i].extract().axis, dtype=float)
            Rq = _unit_axis_rotation(u, q[iv])
            s[3:] = u
        else:
            raise ValueError(f"joint {model.names[i]!r}: {kind} is not supported "
                             "(revolute about x, y, z or an unaligned axis)")
        R = ca.SX(np.asarray(Mp.rotation)) @ Rq
        X[i] = _motion_to_child(R, ca.SX(np.asarray(Mp.translation)))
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
def interval_map(f: ca.Function, nx: int, nu: int, M: int, max_dir: int = 64,
                 substeps: bool = False) -> ca.Function:
    """F(x, u, dt): RK4 with M equal substeps of dt / M over one interval, u held.

    Returns the state at the interval's end (nx,), or with ``substeps`` the states after
    each of the M substeps (nx, M), the last column being the interval's end.
    """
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
    if substeps:
        return ca.Function("F", [xm, um, dtm], [traj], ["x", "u", "dt"], ["xsub"], opts)
    return ca.Function("F", [xm, um, dtm], [traj[:, -1]], ["x", "u", "dt"], ["xnext"], opts)


class Transcription:
    """Multiple shooting of the tocopt problem: w = (u_0..u_{N-1}, x_1..x_{N-1}, dt).

    ``q_bounds = (lower, upper)`` (each shape (m,), rad) and ``v_limit`` (shape (m,),
    rad/s, ``|v| <= v_limit``) bound the interior knot states x_1 .. x_{N-1}; x_0 and x_N
    are fixed by the problem. None: unbounded (the problem tocopt solves without limits).

    ``samples = "knots"`` (default): between the knots nothing is bounded, the
    knot-bounded discrete problem. ``samples = "substeps"``: the same bounds also hold at
    the state after every RK4 substep of every interval (N M states, the knots among
    them), where tocopt's constraint rows sample the motion: each interval's map returns
    its M substep states and the finite bounds on the first M - 1 of them are inequality
    rows of g (the M-th is the next knot, bounded as a variable, or x_f).
    """

    def __init__(self, problem: tocopt.TimeOptimalProblem, f: ca.Function, M: int,
                 q_bounds=None, v_limit=None, samples: str = "knots"):
        if samples not in ("knots", "substeps"):
            raise ValueError(f"samples must be 'knots' or 'substeps', got {samples!r}")
        self.samples = samples
        self.problem = problem
        self.N = N = problem.N
        self.m = m = problem.m
        self.nx = nx = 2 * m
        self.M = M
        self.x0 = np.asarray(problem.x0, dtype=float)
        self.xf = np.asarray(problem.xf, dtype=float)
        self.F = F = interval_map(f, nx, m, M)
        U = ca.MX.sym("U", m, N)
        X = ca.MX.sym("X", nx, N - 1)
        dt = ca.MX.sym("dt")
        starts = ca.horzcat(ca.DM(self.x0), X)
        ends = ca.horzcat(X, ca.DM(self.xf))  # x_N = x_f: the hard terminal constraint
        lo, hi = problem.dt_bounds
        xlo = np.full(nx, -np.inf)
        xhi = np.full(nx, np.inf)
        if q_bounds is not None:
            xlo[:m] = np.asarray(q_bounds[0], dtype=float)
            xhi[:m] = np.asarray(q_bounds[1], dtype=float)
        if v_limit is not None:
            xlo[m:] = -np.asarray(v_limit, dtype=float)
            xhi[m:] = np.asarray(v_limit, dtype=float)
        self.w = ca.vertcat(ca.vec(U), ca.vec(X), dt)
        # knots: g = defects, all equalities (lbg = ubg = 0, passed as scalars as before)
        self.lbg, self.ubg = 0.0, 0.0
        if samples == "knots":
            shot = F.map(N)(starts, U, ca.repmat(dt, 1, N))
            self.g = ca.vec(shot - ends)
        else:
            Fs = interval_map(f, nx, m, M, substeps=True)
            sub = Fs.map(N)(starts, U, ca.repmat(dt, 1, N))  # (nx, N M), interval by interval
            shot = sub[:, M - 1 :: M]
            rows = np.flatnonzero(np.isfinite(xlo) | np.isfinite(xhi))
            inner = [k * M + j for k in range(N) for j in range(M - 1)]  # not the knots
            defects = ca.vec(shot - ends)
            if rows.size and inner:
                path = ca.vec(sub[rows.tolist(), inner])  # column-major: state rows per substep
                self.g = ca.vertcat(defects, path)
                n = len(inner)
                nd = nx * N
                self.lbg = np.concatenate([np.zeros(nd), np.tile(xlo[rows], n)])
                self.ubg = np.concatenate([np.zeros(nd), np.tile(xhi[rows], n)])
                self.n_path_rows = int(rows.size * n)
            else:
                self.g = defects
        self.J = N * dt
        self.x_lower, self.x_upper = xlo, xhi
        self.q_bounds, self.v_limit = q_bounds, v_limit
        self.lbw = np.concatenate([np.tile(problem.u_lower, N), np.tile(xlo, N - 1), [lo]])
        self.ubw = np.concatenate([np.tile(problem.u_upper, N), np.tile(xhi, N - 1), [hi]])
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

    # ---- starts for a multi-start solve; none of them uses tocopt's solver
    def clip_states(self, X: np.ndarray) -> np.ndarray:
        """Knot states moved inside the knot bounds (IPOPT wants a start inside them)."""
        return np.clip(X, self.x_lower, self.x_upper)

    def time_estimate(self) -> float:
        """A rough move time [s]: each joint as a double integrator, bang-bang, with the
        torque left over after holding gravity at the start, against the diagonal of the
        joint-space inertia there."""
        robot = self.problem.robot
        m = self.m
        q0, qf = self.x0[:m], self.xf[:m]
        g = np.asarray(robot.gravity_torque(q0))
        Mq = np.asarray(robot.mass_matrix(q0))
        spare = np.minimum(self.problem.u_upper - g, g - self.problem.u_lower)
        acc = np.maximum(spare, 0.1 * (self.problem.u_upper - self.problem.u_lower)) / np.diag(Mq)
        return float(np.max(2.0 * np.sqrt(np.abs(qf - q0) / acc)))

    def _dt_guess(self) -> float:
        lo, hi = self.problem.dt_bounds
        return float(np.clip(self.time_estimate() / self.N, lo, hi))

    def _smooth_path(self, dt: float):
        """q(t), v(t), a(t) at the knots and interval midpoints of a smoothstep path."""
        m, N = self.m, self.N
        T = N * dt
        q0, qf = self.x0[:m], self.xf[:m]
        dq = qf - q0

        def at(s):
            s = np.asarray(s, dtype=float)[:, None]
            q = q0 + dq * (3 * s**2 - 2 * s**3)
            v = dq * (6 * s - 6 * s**2) / T
            a = dq * (6 - 12 * s) / T**2
            return q, v, a

        return at

    def _simulate(self, U: np.ndarray, dt: float) -> np.ndarray:
        """The knot states x_1 .. x_{N-1} of controls U by this transcription's RK4 map."""
        x = ca.DM(self.x0)
        X = []
        for k in range(self.N - 1):
            x = self.F(x, ca.DM(U[k]), dt)
            X.append(np.asarray(x).ravel())
        X = np.array(X)
        if not np.all(np.isfinite(X)):
            raise FloatingPointError("simulated guess diverged")
        return X

    def _inverse_dynamics(self, dt: float) -> np.ndarray:
        """u_k = RNEA + K v at each interval's midpoint of the smoothstep path, clipped."""
        robot = self.problem.robot
        model, data = robot.model, robot.model.createData()
        at = self._smooth_path(dt)
        q, v, a = at((np.arange(self.N) + 0.5) / self.N)
        U = np.array([pin.rnea(model, data, q[k], v[k], a[k]) + robot.friction * v[k]
                      for k in range(self.N)])
        return np.clip(U, self.problem.u_lower, self.problem.u_upper)

    def start(self, name: str, seed: int = 0) -> np.ndarray:
        """w for one named start:

        - ``paper``: u = 0, dt = dt_min, states interpolated linearly (the paper's start);
        - ``interpolated``: states on a smoothstep path over the rough move time, controls
          by inverse dynamics along it (clipped to the bounds);
        - ``simulated``: the same controls, states simulated from x_0 by the RK4 map;
        - ``bang-bang``: each joint pushed towards its goal with its spare torque for the
          first half and braked for the second (gravity held at the start), simulated;
        - ``random``: seeded uniform random controls within the bounds, dt from the rough
          move time, states on the smoothstep path.
        """
        N, m = self.N, self.m
        if name == "paper":
            return self.paper_guess()
        dt = self._dt_guess()
        at = self._smooth_path(dt)
        q, v, _ = at(np.arange(1, N) / N)
        X_path = self.clip_states(np.hstack([q, v]))
        if name == "interpolated":
            return self.pack(self._inverse_dynamics(dt), X_path, dt)
        if name == "simulated":
            U = self._inverse_dynamics(dt)
            return self.pack(U, self.clip_states(self._simulate(U, dt)), dt)
        if name == "bang-bang":
            robot = self.problem.robot
            g = np.asarray(robot.gravity_torque(self.x0[:m]))
            ul, uu = self.problem.u_lower, self.problem.u_upper
            sign = np.sign(self.xf[:m] - self.x0[:m])
            push = np.where(sign >= 0, uu - g, ul - g) * 0.8
            U = np.array([g + (push if k < N / 2 else -push) for k in range(N)])
            U = np.clip(U, ul, uu)
            return self.pack(U, self.clip_states(self._simulate(U, dt)), dt)
        if name == "random":
            rng = np.random.default_rng(seed)
            U = rng.uniform(self.problem.u_lower, self.problem.u_upper, size=(N, m))
            return self.pack(U, X_path, dt)
        raise ValueError(f"unknown start {name!r}")

    def solver(self, hessian: str, compiled: bool, tol: float = 1e-8, max_iter: int = 3000,
               max_wall_time: float | None = None,
               max_cpu_time: float | None = None) -> ca.Function:
        opts = {
            "ipopt.tol": tol,
            "ipopt.max_iter": max_iter,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "print_time": False,
            "ipopt.hessian_approximation": hessian,
        }
        if max_wall_time is not None:
            opts["ipopt.max_wall_time"] = float(max_wall_time)
        if max_cpu_time is not None:
            opts["ipopt.max_cpu_time"] = float(max_cpu_time)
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
    res = solver(x0=w0, lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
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
        defect=float(np.max(np.abs(np.asarray(res["g"]).ravel()[: tr.nx * tr.N]))),
        path_violation=path_violation(tr, res["g"]),
    )


def path_violation(tr: Transcription, g) -> float:
    """Largest excess of the substep rows of g over their bounds (0 for knots only)."""
    if tr.samples == "knots" or np.isscalar(tr.lbg):
        return 0.0
    nd = tr.nx * tr.N  # the defects come first
    g = np.asarray(g, dtype=float).ravel()[nd:]
    return float(max(0.0, np.max(np.maximum(g - tr.ubg[nd:], tr.lbg[nd:] - g))))


# --------------------------------------------------------------------------- multi-start
def solve_best_of(problem: tocopt.TimeOptimalProblem, starts=("paper", "interpolated", "simulated"),
                  *, q_bounds=None, v_limit=None, hessian: str = "limited-memory",
                  tol: float = 1e-8, max_iter: int = 1000, max_wall_time: float | None = 600.0,
                  max_cpu_time: float | None = None, coarse: bool = False, seed: int = 0,
                  f: ca.Function | None = None, log=print, samples: str = "knots",
                  refine_hessian: str | None = None, resume: dict | None = None) -> dict:
    """CasADi + IPOPT (interpreted) from several starts, the best kept.

    The RK4 substep count M follows tocopt's published rule, ``problem.substeps(dt)``:
    every start is solved with M at the rough dt guess; if M at the best optimum's dt
    differs, the best is re-solved from its own answer with that M, until M is
    consistent (at most 4 rounds), so that the kept answer solves the same discrete
    problem as tocopt (same N, dt bounds, torque bounds, RK4 substeps). With ``coarse``
    the starts are solved with fewer substeps (h lambda <= 2, at most 8 ms) and only the
    best is re-solved with tocopt's M. ``samples`` (``"knots"`` or ``"substeps"``) says
    where ``q_bounds`` / ``v_limit`` hold (:class:`Transcription`); with ``"substeps"``
    they hold at every RK4 substep of the M in use, so the kept answer (tocopt's M) is
    bounded where tocopt's constraint rows sample the motion. ``refine_hessian`` (default:
    ``hessian``) is the Hessian of the re-solves with tocopt's M: with the bounds at
    every substep, limited-memory re-solves from the coarse answer stalled (UR5: 1000
    iterations at 0.3562 s), the exact Hessian converges. ``resume`` (a previous ``best``:
    ``U``, ``dt``, ``start``) skips the starts and re-solves from that answer with
    tocopt's M at its dt (knot states simulated from it).

    Returns a plain dict: ``best`` (the kept run) and ``runs`` (every run), each with
    start, M, t_final, dt, iterations, status, success, wall [s], defect and the controls.
    """
    f = f if f is not None else dynamics_function(problem.robot)
    probe = Transcription(problem, f, 2, q_bounds, v_limit)
    dt0 = probe._dt_guess()
    if coarse:
        # The starts run on a coarser RK4 (h lambda <= 2, inside RK4's stability bound
        # 2.78, substeps <= 8 ms): several times cheaper; the best is then re-solved from
        # its answer with tocopt's substep count, which is the answer kept.
        h = 0.008 if problem.stiffness <= 0 else min(0.008, 2.0 / problem.stiffness)
        M = max(2, int(np.ceil(dt0 / h)))
    else:
        M = problem.substeps(dt0)
    runs = []

    def one(tr, label, w0, hess=hessian):
        t, c = time.perf_counter(), time.process_time()
        solver = tr.solver(hess, False, tol, max_iter=max_iter, max_wall_time=max_wall_time,
                           max_cpu_time=max_cpu_time)
        out = run_ipopt(solver, tr, w0)
        # construction included (interpreted: small); CPU time is what a loaded machine
        # does not distort
        out["wall"] = time.perf_counter() - t
        out["cpu"] = time.process_time() - c
        out.update(start=label, M=tr.M, hessian=hess)
        runs.append(out)
        log(f"    {label:>22s}: M = {tr.M:3d}, t_f = {out['t_final']:.6f} s, "
            f"{out['iterations']:4d} iterations, {out['wall']:6.1f} s, {out['status']}"
            + (f", substep excess {out['path_violation']:.1e}" if tr.samples != "knots" else ""))
        return out

    def score(r):  # feasible answers first, then the shortest time
        ok = r["success"] or (r["defect"] < 1e-6 and r["path_violation"] < 1e-6)
        return (0 if ok else 1, r["t_final"])

    if resume is None:
        tr = Transcription(problem, f, M, q_bounds, v_limit, samples)
        for k, name in enumerate(starts):
            try:
                w0 = tr.start(name, seed=seed + k)
            except FloatingPointError as exc:
                log(f"    {name:>22s}: no start ({exc})")
                continue
            one(tr, name, w0)
        best = min(runs, key=score)
    else:
        U0 = np.asarray(resume["U"], dtype=float)
        dt_r = float(resume["dt"])
        M_r = problem.substeps(dt_r)
        tr = Transcription(problem, f, M_r, q_bounds, v_limit, samples)
        X = tr.clip_states(tr._simulate(U0, dt_r))
        label = str(resume["start"]).split(" (M =")[0]
        best = one(tr, f"{label} (M = {M_r}, resumed)", tr.pack(U0, X, dt_r),
                   refine_hessian or hessian)
    for _ in range(4):
        M_best = problem.substeps(best["dt"])
        if M_best == best["M"]:
            break
        tr = Transcription(problem, f, M_best, q_bounds, v_limit, samples)
        X = tr.clip_states(best["X"])
        refined = one(tr, f"{best['start']} (M = {M_best})", tr.pack(best["U"], X, best["dt"]),
                      refine_hessian or hessian)
        if score(refined)[0] == 1:  # the re-solve failed: keep the previous answer
            break
        best = refined
    return {"best": best, "runs": runs}


def dense_check(robot: tocopt.Robot, x0, xf, U, dt, q_bounds=None, v_limit=None,
                points: int = 20) -> dict:
    """DOP853 re-simulation (rtol 1e-11, atol 1e-12) sampled ``points`` times per interval.

    Returns the final-state gaps and, where bounds are given, the largest range
    violation [rad] and the peak |v| / v_limit per joint, over the samples.
    """
    model, data = robot.model, robot.model.createData()
    m = robot.nq
    K = np.asarray(robot.friction, dtype=float)
    x = np.asarray(x0, dtype=float).copy()
    samples = [x[None, :]]
    for u in np.asarray(U, dtype=float):

        def rhs(_t, y, u=u):
            q, v = y[:m], y[m:]
            return np.concatenate([v, pin.aba(model, data, q, v, u - K * v)])

        ts = np.linspace(0.0, dt, points + 1)[1:]
        sol = solve_ivp(rhs, (0.0, dt), x, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=ts)
        samples.append(sol.y.T)
        x = sol.y[:, -1]
    S = np.vstack(samples)
    gap = x - np.asarray(xf, dtype=float)
    out = {"final_q_error": float(np.max(np.abs(gap[:m]))),
           "final_v_error": float(np.max(np.abs(gap[m:])))}
    if q_bounds is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in q_bounds)
        viol = np.maximum(S[:, :m] - hi, lo - S[:, :m]).max(axis=0)
        out["range_violation_rad"] = [float(max(0.0, x)) for x in viol]
    if v_limit is not None:
        out["peak_speed_over_limit"] = [float(x) for x in
                                        np.abs(S[:, m:]).max(axis=0) / np.asarray(v_limit)]
    return out


# --------------------------------------------------------------------------- limits cases
def _deg(values):
    return np.deg2rad(np.asarray(values, dtype=float))


def limits_cases() -> dict:
    """The knot-bounded moves of the joint-limits work: problem, q bounds, speed limits."""
    cases = {}
    robot = tocopt.Robot.from_example_robot_data("ur5", friction=0.5)
    q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])  # examples/ur5_move.py
    qf = q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])
    cases["ur5"] = dict(
        problem=tocopt.TimeOptimalProblem(robot, q0, qf, N=10, dt_bounds=(0.005, 0.25)),
        q_bounds=(robot.position_lower, robot.position_upper),
        v_limit=np.array(robot.model.velocityLimit, dtype=float),
        what="examples/ur5_move.py (friction 0.5, N = 10), URDF ranges and speeds at the knots",
    )
    robot = tocopt.Robot.from_example_robot_data("panda", friction=0.5)
    q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])
    qf = np.array([1.0, 0.3, 0.2, -1.5, 0.3, 2.4, 0.5])
    cases["panda"] = dict(
        problem=tocopt.TimeOptimalProblem(robot, q0, qf, N=20, dt_bounds=(0.005, 0.25)),
        q_bounds=(robot.position_lower, robot.position_upper),
        v_limit=np.array(robot.model.velocityLimit, dtype=float),
        what="Panda (fingers locked, friction 0.5, N = 20), URDF ranges and speeds at the knots",
    )
    problem = example_problem("mk2")
    lo = _deg([0, -90, 0, -90, -90])
    hi = _deg([90, 0, 90, 90, 90])
    cases["mk2-ranges"] = dict(
        problem=problem,
        q_bounds=(lo, hi),
        v_limit=np.array(problem.robot.model.velocityLimit, dtype=float),
        what="MK2 paper case with ranges that forbid overshoot (q1, q3 in [0, 90], q2 in "
             "[-90, 0], q4, q5 in [-90, 90] deg) and the URDF speeds (100 rad/s) at the knots",
    )
    return cases


def write_json(path: Path, data) -> None:
    import json

    from tocopt.io.atomic import atomic_write
    from tocopt.io.json_values import plain

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda fh: fh.write(json.dumps(plain(data, nonfinite_as_none=True), indent=1) + "\n"))


def limits_main(args) -> int:
    import json

    out = Path(args.output)
    done = json.loads(out.read_text()) if out.is_file() else {}
    done.setdefault("cases", {})
    done["about"] = (
        "CasADi + IPOPT (interpreted, limited-memory Hessian unless a case's 'hessian' "
        "says otherwise, tol %g) on tocopt's discrete "
        "problem (same N, dt bounds, torque bounds, RK4 with tocopt's substep rule at the "
        "optimum), multiple shooting with a hard terminal constraint, joint ranges and "
        "speed limits bounding the knot states x_1..x_{N-1} (cases 'ur5', 'panda', "
        "'mk2-ranges': --samples knots) or also the state after every RK4 substep of "
        "every interval, where tocopt's constraint rows sample the motion (cases "
        "'<name>-substeps': --samples substeps); best of the starts listed; "
        "written by benchmarks/ipopt_baseline.py --limits" % args.tol
    )
    done["machine"] = machine()
    cases = limits_cases()
    names = args.only or list(cases)
    for base in names:
        case = cases[base]
        name = base if args.samples == "knots" else f"{base}-substeps"
        previous = done["cases"].get(name)
        if args.resume:
            if previous is None:
                print(f"{name}: not in {out}, nothing to resume")
                continue
            previous = dict(previous, U=previous["controls"])
        elif name in done["cases"] and not args.force:
            print(f"{name}: already in {out}, skipped (--force to redo)")
            continue
        what = case["what"]
        if args.samples == "substeps":
            what = what.replace("at the knots", "at every RK4 substep (the knots among them)")
        problem = case["problem"]
        print(f"## {name}: {what}")
        t = time.perf_counter()
        res = solve_best_of(problem, tuple(args.starts), q_bounds=case["q_bounds"],
                            v_limit=case["v_limit"], tol=args.tol,
                            max_wall_time=None, max_cpu_time=args.max_cpu_time,
                            coarse=True, samples=args.samples,
                            refine_hessian=args.refine_hessian,
                            resume=previous if args.resume else None)
        if args.resume:  # the runs that made the resumed answer stay in the record
            new = res["best"]
            feasible = new["defect"] < 1e-6 and new["path_violation"] < 1e-6
            if not (new["success"] or (feasible and new["t_final"] <= previous["t_final"])):
                print(f"  resumed re-solve ended {new['status']} at t_f = {new['t_final']:.6f} s "
                      f"(defect {new['defect']:.1e}, substep excess "
                      f"{new['path_violation']:.1e}): the record is kept")
                continue
            res["runs"] = previous["runs"] + res["runs"]
        best = res["best"]
        chk = dense_check(problem.robot, problem.x0, problem.xf, best["U"], best["dt"],
                          case["q_bounds"], case["v_limit"])
        ok = [r for r in res["runs"] if r["success"]]
        keys = ("start", "M", "t_final", "dt", "iterations", "status", "success", "wall",
                "cpu", "defect") + (("path_violation", "hessian") if args.samples != "knots" else ())
        distinct = sorted({round(r["t_final"], 6) for r in ok})
        done["cases"][name] = dict(
            what=what,
            samples=args.samples,
            N=problem.N, dt_bounds=problem.dt_bounds,
            q0=problem.x0[: problem.m], qf=problem.xf[: problem.m],
            friction=problem.robot.friction,
            q_lower=case["q_bounds"][0], q_upper=case["q_bounds"][1], v_limit=case["v_limit"],
            t_final=best["t_final"], dt=best["dt"], start=best["start"], M=best["M"],
            hessian=best["hessian"],
            iterations=best["iterations"], status=best["status"], wall_s=best["wall"], cpu_s=best["cpu"],
            ipopt_total_wall_s=time.perf_counter() - t
            + (previous["ipopt_total_wall_s"] if args.resume else 0.0),
            distinct_optima_s=distinct,
            dop853=chk,
            controls=best["U"],
            runs=[{k: r.get(k) for k in keys} for r in res["runs"]],
        )
        record = done["cases"][name]
        if out.is_file():  # another run may have written other cases meanwhile: keep them
            done = dict(json.loads(out.read_text()), about=done["about"], machine=done["machine"])
            done.setdefault("cases", {})[name] = record
        write_json(out, done)
        print(f"  best: t_f = {best['t_final']:.6f} s ({best['start']}, {best['iterations']} "
              f"iterations, {best['wall']:.1f} s, {best['status']}); DOP853 final gap "
              f"{chk['final_q_error']:.1e} rad / {chk['final_v_error']:.1e} rad/s; peak "
              f"|v|/limit between knots {max(chk['peak_speed_over_limit']):.3f}; worst range "
              f"violation between knots {max(chk['range_violation_rad']):.1e} rad")
    return 0


# the four IPOPT variants: Hessian, and whether CasADi compiles the derivatives with gcc
VARIANT_NAMES = {
    "exact-interpreted": ("exact", False),
    "limited-memory-interpreted": ("limited-memory", False),
    "exact-compiled": ("exact", True),
    "limited-memory-compiled": ("limited-memory", True),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing (median)")
    ap.add_argument("--tol", type=float, default=1e-8, help="IPOPT tol")
    ap.add_argument("--variants", nargs="+", choices=VARIANT_NAMES, default=list(VARIANT_NAMES),
                    help="the IPOPT variants to time (default: all four; 'limited-memory-compiled' "
                         "alone skips the 10 minutes of gcc on the exact Hessian)")
    ap.add_argument("--limits", action="store_true",
                    help="instead: the knot-bounded UR5, Panda and MK2-ranges moves, best of "
                         "several starts, written to --output")
    ap.add_argument("--only", nargs="*", help="with --limits: these cases (ur5 panda mk2-ranges)")
    ap.add_argument("--samples", choices=("knots", "substeps"), default="knots",
                    help="with --limits: bound q, v at the interior knots only (cases 'ur5', "
                         "...) or also after every RK4 substep (cases 'ur5-substeps', ...)")
    ap.add_argument("--force", action="store_true", help="with --limits: redo finished cases")
    ap.add_argument("--starts", nargs="*", default=["paper", "interpolated", "simulated"],
                    help="with --limits: the starts (paper interpolated simulated bang-bang random)")
    ap.add_argument("--refine-hessian", choices=("exact", "limited-memory"), default=None,
                    help="with --limits: IPOPT's Hessian for the re-solve with tocopt's M "
                         "(default: limited-memory, as the starts)")
    ap.add_argument("--resume", action="store_true",
                    help="with --limits: re-solve each recorded case from its recorded answer "
                         "with tocopt's M (e.g. with --refine-hessian exact after a "
                         "limited-memory re-solve stopped at its cap), the earlier runs kept")
    ap.add_argument("--max-cpu-time", type=float, default=600.0,
                    help="with --limits: IPOPT's CPU-time cap per start [s]")
    ap.add_argument("--output", default=str(ROOT / "benchmarks" / "results" / "limits_ipopt.json"))
    args = ap.parse_args(argv)
    if args.limits:
        return limits_main(args)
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
    variants = [VARIANT_NAMES[name] for name in VARIANT_NAMES if name in args.variants]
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
        reference = ("exact", True) if ("exact", True) in variants else variants[-1]
        warm = run_ipopt(solvers[reference], tr, tr.pack(sol.controls, Xs, sol.dt))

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
        parts = []
        if (hess, True) in variants:
            tc = median(times[hess, True])[0]
            parts.append(f"tocopt / IPOPT-compiled = {t_toc / tc:.3g}")
        if (hess, False) in variants:
            ti = median(times[hess, False])[0]
            parts.append(f"tocopt / IPOPT-interpreted = {t_toc / ti:.3g}")
        if (hess, True) in variants and (hess, False) in variants:
            parts.append(f"(compiled is {ti / tc:.1f}x faster than interpreted)")
        if (hess, True) in variants:
            parts.append(f"compile time {build[hess, True]:.1f} s = {build[hess, True] / tc:.0f} solves")
        if parts:
            print(f"Hessian {hess:14s}: " + ", ".join(parts))

    # ---- agreement
    best = results[reference]
    label = f"{reference[0]}, {'compiled' if reference[1] else 'interpreted'}"
    print("\n## Agreement")
    print(f"t_f: IPOPT ({label}) {best['t_final']:.9f} s, tocopt {sol.t_final:.9f} s, "
          f"difference tocopt - IPOPT = {sol.t_final - best['t_final']:+.2e} s "
          f"({(sol.t_final - best['t_final']) / best['t_final']:+.1e} relative); dt "
          f"{best['dt']:.9f} vs {sol.dt:.9f} s")
    du = np.max(np.abs(best["U"] - np.asarray(sol.controls)))
    print(f"controls: max |u_IPOPT - u_tocopt| = {du:.2e} N m; IPOPT shooting defect "
          f"(RK4, M = {M}) {best['defect']:.1e}; tocopt final-state error (its own check) "
          f"{sol.final_state_error.max:.1e}")
    if ("limited-memory", True) in variants and reference != ("limited-memory", True):
        lm = results["limited-memory", True]
        print(f"limited-memory vs exact: t_f differs by {lm['t_final'] - best['t_final']:+.2e} s, "
              f"max |du| = {np.max(np.abs(lm['U'] - best['U'])):.2e} N m")
    print(f"IPOPT ({label}) started from tocopt's solution: t_f = {warm['t_final']:.9f} s, "
          f"{warm['iterations']} iterations, {warm['status']}, max |u - u_IPOPT| = "
          f"{np.max(np.abs(warm['U'] - best['U'])):.2e} N m")
    print(f"\ntotal run time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
