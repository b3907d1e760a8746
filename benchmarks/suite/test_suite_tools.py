"""The suite's scripts, tested where they live (pytest puts this folder on the path):

- the side-by-side comparator (``compare.py``) counts a difference in status, iterations
  or t_f but not in CPU time, and its totals count "within 0.1 %" as the runner does;
- ``make_suite.py --holdout --seed S --out DIR`` draws a fresh set into its own folder;
- ``portfolio.py``'s table counts a problem for a portfolio as the runner counts it;
- ``from_ipopt_start.py`` starts tocopt where IPOPT starts (needs the bench extra);
- ``lifted_tail.py`` reads a lifted solve's history band by band.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

SUITE = Path(__file__).resolve().parent
ROOT = SUITE.parents[1]
HOLDOUT = json.loads((SUITE / "holdout" / "problems.json").read_text())["problems"]


def test_compare_reports_what_differs_and_counts_within_as_the_runner_does():
    from compare import _differs, _totals

    a = dict(status="converged", iterations=30, t_final=0.3, cpu=1.0)
    assert not _differs(a, dict(a, t_final=0.3 * (1 + 1e-7), cpu=2.0))  # CPU is not a result
    assert _differs(a, dict(a, t_final=0.3 * (1 + 1e-5)))
    assert _differs(a, dict(a, iterations=31))
    assert _differs(a, dict(a, status="stalled"))
    assert _differs(a, dict(a, t_final=float("nan")))
    ref = {"p": {"t_final": 0.3}, "q": {"t_final": 0.2}, "r": {"t_final": 0.5}}
    rows = {"p": dict(a, t_final=0.3 * (1 + 0.9e-3)),  # within 0.1 %
            "q": dict(a, t_final=0.2 * (1 + 1.1e-3)),  # a local optimum
            "r": dict(a, status="max_iterations", iterations=500, t_final=0.4)}
    t = _totals(rows, ref)
    assert (t["converged"], t["within"], t["at_limit"]) == (2, 1, 1)
    assert t["iterations_median"] == 30 and t["cpu_total"] == 3.0


def test_a_fresh_draw_goes_to_its_own_folder(tmp_path):
    """``make_suite.py --holdout --seed S --out DIR`` writes the set and its chains to DIR
    (``problem_set(..., DIR)`` finds it); with the holdout's seed it draws the committed
    holdout's moves, so another seed is the same kind of check on moves nobody ran."""
    import subprocess

    out = tmp_path / "draw"
    committed = {f: f.read_bytes() for f in (SUITE / "holdout").rglob("*") if f.is_file()}
    subprocess.run([sys.executable, str(SUITE / "make_suite.py"), "--holdout", "--seed", "2028",
                    "--out", str(out)], check=True, capture_output=True, cwd=ROOT)
    drawn = json.loads((out / "problems.json").read_text())["problems"]
    assert [(p["id"], p["q0"], p["qf"], p["N"]) for p in drawn] == \
        [(p["id"], p["q0"], p["qf"], p["N"]) for p in HOLDOUT]
    chains = [p for p in drawn if p["group"] == "chain"]
    assert chains and all(Path(p["robot"]["urdf"]).parent == out / "robots" for p in chains)
    assert {f: f.read_bytes() for f in committed} == committed  # the holdout untouched
    from suite import build, load_problems, problem_set

    problems, reference = problem_set(False, out)
    assert (problems, reference) == (out / "problems.json", out / "reference.json")
    _robot, problem, _qb, _vl = build(load_problems(problems)[-1])
    assert problem.robot.nq == len(chains[-1]["q0"])


def test_portfolio_keeps_the_best_converged_member_and_sums_its_cost():
    """``portfolio.py``'s table: a problem counts for a portfolio when some member
    converged within 0.1 % (a start below the best-known counts; one that did not
    converge does not, however low its t_f), and the portfolio's CPU is its members'."""
    from portfolio import DEFAULT, portfolio_figures

    refs = {"p": {"t_final": 1.0}, "q": {"t_final": 2.0}}

    def row(t, status="converged", cpu=1.0):
        return dict(t_final=t, status=status, cpu=cpu)

    rows = {("p", DEFAULT): row(1.05, cpu=2.0), ("q", DEFAULT): row(2.0, cpu=4.0),
            ("p", "a"): row(1.0005, cpu=1.0), ("q", "a"): row(2.1, cpu=1.0),
            ("p", "b"): row(0.9, status="max_iterations", cpu=3.0),
            ("q", "b"): row(1.999, cpu=2.0)}
    ipopt = {"p": 10.0, "q": 20.0}
    a = portfolio_figures(rows, ("a",), ["p", "q"], refs, ipopt)
    assert (a["within"], a["n"], a["cpu_total"]) == (1, 2, 2.0)
    b = portfolio_figures(rows, ("b",), ["p", "q"], refs, ipopt)
    assert b["within"] == 1  # p's 0.9 s did not converge
    ab = portfolio_figures(rows, ("a", "b"), ["p", "q"], refs, ipopt)
    assert (ab["within"], ab["cpu_total"]) == (2, 7.0)
    # per problem: (1 + 3) / 2 and (1 + 2) / 4 of the default; 4 / 10 and 3 / 20 of IPOPT
    assert ab["ratio_default_median"] == pytest.approx(np.median([2.0, 0.75]))
    assert ab["ratio_ipopt_median"] == pytest.approx(np.median([0.4, 0.15]))


