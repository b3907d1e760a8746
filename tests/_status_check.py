"""Independent checks of what a solve reports, for the robustness tests.

``dop853_final_state`` integrates piecewise-constant torques with scipy's DOP853 straight
from Pinocchio's ABA and the robot's friction (``M a + C v + g = u - K v``), without any
of tocopt's integration code. ``assert_status_consistent`` holds a returned
:class:`tocopt.Solution` to its own status:

- CONVERGED  => the re-simulated final state is within the tolerances;
- STALLED / UNREACHABLE (the switching rule terminated at the largest penalty weight)
  => the re-simulated final state is *not* within the tolerances.

MAX_ITERATIONS and INTERRUPTED claim nothing about the residual.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.integrate import solve_ivp

import tocopt

# Two DOP853 runs at rtol 1e-10 / 1e-11 agree to ~1e-9 rad: below that a comparison with
# the tolerance 1e-4 cannot tell the two answers apart.
SLACK = 1e-8


def dop853_final_state(robot, x0, controls, dt, rtol=1e-11, atol=1e-12) -> np.ndarray:
    """x(N dt) for controls (N, m) held on intervals of width dt, by DOP853."""
    model = robot.model
    data = model.createData()
    K = np.array(robot.friction, dtype=float)
    m = model.nv
    x = np.array(x0, dtype=float)
    for k, u in enumerate(np.asarray(controls, dtype=float)):

        def f(_t, y, u=u):
            q, v = y[:m], y[m:]
            a = pin.aba(model, data, q, v, u - K * v)
            return np.concatenate((v, a))

        sol = solve_ivp(f, (k * dt, (k + 1) * dt), x, method="DOP853", rtol=rtol, atol=atol)
        assert sol.success, sol.message
        x = sol.y[:, -1]
    return x


def resimulated_error(problem, sol) -> tuple[float, float, np.ndarray]:
    """(max position error [rad], max velocity error [rad/s], residual) of ``sol`` by
    DOP853, against ``problem.xf``."""
    x = dop853_final_state(problem.robot, problem.x0, sol.controls, sol.dt)
    r = x - np.array(problem.xf)
    m = problem.m
    return float(np.max(np.abs(r[:m]))), float(np.max(np.abs(r[m:]))), r


def assert_status_consistent(problem, sol, settings=None) -> tuple[float, float]:
    """Check the status of ``sol`` against an independent DOP853 re-simulation; returns
    the (position, velocity) errors."""
    pen = (settings or tocopt.SolverSettings()).penalty
    pos, vel, _ = resimulated_error(problem, sol)
    within = pos <= pen.tol_position + SLACK and vel <= pen.tol_velocity + SLACK
    outside = pos > pen.tol_position - SLACK or vel > pen.tol_velocity - SLACK
    if sol.status is tocopt.Status.CONVERGED:
        assert within, (
            f"status CONVERGED but the re-simulated final state is off by {pos:.3g} rad, "
            f"{vel:.3g} rad/s (tolerances {pen.tol_position:g}, {pen.tol_velocity:g})"
        )
    if sol.status in (tocopt.Status.STALLED, tocopt.Status.UNREACHABLE):
        assert outside, (
            f"status {sol.status} but the re-simulated final state is within tolerance "
            f"({pos:.3g} rad, {vel:.3g} rad/s)"
        )
    # the solution's own report must agree with the independent re-simulation
    assert abs(sol.final_state_error.position - pos) <= 1e-6 + 1e-6 * pos
    assert abs(sol.final_state_error.velocity - vel) <= 1e-6 + 1e-6 * vel
    return pos, vel


def objective(problem, controls, dt, weights) -> float:
    """J = N dt + |x_N - x_f|_Q^2 with Q = diag(weights), x_N by the problem's rollout."""
    r = problem.final_state(controls, dt) - np.array(problem.xf)
    return float(problem.N * dt + r @ (np.asarray(weights, dtype=float) * r))
