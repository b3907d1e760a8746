"""Every named setting reaches the code it governs, and is recorded by describe();
every retired setting is refused by name, with what replaced it.

The DOP853 check's tolerances and the Newton step's wait and cut are settings: each test
sets a non-default value and watches the call it must reach. The solver's fixed numbers
(the interior point's tolerance and iteration cap, the reduced QP's share of the box, the
optimality check's eps, the Newton step's reach) are module constants: the tests patch
them and watch the same calls.
"""

import json
from dataclasses import asdict, fields, replace

import numpy as np
import pytest

import tocopt
from tocopt.solver import loop as solver_module
from tocopt.solver import stopping
from tocopt.solver.retired_settings import RETIRED
from tocopt.solver.steps import newton
from tocopt.solver.steps import gauss_newton
from tocopt.solver.settings import GaussNewtonSettings, StoppingSettings, SwitchingSettings


@pytest.fixture(scope="module")
def small(mk2):
    return tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.radians([20, -20, 20, 0, 0]), N=4)


def test_describe_records_every_setting():
    s = tocopt.SolverSettings(stopping=StoppingSettings(max_refinements=1, check_rtol=1e-9),
                              gauss_newton=GaussNewtonSettings(eps=1e-7, newton_wait=3),
                              switching=SwitchingSettings(stall_window=4))
    d = json.loads(json.dumps(s.describe()))
    for section in ("stopping", "gauss_newton", "switching", "penalty", "trust_region"):
        value = getattr(s, section)
        assert d[section] == json.loads(json.dumps(asdict(value))), section
        assert set(d[section]) == {f.name for f in fields(value)}
    assert d["stopping"]["max_refinements"] == 1 and d["gauss_newton"]["newton_wait"] == 3


def test_interior_point_settings_reach_it(monkeypatch, small):
    seen = []
    real = gauss_newton.solve_box_qp

    def spy(*args, **kwargs):
        seen.append((kwargs["tol"], kwargs["max_iter"]))
        return real(*args, **kwargs)

    monkeypatch.setattr(gauss_newton, "solve_box_qp", spy)
    monkeypatch.setattr(gauss_newton, "IP_TOL", 3e-9)
    monkeypatch.setattr(gauss_newton, "IP_MAX_ITER", 41)
    tocopt.solve(small, tocopt.SolverSettings(max_iterations=4))
    assert seen and set(seen) == {(3e-9, 41)}


def test_reduced_share_fixes_the_variables_near_their_bounds(monkeypatch):
    # x sits 0.5 % of the box width from its lower bound on variable 0: fixed there with a
    # share of 1e-2, left free with the default 1e-3
    rng = np.random.default_rng(0)
    S = rng.normal(size=(2, 9))
    lower, upper = -np.ones(9), np.ones(9)
    x = np.full(9, -1.0)           # all at their lower bounds ...
    x[0] = -1.0 + 0.005 * 2.0      # ... but variable 0 half a percent of the width away
    x[-1] = 0.0
    free_counts = {}
    for share in (1e-3, 1e-2):
        monkeypatch.setattr(gauss_newton, "REDUCED_SHARE", share)
        qp = gauss_newton.GaussNewtonQP(9, 2, GaussNewtonSettings())
        qp._reduced_step(S, np.ones(2), np.ones(2), 1, lower, upper, x)
        free_counts[share] = qp._reduced.nvar
    assert free_counts == {1e-3: 2, 1e-2: 1}  # dt is always free


def test_optimality_check_eps(monkeypatch, small):
    made = []

    class Spy(gauss_newton.GaussNewtonQP):
        def __init__(self, nvar, nx, settings):
            made.append(settings.eps)
            super().__init__(nvar, nx, settings)

    monkeypatch.setattr(solver_module, "GaussNewtonQP", Spy)
    monkeypatch.setattr(stopping, "STATIONARITY_EPS", 0.02)
    settings = tocopt.SolverSettings()
    sol = tocopt.solve(small, settings)
    assert sol.status is tocopt.Status.CONVERGED  # the check ran
    assert made == [settings.gauss_newton.eps, 0.02]


def test_dop853_check_tolerances(monkeypatch, small):
    seen = []
    real = tocopt.TimeOptimalProblem.resimulate

    def spy(self, controls, dt, dense_points=0, rtol=1e-11, atol=1e-12):
        seen.append((rtol, atol))
        return real(self, controls, dt, dense_points, rtol, atol)

    monkeypatch.setattr(tocopt.TimeOptimalProblem, "resimulate", spy)
    tocopt.solve(small, tocopt.SolverSettings(stopping=StoppingSettings(check_rtol=2e-10,
                                                                         check_atol=3e-12)))
    assert seen and set(seen) == {(2e-10, 3e-12)}


