"""The initial-guess generators of tocopt.multistart.starts: within the bounds, deterministic, and
each what its docstring says (checked by forward dynamics and closed forms)."""

from __future__ import annotations

import numpy as np
import pytest

import tocopt
from tocopt.multistart import starts
from tocopt.problem.paper_cases import ROBOTS_DIR, example_problem


@pytest.fixture(scope="module")
def two_link():
    return tocopt.Robot.from_urdf(ROBOTS_DIR / "two_link.urdf", friction=0.0)


@pytest.fixture(scope="module")
def mk2_problem():
    return example_problem("mk2")


def _within(problem, U, dt):
    assert U.shape == (problem.N, problem.m)
    assert np.all(U >= problem.u_lower) and np.all(U <= problem.u_upper)
    assert problem.dt_bounds[0] <= dt <= problem.dt_bounds[1]


@pytest.mark.parametrize("name", ["paper", "interpolated", "projected", "bang-bang", "random:0",
                                  "random:7"])
def test_every_start_respects_the_bounds_and_is_deterministic(mk2_problem, name):
    U, dt = starts.make_start(mk2_problem, name)
    _within(mk2_problem, U, dt)
    U2, dt2 = starts.make_start(mk2_problem, name)
    np.testing.assert_array_equal(U, U2)
    assert dt == dt2


def test_random_starts_differ_by_seed(mk2_problem):
    U1, _ = starts.make_start(mk2_problem, "random:1")
    U2, _ = starts.make_start(mk2_problem, "random:2")
    assert not np.allclose(U1, U2)


def test_paper_start_is_the_solvers_default(mk2_problem):
    U, dt = starts.paper_start(mk2_problem)
    assert dt == mk2_problem.dt_bounds[0]
    assert np.all(U == 0.0)


def test_interpolated_start_follows_the_cubic_path_and_is_the_shortest_that_fits(two_link):
    problem = tocopt.TimeOptimalProblem(two_link, [0, 0], np.radians([90, 45]), N=20,
                                        dt_bounds=(0.005, 0.15))
    U, dt = starts.interpolated_start(problem)
    _within(problem, U, dt)
    T, N = problem.N * dt, problem.N
    dq = np.array(problem.xf[:2]) - np.array(problem.x0[:2])
    # forward dynamics (Pinocchio's ABA through tocopt's f) of each torque at the interval
    # midpoint of q = q0 + dq (3 tau^2 - 2 tau^3) gives back the path's acceleration
    f = problem.workspace().dynamics.f
    for k in range(N):
        tau = (k + 0.5) / N
        q = np.array(problem.x0[:2]) + dq * (3 * tau**2 - 2 * tau**3)
        v = dq * (6 * tau - 6 * tau**2) / T
        a = dq * (6 - 12 * tau) / T**2
        np.testing.assert_allclose(f(np.concatenate((q, v)), U[k])[2:], a, atol=1e-6 * np.abs(a).max())
    # the shortest fitting duration: some torque sits at its bound (to the bisection's
    # resolution) and 1 % faster it would not fit
    span = problem.u_upper - problem.u_lower
    slack = np.minimum(problem.u_upper - U, U - problem.u_lower) / span
    assert slack.min() < 1e-6
    faster = problem.replace(dt_bounds=(0.99 * dt, 0.99 * dt))
    U_fast, _, _ = starts._interpolated(faster)
    assert starts._violation(faster, U_fast) > 0


def test_bang_bang_start_on_the_distal_joint_is_the_double_integrator_closed_form(two_link):
    # only joint 2 moves; in the horizontal plane gravity does nothing, M_22 is constant:
    # T = 2 sqrt(|dq| M_22 / u_max), +u_max for T / 2, -u_max after, joint 1 at 0
    dq = np.radians(60.0)
    problem = tocopt.TimeOptimalProblem(two_link, [0, 0], [0, dq], N=20, dt_bounds=(0.001, 0.2))
    U, dt = starts.bang_bang_start(problem)
    M22 = two_link.mass_matrix([0.0, 0.0])[1, 1]
    u_max = problem.u_upper[1]
    T = 2 * np.sqrt(dq * M22 / u_max)
    assert problem.N * dt == pytest.approx(T, rel=1e-12)
    np.testing.assert_allclose(U[:10, 1], u_max)
    np.testing.assert_allclose(U[10:, 1], -u_max)
    np.testing.assert_allclose(U[:, 0], 0.0, atol=1e-12)