def test_reference_starts_counts_each_start_once_and_a_failed_run_as_a_miss():
    from reference_starts import start_table

    def run(start, t, ok=True, it=10):
        return dict(start=start, t_final=t, success=ok, iterations=it)

    problems = {
        "p": dict(t_final=1.0, runs=[run("interpolated", 1.0005), run("simulated", 1.002),
                                     run("simulated (M = 33)", 0.9, it=3)]),
        "q": dict(t_final=2.0, runs=[run("interpolated", 2.0, ok=False, it=30),
                                     run("simulated", 2.003, it=20)]),
    }
    t = start_table(problems)
    assert list(t) == ["interpolated", "simulated"]
    assert (t["interpolated"]["within"], t["interpolated"]["problems"]) == (1, 2)
    # p's fine re-solve is not a start of its own: its first simulated run (+0.2 %) counts
    assert (t["simulated"]["within"], t["simulated"]["problems"]) == (0, 2)
    assert t["simulated"]["iterations"] == [10, 20]


def test_iteration_kinds_sorts_records_by_method_alpha_and_reach():
    from types import SimpleNamespace as R

    from iteration_kinds import kind

    assert kind(R(method="CG", alpha=0.0, residual=1.0), 1e-2) == "CG"
    assert kind(R(method="NT", alpha=0.5, residual=1.0), 1e-2) == "NT"
    assert kind(R(method="GN", alpha=1.0, residual=1.0), 1e-2) == "GN whole"
    assert kind(R(method="GN", alpha=0.25, residual=1e-3), 1e-2) == "GN cut, near"
    assert kind(R(method="GN", alpha=0.25, residual=0.1), 1e-2) == "GN cut, far"


def test_the_ipopt_start_is_the_point_ipopt_starts_from():
    pytest.importorskip("casadi")  # the bench extra: the independent method's own package
    from from_ipopt_start import ipopt_start, summary  # puts benchmarks/ on the path
    import ipopt_baseline as ib
    import suite

    spec = next(s for s in HOLDOUT if "planar3" in s["id"])
    problem = suite.build(spec)[1]
    U, dt = ipopt_start(problem)
    assert U.shape == (problem.N, problem.m)
    assert np.all(U >= problem.u_lower) and np.all(U <= problem.u_upper)
    lo, hi = problem.dt_bounds
    # the transcription at tocopt's own substep count carries the knot states IPOPT starts
    # from; tocopt's rollout of the same controls passes through them
    tr = ib.Transcription(problem, ib.dynamics_function(problem.robot), problem.substeps(dt))
    U2, X, dt2 = tr.unpack(tr.start("simulated"))
    assert dt2 == dt and lo <= dt <= hi and np.array_equal(U2, U)
    np.testing.assert_allclose(problem.rollout(U, dt)[1:-1], X, rtol=0, atol=1e-10)
    rows = [dict(status="converged", gap=0.05, iterations=10, cpu=1.0),
            dict(status="stalled", gap=2.0, iterations=30, cpu=2.0)]
    assert summary(rows).startswith("converged 1/2, within 0.1 % 1, iterations median 20,")


def test_lifted_tail_bands_the_history_and_reads_each_band_at_its_end():
    from types import SimpleNamespace

    from lifted_tail import bands

    hist = [SimpleNamespace(alpha=0.5 if k < 10 else 1.0, step=10.0 - k / 10, t_final=1.0 - k / 100,
                            residual=10.0 ** -k) for k in range(30)]
    b = bands(hist)
    assert [(x["lo"], x["hi"]) for x in b] == [(0, 10), (10, 50)]
    assert (b[0]["alpha"], b[0]["whole"], b[1]["whole"]) == (0.5, 0.0, 1.0)
    assert b[0]["t_final"] == hist[9].t_final and b[1]["residual"] == hist[29].residual
    assert b[1]["step"] == pytest.approx(np.median([h.step for h in hist[10:]]))