def test_blas_threads_limit_the_pools_during_the_solve_only(small):
    """Inside the solve (seen from the callback) every BLAS pool has the threads asked
    for; afterwards the pools are as they were; None leaves them alone."""
    from threadpoolctl import threadpool_info

    def blas():
        return sorted(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")

    before = blas()
    assert before  # numpy's and scipy's OpenBLAS are loaded
    seen = []

    def cb(_rec):
        seen.append(blas())

    tocopt.solve(small, tocopt.SolverSettings(max_iterations=3, callback=cb))
    assert seen and all(s == [1] * len(before) for s in seen)
    assert blas() == before
    seen.clear()
    tocopt.solve(small, tocopt.SolverSettings(max_iterations=3, callback=cb, blas_threads=None))
    assert seen and all(s == before for s in seen)
    for bad in (0, 1.5, True, "2"):
        with pytest.raises(tocopt.InputError, match="blas_threads must be a whole number"):
            tocopt.solve(small, tocopt.SolverSettings(blas_threads=bad))


def test_newton_settings_reach_the_rule_and_are_validated(monkeypatch, small):
    """newton_wait and newton_cut are what newton_due is asked with; 0 turns the step off
    (the paper preset); bad values are refused before any work."""
    seen = []
    real = solver_module.newton_due

    def spy(alphas, since, wait, cut, residual, reach):
        seen.append((wait, cut, tuple(reach)))
        return real(alphas, since, wait, cut, residual, reach)

    monkeypatch.setattr(solver_module, "newton_due", spy)
    monkeypatch.setattr(newton, "NEWTON_CUT_CONSTRAINED", 0.2)
    monkeypatch.setattr(solver_module, "NEWTON_REACH", 30.0)
    gn = GaussNewtonSettings(newton_wait=5, newton_cut=0.25)
    # the MK2's joint ranges are path constraints: NEWTON_CUT_CONSTRAINED applies
    tocopt.solve(small, tocopt.SolverSettings(max_iterations=20, gauss_newton=gn))
    assert seen and {c for _, c, _ in seen} == {0.2} and min(w for w, _, _ in seen) == 5
    # the reach is in units of the final-state tolerances (1e-4 rad and rad/s)
    assert {r for _, _, r in seen} == {tuple(np.full(10, 30.0 * 1e-4))}
    seen.clear()
    torque_only = tocopt.TimeOptimalProblem(small.robot, small.x0[:5], small.xf[:5], N=4,
                                            state_limits=False)
    tocopt.solve(torque_only, tocopt.SolverSettings(max_iterations=20, gauss_newton=gn))
    assert seen and {c for _, c, _ in seen} == {0.25}
    assert tocopt.SolverSettings.paper().gauss_newton.newton_wait == 0
    for bad, match in (({"newton_wait": -1}, "newton_wait must be >= 0"),
                       ({"newton_wait": 1.5}, "newton_wait must be a whole number"),
                       ({"newton_cut": 0.0}, "newton_cut must be finite and > 0"),
                       ({"newton_cut": 1.5}, "newton_cut must lie in")):
        with pytest.raises(tocopt.InputError, match=match):
            tocopt.solve(small, tocopt.SolverSettings(gauss_newton=GaussNewtonSettings(**bad)))


def test_restart_settings_are_validated_and_recorded(small):
    """abandon_after and restarts are refused before any work when they cannot work;
    describe() records them as JSON; the paper preset never abandons a start."""
    d = json.loads(json.dumps(tocopt.SolverSettings(restarts=("random:2", "bang-bang")).describe()))
    assert d["restarts"] == ["random:2", "bang-bang"] and d["abandon_after"] == 100
    assert d["workers"] == 1
    paper = tocopt.SolverSettings.paper()
    assert paper.abandon_after == 0 and paper.restarts == ()
    for bad, match in (({"abandon_after": -1}, "abandon_after must be >= 0"),
                       ({"abandon_after": 2.5}, "abandon_after must be a whole number"),
                       ({"workers": 0}, "workers must be >= 1"),
                       ({"workers": 2.0}, "workers must be a whole number"),
                       ({"workers": True}, "workers must be a whole number"),
                       ({"restarts": "bang-bang"}, "restarts must be a tuple of start names"),
                       ({"restarts": ("zigzag",)}, "unknown start 'zigzag'")):
        with pytest.raises(tocopt.InputError, match=match):
            tocopt.solve(small, tocopt.SolverSettings(**bad))


def test_the_cg_repeat_skip_is_a_switch(small):
    """switching.skip_repeats is True or False, refused otherwise before any work; the
    paper preset counts every CG iteration as the paper does."""
    assert SwitchingSettings().skip_repeats is True
    assert tocopt.SolverSettings.paper().switching.skip_repeats is False
    with pytest.raises(tocopt.InputError, match="skip_repeats must be True or False"):
        tocopt.solve(small, tocopt.SolverSettings(switching=SwitchingSettings(skip_repeats=None)))
    assert tocopt.SolverSettings().describe()["switching"]["skip_repeats"] is True


@pytest.mark.parametrize("cls, name", [
    (cls_name, field_name) for cls_name, names in RETIRED.items() for field_name in names])
def test_a_retired_setting_is_refused_with_what_replaced_it(cls, name):
    """Passed by name, to the class or to replace(), a retired setting raises InputError
    naming the field and its replacement (no TypeError about an unexpected keyword)."""
    klass = getattr(tocopt, cls)
    with pytest.raises(tocopt.InputError, match=rf"{cls}\({name}=\.\.\.\) is no longer a "
                                                 rf"setting: .+; remove it"):
        klass(**{name: 1})
    with pytest.raises(tocopt.InputError, match=name):
        klass().replace(**{name: 1}) if hasattr(klass, "replace") else replace(klass(), **{name: 1})
    assert name not in {f.name for f in fields(klass)}


def test_an_old_result_with_retired_settings_loads_and_shows_them(tmp_path, small):
    """A result file written when second_opinion and newton_reuse were settings loads; its
    settings record shows them as they were written."""
    sol = tocopt.solve(small, tocopt.SolverSettings(max_iterations=3))
    path = sol.save(tmp_path / "old")
    result = path / "result.json" if path.is_dir() else path
    data = json.loads(result.read_text())
    data["settings"]["second_opinion"] = 30
    data["settings"]["gauss_newton"]["newton_reuse"] = 10
    result.write_text(json.dumps(data))
    back = tocopt.load(result)
    assert back.settings["second_opinion"] == 30
    assert back.settings["gauss_newton"]["newton_reuse"] == 10
    assert back.t_final == sol.t_final
