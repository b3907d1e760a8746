"""The Gauss-Newton QP with general rows (joint limits now, a terminal equality later).

Reference: scipy's SLSQP on the same small QPs (dense, independent of tocopt's interior
point and of proxsuite), solved to 1e-12. The certificate must bound the distance to
that optimum, and be tight at the answer.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from tocopt.solver.steps.gauss_newton import GaussNewtonQP, QPRows
from tocopt.solver.steps.interior_point import general_certificate, solve_box_qp, solve_qp
from tocopt.solver.settings import GaussNewtonSettings


def _value(S, r, W, N, eps, x):
    y = r + S @ x
    return float(N * x[-1] + y @ (W * y) + eps * x @ x)


def _random_qp(seed, n=4, nv=15, k=6, ne=0):
    rng = np.random.default_rng(seed)
    S = rng.normal(size=(n, nv))
    r = rng.normal(size=n)
    W = 10 ** rng.uniform(0, 3, n)
    lo, hi = -rng.uniform(0.2, 1, nv), rng.uniform(0.2, 1, nv)
    G = rng.normal(size=(k, nv))
    h = rng.uniform(-0.3, 0.2, k)  # some rows cut off x = 0
    E = rng.normal(size=(ne, nv)) if ne else None
    e = 0.05 * rng.normal(size=ne) if ne else None
    return S, r, W, 3, 1e-4, lo, hi, G, h, E, e


def _slsqp(S, r, W, N, eps, lo, hi, G, h, E, e):
    cons = [{"type": "ineq", "fun": lambda x: h - G @ x, "jac": lambda x: -G}]
    if E is not None:
        cons.append({"type": "eq", "fun": lambda x: E @ x - e, "jac": lambda x: E})

    def f(x):
        return _value(S, r, W, N, eps, x)

    def grad(x):
        g = 2 * eps * x + S.T @ (2 * W * (r + S @ x))
        g[-1] += N
        return g

    best = None
    for start in (np.zeros(S.shape[1]), 0.5 * (lo + hi)):
        res = minimize(f, start, jac=grad, bounds=list(zip(lo, hi)), constraints=cons,
                       method="SLSQP", options={"ftol": 1e-14, "maxiter": 2000})
        if res.success and (best is None or res.fun < best.fun):
            best = res
    assert best is not None
    return best.x, best.fun


@pytest.mark.parametrize("seed, ne", [(0, 0), (1, 0), (2, 0), (3, 2), (4, 2), (5, 1)])
def test_rows_against_slsqp(seed, ne):
    qp = _random_qp(seed, ne=ne)
    S, r, W, N, eps, lo, hi, G, h, E, e = qp
    res = solve_qp(S, r, W, N, eps, lo, hi, G, h, E, e, scale=1.0, tol=1e-9)
    x_ref, f_ref = _slsqp(*qp)
    f = _value(S, r, W, N, eps, res.x)
    assert res.certified, (res.bound, res.infeasibility)
    assert res.infeasibility <= 1e-9
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    # as good as the reference, and the certificate bounds the remaining distance
    assert f <= f_ref + 1e-8
    assert f - f_ref <= res.bound + 1e-10
    assert np.all(res.lam >= 0)


def test_the_rows_bind():
    """The cases above are not box QPs in disguise: rows bind at SLSQP's optimum in most
    of them (the interior point stops within its certificate, a little inside them)."""
    binding = 0
    for seed, ne in [(0, 0), (1, 0), (2, 0), (3, 2), (4, 2), (5, 1)]:
        qp = _random_qp(seed, ne=ne)
        S, r, W, N, eps, lo, hi, G, h, E, e = qp
        x_ref, _ = _slsqp(*qp)
        binding += bool(np.any(G @ x_ref > h - 1e-9))
    assert binding >= 3


def test_certificate_is_weak_duality_for_any_multipliers():
    """f(x) - bound(x, lam, nu) <= f* for every x in the box and every lam >= 0, nu."""
    qp = _random_qp(7, ne=2)
    S, r, W, N, eps, lo, hi, G, h, E, e = qp
    _, f_ref = _slsqp(*qp)
    rng = np.random.default_rng(8)
    for _ in range(20):
        x = rng.uniform(lo, hi)
        lam = rng.uniform(0, 3, G.shape[0])
        nu = rng.normal(size=2)
        b = general_certificate(S, r, W, N, eps, lo, hi, x, G, h, lam, E, e, nu)
        assert _value(S, r, W, N, eps, x) - b <= f_ref + 1e-9


def test_without_rows_it_is_the_box_qp():
    S, r, W, N, eps, lo, hi, *_ = _random_qp(9)
    a = solve_qp(S, r, W, N, eps, lo, hi, scale=1.0)
    b = solve_box_qp(S, r, W, N, eps, lo, hi, scale=1.0)
    assert a.certified and b.certified
    assert abs(_value(S, r, W, N, eps, a.x) - _value(S, r, W, N, eps, b.x)) <= 2e-9


def test_gauss_newton_step_with_rows_and_elastic_fallback():
    S, r, W, N, eps, lo, hi, G, h, _, _ = _random_qp(10)
    gn = GaussNewtonQP(S.shape[1], S.shape[0], GaussNewtonSettings(eps=eps))
    d = gn.step(S, r, W, N, lo, hi, scale=1.0, rows=QPRows(G, h))
    assert gn.solved and not gn.elastic
    assert np.max(G @ d - h) <= 1e-8
    assert gn.last_multipliers.shape == (G.shape[0],)
    # rows no step inside the box can meet: the elastic step lowers their violation
    h_bad = h.copy()
    h_bad[0] = -np.abs(G[0]) @ np.maximum(np.abs(lo), np.abs(hi)) - 1.0
    d2 = gn.step(S, r, W, N, lo, hi, scale=1.0, rows=QPRows(G, h_bad, rho=100.0))
    assert gn.elastic
    assert np.all(d2 >= lo - 1e-12) and np.all(d2 <= hi + 1e-12)
    # (at d = 0 the violation of row 0 is -h_bad[0]; the step reduces it)
    assert G[0] @ d2 < 0
