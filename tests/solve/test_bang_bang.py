"""Known answers: one joint, rest to rest, bounded torque |u| <= U.

The joint turns about a vertical axis (gravity along the axis does no work), state
x = [q, v], inertia I about the axis, viscous friction K:

    I q'' = u - K q'

(a) K = 0, the double integrator. The continuous time-optimal control is bang-bang with
    one switch at mid-time, ``t_f = 2 sqrt(D I / U)`` for a distance D. With N even the
    switch falls on an interval boundary (+U on the first N/2 intervals, -U on the rest),
    so the optimum of the piecewise-constant problem equals the continuous one exactly,
    and the solver must match ``2 sqrt(D I / U)`` to 1e-4 relative. Checked through the
    URDF path (``tocopt.Robot.from_urdf``) and through ``tocopt.ODESystem``.

(b) K > 0. The continuous optimum is still bang-bang with one switch (a linear system
    with real eigenvalues 0 and -K/I), but the switch is not at mid-time: friction helps
    the braking, so the deceleration arc is shorter than the acceleration arc. With
    ``a = K / I`` and ``v_max = U / K``, accelerating for t1 from rest gives
    ``v1 = v_max (1 - exp(-a t1))``, ``q1 = v_max (t1 - (1 - exp(-a t1)) / a)``; braking
    with -U stops after ``t2 = ln((v1 + v_max) / v_max) / a`` having covered
    ``v1 / a - v_max t2``. ``q1 + v1 / a - v_max t2 = D`` is solved for t1 by brentq.
    The switch at ``t1 / (t1 + t2)`` is not a multiple of 1/N, so the discrete optimum of
    the piecewise-constant problem is longer than the continuous one. **The solver is
    compared with the discrete optimum**, obtained independently of tocopt from the exact
    zero-order-hold map of this linear system (closed-form exponentials): for a given dt,
    the largest s such that ``s x_f`` is reachable with |u_k| <= U is a linear program
    (scipy linprog); the minimum dt is the first root of ``s(dt) = 1`` (brentq). The
    continuous optimum is checked to be below it, by a margin that shows the switch is
    off the grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq, linprog

import tocopt

from _reference import first_root_on_grid, resimulated_final_state, single_joint_urdf, zoh_map

N = 20
U_MAX = 1.0  # N m
INERTIA = 0.05  # kg m^2 about the joint axis
DISTANCE = 1.0  # rad
FRICTION = 0.35  # N m s/rad, case (b): a = K / I = 7 1/s, a t_f ~ 3.8; switch at 16.46 / 20
DT_BOUNDS = (0.005, 0.25)


def double_integrator_time(D: float, inertia: float, umax: float) -> float:
    return 2.0 * math.sqrt(D * inertia / umax)


def friction_bang_bang(D: float, inertia: float, K: float, umax: float) -> tuple[float, float]:
    """Continuous rest-to-rest minimum time with viscous friction: (t_f, switch time)."""
    a, vmax = K / inertia, umax / K

    def braking(t1):
        v1 = vmax * (1.0 - math.exp(-a * t1))
        q1 = vmax * (t1 - (1.0 - math.exp(-a * t1)) / a)
        t2 = math.log((v1 + vmax) / vmax) / a
        return t2, q1 + v1 / a - vmax * t2

    t1 = brentq(lambda t: braking(t)[1] - D, 1e-9, 100.0, xtol=1e-15, rtol=1e-15)
    return t1 + braking(t1)[0], t1


def reach_scale(dt: float, xf: np.ndarray, inertia: float, K: float, umax: float, n: int) -> float:
    """Largest s with s xf = sum_k Phi^(n-1-k) Gamma u_k, |u_k| <= umax (from rest)."""
    Phi, Gamma = zoh_map(dt, inertia, K)
    cols, P = [], np.eye(2)
    for _ in range(n):
        cols.append(P @ Gamma)
        P = P @ Phi
    G = np.array(cols[::-1]).T  # column k: Phi^(n-1-k) Gamma
    A_eq = np.hstack((G, -xf[:, None]))
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(c, A_eq=A_eq, b_eq=np.zeros(2),
                  bounds=[(-umax, umax)] * n + [(0, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


def discrete_min_time(D: float, inertia: float, K: float, umax: float, n: int) -> float:
    """Minimum N dt of the piecewise-constant problem on n equal intervals (exact map)."""
    xf = np.array([D, 0.0])
    g = lambda dt: reach_scale(dt, xf, inertia, K, umax, n) - 1.0  # noqa: E731
    grid = np.linspace(0.2, 3.0, 57) * (double_integrator_time(D, inertia, umax) / n)
    return n * first_root_on_grid(g, grid)


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def urdf_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("single_joint")


def _check(problem, sol):
    """Converged, and the goal reached when re-simulated with DOP853 independently."""
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    x_end = resimulated_final_state(problem, sol.controls, sol.dt)
    assert np.all(np.abs(x_end - np.array(problem.xf)) <= 1e-4), x_end


# --------------------------------------------------------------------------- (a)
def test_double_integrator_urdf_matches_analytic(urdf_dir):
    robot = tocopt.Robot.from_urdf(single_joint_urdf(urdf_dir / "free.urdf", INERTIA, U_MAX, 0.0))
    assert robot.mass_matrix([0.3])[0, 0] == pytest.approx(INERTIA, rel=1e-12)
    assert np.allclose(robot.gravity_torque([0.3]), 0.0)
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [DISTANCE], N=N, dt_bounds=DT_BOUNDS)
    sol = tocopt.solve(problem)
    _check(problem, sol)
    t_exact = double_integrator_time(DISTANCE, INERTIA, U_MAX)
    assert sol.t_final == pytest.approx(t_exact, rel=1e-4)
    # the discrete optimum: +U on the first half, -U on the second
    expected = np.where(np.arange(N) < N // 2, U_MAX, -U_MAX)
    assert np.allclose(sol.controls[:, 0], expected, atol=1e-2 * U_MAX)
    # the LP reference agrees with the closed form on the discrete problem too
    assert discrete_min_time(DISTANCE, INERTIA, 0.0, U_MAX, N) == pytest.approx(t_exact, rel=1e-9)


def test_double_integrator_odesystem_matches_analytic():
    inv = 1.0 / INERTIA
    system = tocopt.ODESystem(
        f=lambda x, u: np.array([x[1], inv * u[0]]),
        jacobian=lambda x, u: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [inv]])),
        state_dim=2, control_dim=1, control_lower=[-U_MAX], control_upper=[U_MAX],
        name="double integrator",
    )
    D = 2.5
    problem = tocopt.TimeOptimalProblem.from_states(system, [0.0, 0.0], [D, 0.0], N=N,
                                                    dt_bounds=DT_BOUNDS)
    sol = tocopt.solve(problem)
    _check(problem, sol)
    assert sol.t_final == pytest.approx(double_integrator_time(D, INERTIA, U_MAX), rel=1e-4)


# --------------------------------------------------------------------------- (b)
def test_friction_references_are_consistent():
    """The closed-form continuous optimum and the LP discrete optimum, against each other
    and against simple facts (no solver involved)."""
    t_cont, t_switch = friction_bang_bang(DISTANCE, INERTIA, FRICTION, U_MAX)
    # friction makes it slower than the frictionless move, and braking is shorter
    assert t_cont > double_integrator_time(DISTANCE, INERTIA, U_MAX)
    assert t_switch / t_cont > 0.5
    # the switch is not on the N = 20 grid: at least a quarter interval away from it
    frac = (t_switch / t_cont) * N
    assert abs(frac - round(frac)) > 0.25
    # so the discrete optimum is longer, by far more than the 1e-4 the solver is held to
    t_disc = discrete_min_time(DISTANCE, INERTIA, FRICTION, U_MAX, N)
    assert t_cont * (1 + 1e-3) < t_disc < t_cont * 1.02
    # a fine grid converges to the continuous optimum
    t_fine = discrete_min_time(DISTANCE, INERTIA, FRICTION, U_MAX, 400)
    assert t_cont <= t_fine < t_disc
    assert t_fine == pytest.approx(t_cont, rel=2e-4)
    # the continuous bang-bang control, applied through the exact map, reaches the goal
    a, vmax = FRICTION / INERTIA, U_MAX / FRICTION
    v1 = vmax * (1 - math.exp(-a * t_switch))
    t2 = t_cont - t_switch
    assert -vmax + (v1 + vmax) * math.exp(-a * t2) == pytest.approx(0.0, abs=1e-12)


def test_friction_urdf_matches_discrete_optimum(urdf_dir):
    robot = tocopt.Robot.from_urdf(
        single_joint_urdf(urdf_dir / "friction.urdf", INERTIA, U_MAX, FRICTION)
    )
    assert robot.friction[0] == FRICTION
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [DISTANCE], N=N, dt_bounds=DT_BOUNDS)
    sol = tocopt.solve(problem)
    _check(problem, sol)
    t_disc = discrete_min_time(DISTANCE, INERTIA, FRICTION, U_MAX, N)
    t_cont, t_switch = friction_bang_bang(DISTANCE, INERTIA, FRICTION, U_MAX)
    assert sol.t_final == pytest.approx(t_disc, rel=1e-4)
    assert sol.t_final > t_cont
    # the structure of the discrete optimum: +U, then one interval in between, then -U
    u = sol.controls[:, 0]
    k = int(np.argmax(u < U_MAX * (1 - 1e-3)))
    assert np.allclose(u[:k], U_MAX, atol=1e-3)
    assert np.allclose(u[k + 1:], -U_MAX, atol=1e-3)
    assert k == int(t_switch / t_cont * N)
