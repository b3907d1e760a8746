"""Independent references for the solver's answers.

``direct_min_time`` solves the same discrete problem as tocopt (the paper's Problem 2:
N piecewise-constant controls, one interval width dt) by a different method: scipy's
SLSQP on ``min N dt`` with the terminal state as a hard equality constraint
``x_N(p) = x_f`` (no penalty, no CG/Gauss-Newton, no line search of tocopt's), using only
the problem's rollout and its exact final-state Jacobian ``S = dx_N/dp``.

``gauss_newton_qp_value`` is that QP's objective, and ``bvls_gauss_newton_qp`` solves it with scipy's bounded least squares,
independently of proxsuite and of tocopt's interior point.

``resimulated_final_state`` re-integrates piecewise-constant controls with scipy's DOP853
directly from the problem's right-hand side, independently of the solver's own report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, lsq_linear, minimize


@dataclass
class DirectResult:
    t_final: float
    controls: np.ndarray
    dt: float
    constraint_violation: float  # max |x_N - x_f| (fixed-step map) at the end
    success: bool
    message: str
    iterations: int


def direct_min_time(problem, controls, dt, maxiter: int = 500, ftol: float = 1e-12) -> DirectResult:
    """SLSQP with ``x_N = x_f`` as a hard equality constraint, from (controls, dt).

    The variables are scaled to order one: ``z = [u / u_scale, dt / dt_scale]``.
    """
    N, m = problem.N, problem.m
    lo_u, hi_u = np.array(problem.u_lower), np.array(problem.u_upper)
    u_scale = np.tile(np.maximum(np.abs(lo_u), np.abs(hi_u)), N)
    dt_scale = float(dt)
    scale = np.concatenate((u_scale, [dt_scale]))
    xf = np.array(problem.xf)
    t_ref = N * dt_scale

    def unpack(z):
        p = z * scale
        return p[:-1].reshape(N, m), float(p[-1])

    cache: dict = {}

    def final_state(z):
        key = z.tobytes()
        if cache.get("x_key") != key:
            U, t = unpack(z)
            cache["x_key"], cache["x"] = key, problem.final_state(U, t)
        return cache["x"]

    def jacobian(z):
        key = z.tobytes()
        if cache.get("S_key") != key:
            U, t = unpack(z)
            xN, S = problem.final_state_jacobian(U, t)
            cache["S_key"], cache["S"] = key, S
            cache["x_key"], cache["x"] = key, xN
        return cache["S"]

    def objective(z):
        return N * z[-1] * dt_scale / t_ref

    def objective_grad(z):
        g = np.zeros_like(z)
        g[-1] = N * dt_scale / t_ref
        return g

    def cons(z):
        return final_state(z) - xf

    def cons_jac(z):
        return jacobian(z) * scale[None, :]

    lower = np.concatenate((np.tile(lo_u, N), [problem.dt_bounds[0]])) / scale
    upper = np.concatenate((np.tile(hi_u, N), [problem.dt_bounds[1]])) / scale
    z0 = np.clip(np.concatenate((np.ravel(controls), [dt])) / scale, lower, upper)
    res = minimize(
        objective, z0, jac=objective_grad, method="SLSQP",
        bounds=list(zip(lower, upper)),
        constraints=[{"type": "eq", "fun": cons, "jac": cons_jac}],
        options={"maxiter": maxiter, "ftol": ftol},
    )
    U, t = unpack(np.clip(res.x, lower, upper))
    viol = float(np.max(np.abs(problem.final_state(U, t) - xf)))
    return DirectResult(N * t, U, t, viol, bool(res.success), str(res.message), int(res.nit))


def resimulated_final_state(problem, controls, dt, rtol=1e-11, atol=1e-12) -> np.ndarray:
    """x_N by DOP853, one initial-value problem per interval, from the problem's f."""
    f = problem.workspace().dynamics.f
    x = np.array(problem.x0, dtype=float)
    for k, u in enumerate(np.asarray(controls, dtype=float)):
        sol = solve_ivp(lambda _t, y, u=u: f(y, u), (k * dt, (k + 1) * dt), x,
                        method="DOP853", rtol=rtol, atol=atol)
        assert sol.success, sol.message
        x = sol.y[:, -1]
    return x


def interpolate_controls(controls, factor: int) -> np.ndarray:
    """Piecewise-constant controls on a grid ``factor`` times finer (each repeated)."""
    return np.repeat(np.asarray(controls), factor, axis=0)


def gauss_newton_qp_value(dp, S, r, w, N, eps):
    """``N d_dt + |r + S dp|_Q^2 + eps |dp|^2``, the Gauss-Newton QP's objective."""
    y = r + S @ dp
    return N * dp[-1] + y @ (w * y) + eps * dp @ dp


def bvls_gauss_newton_qp(S, r, w, N, eps, lower, upper):
    """min N d_dt + |r + S dp|_Q^2 + eps |dp|^2 over the box, as bounded least squares:
    eps |dp|^2 + N d_dt = eps |dp + N / (2 eps) e_dt|^2 - const."""
    nv = S.shape[1]
    sq = np.sqrt(w)
    A = np.vstack((sq[:, None] * S, np.sqrt(eps) * np.eye(nv)))
    shift = np.zeros(nv)
    shift[-1] = N / (2.0 * eps)
    b = np.concatenate((-sq * r, -np.sqrt(eps) * shift))
    res = lsq_linear(A, b, bounds=(lower, upper), method="bvls", tol=1e-15, max_iter=100000)
    assert res.success
    return res.x


# ------------------------------------------------------------------ one joint, exactly
def single_joint_urdf(path, inertia: float, effort: float, damping: float):
    """One revolute joint about z (vertical: gravity does no work), the mass on the axis,
    so the joint-space inertia is exactly ``inertia``."""
    path.write_text(f"""<?xml version="1.0"?>
<robot name="single_joint">
  <link name="base_link"/>
  <joint name="joint" type="revolute">
    <parent link="base_link"/>
    <child link="rotor"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="{effort}" lower="-3.14159265359" upper="3.14159265359" velocity="100"/>
    <dynamics damping="{damping}" friction="0"/>
  </joint>
  <link name="rotor">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" izz="{inertia}"/>
    </inertial>
  </link>
</robot>
""")
    return path


# --------------------------------------------------------------------------- references


def zoh_map(dt: float, inertia: float, K: float):
    """Exact x_{k+1} = Phi x_k + Gamma u_k of I q'' = u - K q' over dt (u held)."""
    if K == 0.0:
        Phi = np.array([[1.0, dt], [0.0, 1.0]])
        Gamma = np.array([dt * dt / (2 * inertia), dt / inertia])
        return Phi, Gamma
    a = K / inertia
    e = math.exp(-a * dt)
    Phi = np.array([[1.0, (1.0 - e) / a], [0.0, e]])
    Gamma = np.array([(dt - (1.0 - e) / a) / K, (1.0 - e) / K])
    return Phi, Gamma


def first_root_on_grid(g, grid) -> float:
    """The first sign change of ``g`` from below along ``grid``, refined by brentq to
    machine precision (the smallest dt at which a discrete problem becomes reachable)."""
    values = [g(x) for x in grid]
    for lo, hi, glo, ghi in zip(grid, grid[1:], values, values[1:]):
        if glo < 0 <= ghi:
            return brentq(g, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps)
    raise AssertionError("goal not reachable on the dt grid")
