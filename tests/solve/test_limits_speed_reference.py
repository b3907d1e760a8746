"""Known answers with a speed limit: one joint, no friction, no gravity, |u| <= U,
|v| <= vmax, rest to rest over a distance D.

Continuous optimum (accelerate at +U to vmax, cruise at vmax, brake at -U), when the
bang-bang peak speed ``sqrt(D U / I)`` is above vmax:

    t_f = D / vmax + vmax I / U.

Discrete optimum (N equal intervals, piecewise-constant u): the velocity is linear on
each interval, so ``|v| <= vmax`` at the knots is ``|v| <= vmax`` everywhere, and for a
given dt the largest s such that ``s x_f`` is reachable is a linear program on the exact
zero-order-hold map (tests/test_bang_bang.py's, with one speed row per knot and sign);
the minimum dt is the first root of ``s(dt) = 1``. Both are independent of tocopt.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

import tocopt
from _reference import first_root_on_grid, single_joint_urdf, zoh_map

# whole solves (see tests/conftest.py: `pytest -m 'not slow'` is the quick loop)
pytestmark = pytest.mark.slow

INERTIA = 0.05  # kg m^2
U_MAX = 1.0  # N m
DISTANCE = 1.0  # rad
V_MAX = 2.5  # rad/s; the unconstrained peak would be sqrt(D U / I) = 4.47 rad/s
DT_BOUNDS = (0.0005, 0.25)


def cruise_time(D, inertia, umax, vmax):
    assert math.sqrt(D * umax / inertia) > vmax
    return D / vmax + vmax * inertia / umax


def reach_scale_speed(dt, D, inertia, umax, vmax, n):
    """Largest s with (s D, 0) reachable from rest in n steps, |u_k| <= umax and
    |v_j| <= vmax at every knot j = 1..n (exact ZOH map, K = 0)."""
    Phi, Gamma = zoh_map(dt, inertia, 0.0)
    cols, P = [], np.eye(2)
    for _ in range(n):
        cols.append(P @ Gamma)
        P = P @ Phi
    G = np.array(cols[::-1]).T
    xf = np.array([D, 0.0])
    A_eq = np.hstack((G, -xf[:, None]))
    # v_j = sum_{k < j} Gamma_v u_k (Phi's v row is [0, 1] without friction)
    V = np.tril(np.ones((n, n))) * Gamma[1]
    A_ub = np.vstack((np.hstack((V, np.zeros((n, 1)))), np.hstack((-V, np.zeros((n, 1))))))
    b_ub = np.full(2 * n, vmax)
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=np.zeros(2),
                  bounds=[(-umax, umax)] * n + [(0, None)], method="highs")
    assert res.status == 0, res.message
    return float(res.x[-1])


def discrete_min_time_speed(D, inertia, umax, vmax, n):
    t_c = cruise_time(D, inertia, umax, vmax)
    g = lambda dt: reach_scale_speed(dt, D, inertia, umax, vmax, n) - 1.0  # noqa: E731
    grid = np.linspace(0.9, 1.6, 36) * (t_c / n)
    return n * first_root_on_grid(g, grid)


@pytest.fixture(scope="module")
def robot(tmp_path_factory):
    path = single_joint_urdf(tmp_path_factory.mktemp("speed") / "joint.urdf", INERTIA, U_MAX, 0.0)
    return tocopt.Robot.from_urdf(path, velocity_limits=[V_MAX])


def _solve(robot, N):
    problem = tocopt.TimeOptimalProblem(robot, [0.0], [DISTANCE], N=N, dt_bounds=DT_BOUNDS)
    sol = tocopt.solve(problem, tocopt.SolverSettings(max_iterations=300))
    assert sol.status is tocopt.Status.CONVERGED, sol.message
    # the re-simulated motion (DOP853, 20 samples per interval) holds the limit
    assert sol.limits.peak_speed[0] <= V_MAX * (1 + 1e-3)
    return sol


def test_references_agree():
    """The LP's discrete optimum tends to the closed form as N grows, from above."""
    t_c = cruise_time(DISTANCE, INERTIA, U_MAX, V_MAX)
    t10 = discrete_min_time_speed(DISTANCE, INERTIA, U_MAX, V_MAX, 10)
    t40 = discrete_min_time_speed(DISTANCE, INERTIA, U_MAX, V_MAX, 40)
    assert t_c < t40 < t10
    assert t40 - t_c < 0.3 * (t10 - t_c)


@pytest.mark.parametrize("N", [10, 16])
def test_small_N_matches_the_discrete_lp(robot, N):
    sol = _solve(robot, N)
    t_lp = discrete_min_time_speed(DISTANCE, INERTIA, U_MAX, V_MAX, N)
    assert sol.t_final == pytest.approx(t_lp, rel=1e-4)
    # the speed limit binds (cruise)
    assert sol.limits.peak_speed[0] == pytest.approx(V_MAX, rel=1e-3)


def test_N200_matches_the_closed_form(robot):
    sol = _solve(robot, 200)
    t_c = cruise_time(DISTANCE, INERTIA, U_MAX, V_MAX)
    assert sol.t_final >= t_c * (1 - 1e-6)
    assert sol.t_final == pytest.approx(t_c, rel=5e-3)