def test_resolve_counts_and_names(mk2_problem):
    assert starts.resolve(1, mk2_problem) == ("paper",)
    # bang-bang second: on every benchmark set it found at least as many best-known
    # optima beside the paper start as random:1 (benchmarks/suite/portfolio.py)
    assert starts.resolve(2, mk2_problem) == ("paper", "bang-bang")
    assert starts.resolve(5, mk2_problem) == ("paper", "bang-bang", "random:1",
                                              "random:2", "random:3")
    assert starts.resolve(("random", "random:1", "random"), mk2_problem) == (
        "random:2", "random:1", "random:3")


@pytest.mark.parametrize("spec", [0, -1, True, "paper", (), ("nope",), ("paper:3",),
                                  ("random:x",), ("random:-1",), 2.5])
def test_bad_start_specs_are_refused_before_any_work(mk2_problem, spec):
    with pytest.raises(tocopt.InputError):
        starts.resolve(spec, mk2_problem)
    with pytest.raises(tocopt.InputError):
        tocopt.SolverSettings(starts=spec).validate(mk2_problem.n)


def test_robot_starts_are_refused_for_an_ode_system():
    system = tocopt.ODESystem(
        f=lambda x, u: np.array([x[1], u[0]]),
        jacobian=lambda x, u: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
        state_dim=2, control_dim=1, control_lower=[-1.0], control_upper=[1.0],
    )
    problem = tocopt.TimeOptimalProblem.from_states(system, [0.0, 0.0], [1.0, 0.0], N=10,
                                                    dt_bounds=(0.01, 1.0))
    assert starts.resolve(3, problem) == ("paper", "random:1", "random:2")
    assert starts.resolve(1, problem) == ("paper",)
    _within(problem, *starts.make_start(problem, "random:1"))
    with pytest.raises(tocopt.InputError, match="needs a robot"):
        starts.make_start(problem, "interpolated")


def test_restart_names_skip_what_is_due_and_what_needs_a_robot(two_link):
    free = tocopt.TimeOptimalProblem(two_link, [0, 0], [1.0, -0.5], N=10, state_limits=False)
    assert starts.restart_names(("bang-bang", "random:1"), free) == ("bang-bang", "random:1")
    assert starts.restart_names(("bang-bang", "random:1"), free,
                                exclude=("paper", "random:1")) == ("bang-bang",)
    assert starts.restart_names((), free) == ()
    # an ODESystem: the generators that need a path in joint space are left out
    ode = tocopt.ODESystem(
        f=lambda x, u: np.array([x[1], u[0]]),
        jacobian=lambda x, u: (np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]])),
        state_dim=2, control_dim=1, control_lower=[-1.0], control_upper=[1.0],
    )
    p = tocopt.TimeOptimalProblem.from_states(ode, [0.0, 0.0], [1.0, 0.0], N=5)
    assert starts.restart_names(("bang-bang", "interpolated", "random"), p) == ("random:1",)


def test_no_restarts_where_path_constraints_hold(two_link):
    free = tocopt.TimeOptimalProblem(two_link, [0, 0], [1.0, -0.5], N=10, state_limits=False)
    held = tocopt.TimeOptimalProblem(two_link, [0, 0], [1.0, -0.5], N=10, state_limits=True)
    assert held.constraints()  # the two-link URDF has joint ranges and speed limits
    assert starts.restart_names(("bang-bang",), free) == ("bang-bang",)
    assert starts.restart_names(("bang-bang",), held) == ()


def test_projected_start_is_on_the_goal_by_an_independent_integrator():
    """The Panda move ``panda-random-06`` of the benchmark suite: the interpolated start's
    torques, held over 10 intervals, miss the goal by tenths of a rad; the projected
    start keeps its dt and reaches the goal, judged by DOP853 straight from Pinocchio's
    ABA (tests/_status_check.py), not by tocopt's RK4."""
    from _status_check import dop853_final_state

    robot = tocopt.Robot.from_example_robot_data("panda", friction=0.1)
    q0 = [1.4288, -0.5315, 1.4946, -0.3367, 1.5204, 3.1487, 0.7744]
    qf = [1.7261, 0.0942, 0.8207, -0.9015, 0.9011, 3.3892, 0.0302]
    problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=10, dt_bounds=(0.005, 0.25),
                                        state_limits=False)
    U_i, dt_i = starts.interpolated_start(problem)
    U, dt = starts.make_start(problem, "projected")
    _within(problem, U, dt)
    assert dt == dt_i
    xf = np.asarray(problem.xf)
    miss_interpolated = np.abs(dop853_final_state(robot, problem.x0, U_i, dt_i) - xf).max()
    miss = np.abs(dop853_final_state(robot, problem.x0, U, dt) - xf).max()
    assert miss_interpolated > 0.1
    # RK4 at the problem's substeps is accurate to ~1e-6 here: the goal within 1e-5
    assert miss < 1e-5
    assert starts.is_on_goal("projected") and not starts.is_on_goal("interpolated")
