"""Solution.sample: the motion at a controller's rate, from DOP853."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import tocopt
from tocopt.model.dynamics import inverse_dynamics_acceleration


@pytest.fixture(scope="module")
def sampled(mk2_result):
    return mk2_result.sample(1000)


def test_each_switch_is_one_sample_at_its_own_time(mk2_result, sampled):
    t = sampled.t
    N, dt = mk2_result.problem.N, mk2_result.dt
    assert np.all(np.diff(t) > 0)
    assert t[0] == 0.0 and t[-1] == N * dt
    np.testing.assert_array_equal(t[sampled.knots], dt * np.arange(N + 1))
    # every 1 ms tick is a sample, or lies within 2 us (SNAP of a period) of a switch
    ticks = np.arange(int(N * dt * 1000) + 1) / 1000.0
    gap = np.min(np.abs(ticks[:, None] - t[None, :]), axis=1)
    assert np.all(gap < 1e-15 + 2e-6)


def test_switch_states_are_the_checks_and_agree_with_the_knots(mk2_result, sampled):
    X = np.hstack((sampled.q, sampled.v))[sampled.knots]
    ref, _, _ = mk2_result.problem.resimulate(mk2_result.controls, mk2_result.dt,
                                               rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(X, ref)  # the check's own DOP853 steps
    # the solver's fixed-step knots within the check's tolerance (1e-4 rad, rad/s)
    assert np.max(np.abs(X - mk2_result.states)) < 1e-4


def test_samples_between_switches_match_an_independent_dop853_run(mk2_result, sampled):
    problem = mk2_result.problem
    dyn = problem.robot.dynamics()
    m = problem.m
    for k in (0, 7, problem.N - 1):
        lo, hi = sampled.knots[k], sampled.knots[k + 1]
        u = mk2_result.controls[k]
        x0 = np.r_[sampled.q[lo], sampled.v[lo]]
        run = solve_ivp(lambda _t, x: dyn.f(x, u), (sampled.t[lo], sampled.t[hi]), x0, method="DOP853",
                        rtol=1e-13, atol=1e-14, t_eval=sampled.t[lo:hi + 1])
        np.testing.assert_allclose(sampled.q[lo:hi + 1], run.y[:m].T, atol=1e-8)
        np.testing.assert_allclose(sampled.v[lo:hi + 1], run.y[m:].T, atol=1e-7)
        np.testing.assert_array_equal(sampled.tau[lo:hi], np.broadcast_to(u, (hi - lo, m)))


def test_accelerations_are_the_dynamics_under_the_held_torque(mk2_result, sampled):
    robot = mk2_result.problem.robot
    for i in (0, 5, sampled.knots[3], len(sampled.t) - 1):
        ref = inverse_dynamics_acceleration(robot, sampled.q[i], sampled.v[i], sampled.tau[i])
        np.testing.assert_allclose(sampled.a[i], ref, rtol=1e-9, atol=1e-8)
    np.testing.assert_array_equal(sampled.tau[-1], mk2_result.controls[-1])


def test_unpacks_as_five_arrays(mk2_result, sampled):
    t, q, v, a, tau = sampled
    K = t.shape[0]
    assert q.shape == v.shape == a.shape == tau.shape == (K, 5)


def test_a_bad_rate_is_refused_before_work(mk2_result):
    with pytest.raises(tocopt.InputError, match="sample rate"):
        mk2_result.sample(0)
