"""tocopt.robustness: perturbed models, open loop and with feedback."""

import numpy as np
import pytest

import tocopt
from tocopt.execution.robustness import perturbed_robot, robustness


def test_a_zero_error_run_ends_where_the_check_did(mk2_result):
    r = robustness(mk2_result, samples=2, mass_error=0.0, friction_error=0.0, workers=1)
    nominal = float(np.max(np.abs(mk2_result.final_state_error.residual_resimulated)))
    np.testing.assert_array_equal(r.open_loop.final_error, [nominal, nominal])
    np.testing.assert_array_equal(r.feedback.final_error, [nominal, nominal])
    assert r.nominal_error == nominal
    np.testing.assert_array_equal(r.open_loop.paths[0], r.nominal_path)


def test_runs_are_reproducible_from_the_seed_in_parallel_or_not(mk2_result):
    kw = dict(samples=3, mass_error=0.05, friction_error=0.2, torque_noise=0.01)
    a = robustness(mk2_result, seed=7, workers=1, **kw)
    b = robustness(mk2_result, seed=7, workers=2, **kw)
    c = robustness(mk2_result, seed=8, workers=1, **kw)
    np.testing.assert_array_equal(a.open_loop.final_error, b.open_loop.final_error)
    np.testing.assert_array_equal(a.feedback.final_error, b.feedback.final_error)
    np.testing.assert_array_equal(a.mass_factors, b.mass_factors)
    assert not np.array_equal(a.mass_factors, c.mass_factors)
    assert np.all(np.abs(a.mass_factors - 1) <= 0.05) and np.all(np.abs(a.friction_factors - 1) <= 0.2)
    # the statistics are those of the errors
    assert a.open_loop.worst == a.open_loop.final_error.max()
    assert a.open_loop.median == float(np.median(a.open_loop.final_error))


def test_a_perturbed_robot_scales_the_spatial_inertia(mk2):
    f = np.linspace(0.95, 1.05, mk2.model.njoints - 1)
    p = perturbed_robot(mk2, f, np.full(5, 1.2))
    q = np.array([0.1, -0.3, 0.5, 0.2, -0.4])
    # mass and inertia about the COM scaled alike: every body's spatial inertia times f
    for j in range(1, mk2.model.njoints):
        np.testing.assert_allclose(p.model.inertias[j].matrix(), f[j - 1] * mk2.model.inertias[j].matrix(),
                                   rtol=1e-14)
    np.testing.assert_allclose(p.friction, 1.2 * mk2.friction)
    if np.allclose(f, f[0]):
        np.testing.assert_allclose(p.mass_matrix(q), f[0] * mk2.mass_matrix(q))
    # the original is untouched
    assert mk2.model.inertias[1].mass != p.model.inertias[1].mass


def test_feedback_at_a_controller_rate_uses_the_finer_gains(mk2_result):
    r = robustness(mk2_result, samples=2, feedback_rate_hz=200.0, workers=1)
    s = int(np.ceil(mk2_result.dt * 200.0))
    assert r.substeps == s
    # a zero-error run on the finer grid still ends at the plan's end (its own DOP853 steps)
    z = robustness(mk2_result, samples=1, mass_error=0.0, friction_error=0.0,
                   feedback_rate_hz=200.0, workers=1)
    assert z.feedback.final_error[0] < 1e-4


@pytest.mark.parametrize("kw, match", [
    ({"samples": 0}, "samples"), ({"samples": 2.5}, "samples"), ({"mass_error": 1.0}, "mass_error"),
    ({"mass_error": -0.1}, "mass_error"), ({"friction_error": 1.5}, "friction_error"),
    ({"torque_noise": -1}, "torque_noise"), ({"seed": -1}, "seed"), ({"tolerance": 0}, "tolerance"),
    ({"gains": np.zeros((3, 5, 10))}, "gains must be"), ({"workers": 0}, "workers"),
    ({"feedback_rate_hz": 0}, "sample rate"),
])
def test_bad_parameters_are_refused(mk2_result, kw, match):
    with pytest.raises(tocopt.InputError, match=match):
        robustness(mk2_result, **kw)
