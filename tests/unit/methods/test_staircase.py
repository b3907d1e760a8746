"""The staircase Gram matrix against numpy's dense product, and the constrained QP that
uses it against scipy on QPs whose rows form a staircase."""

import numpy as np
import pytest
from scipy.optimize import minimize

from tocopt.solver.steps.interior_point import solve_qp
from tocopt.solver.steps.staircase import StaircaseGram


def staircase_rows(rng, k, N, m):
    """k rows over N m + 1 variables, row i nonzero on the controls of intervals
    0 .. k_i and on dt (the last column), as a path constraint sampled in interval k_i."""
    G = rng.standard_normal((k, N * m + 1))
    reach = rng.integers(0, N, size=k)
    for i, r in enumerate(reach):
        G[i, (r + 1) * m:-1] = 0.0
    return G


def dense(G, w):
    return G.T @ (w[:, None] * G)


@pytest.mark.parametrize("max_groups", [1, 3, 8, 100])
def test_gram_matches_dense_product_on_a_staircase(max_groups):
    rng = np.random.default_rng(1)
    G = staircase_rows(rng, 300, 20, 7)
    gram = StaircaseGram(G, max_groups=max_groups)
    for _ in range(3):
        w = 10.0 ** rng.uniform(-8, 8, size=G.shape[0])
        ref = dense(G, w)
        assert np.abs(gram.weighted(w) - ref).max() <= 1e-13 * np.abs(ref).max()


def test_gram_matches_dense_product_on_any_pattern():
    rng = np.random.default_rng(2)
    G = rng.standard_normal((40, 25))
    G[rng.random(G.shape) < 0.5] = 0.0  # zeros anywhere, no staircase
    G[3] = 0.0  # an all-zero row
    G[:, 7] = 0.0  # an unused column
    w = rng.random(40)
    ref = dense(G, w)
    assert np.abs(StaircaseGram(G).weighted(w) - ref).max() <= 1e-13 * np.abs(ref).max()
    assert StaircaseGram(np.zeros((0, 5))).weighted(np.zeros(0)).shape == (5, 5)


def test_gram_rejects_bad_input():
    with pytest.raises(ValueError, match="2-D"):
        StaircaseGram(np.zeros(4))
    with pytest.raises(ValueError, match="weights must have shape"):
        StaircaseGram(np.ones((3, 2))).weighted(np.ones(2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_qp_with_staircase_rows_matches_scipy(seed):
    """The interior point with the staircase Gram inside gives scipy's (SLSQP) optimum."""
    rng = np.random.default_rng(seed)
    N, m, n = 6, 2, 4
    nv = N * m + 1
    S = rng.standard_normal((n, nv))
    r = rng.standard_normal(n)
    W = rng.uniform(0.5, 2.0, n)
    eps = 1e-3
    lo, hi = -np.ones(nv), np.ones(nv)
    G = staircase_rows(rng, 20, N, m)
    h = rng.uniform(0.05, 0.5, 20)  # x = 0 is strictly feasible

    def f(x):
        y = r + S @ x
        return N * x[-1] + y @ (W * y) + eps * x @ x

    def df(x):
        g = 2 * S.T @ (W * (r + S @ x)) + 2 * eps * x
        g[-1] += N
        return g

    ref = minimize(f, np.zeros(nv), jac=df, method="SLSQP", bounds=list(zip(lo, hi)),
                   constraints=[{"type": "ineq", "fun": lambda x: h - G @ x,
                                 "jac": lambda x: -G}],
                   options={"ftol": 1e-12, "maxiter": 500})
    assert ref.success
    res = solve_qp(S, r, W, N, eps, lo, hi, G=G, h=h, scale=1.0)
    assert res.certified
    assert f(res.x) == pytest.approx(ref.fun, abs=1e-8)
    assert np.abs(res.x - ref.x).max() <= 1e-5
