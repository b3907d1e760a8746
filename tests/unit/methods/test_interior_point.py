"""The structured interior point for the Gauss-Newton box QP (``methods/interior_point.py``).

References, independent of the interior point:

- exhaustive KKT enumeration for small QPs, in exact rational arithmetic (at eps = 1e-8
  the reduced Hessians are singular in double precision): every assignment of each
  variable to {lower, upper, free}, the equality-constrained minimiser of each, and the
  one assignment whose point is feasible with multipliers of the right sign. For a
  strictly convex QP that point is the unique minimiser.
- scipy's bounded least squares (BVLS) on the same objective, for larger QPs;
- proxsuite's dense QP, through ``GaussNewtonSettings(qp_solver="proxsuite")``.

Checked: the value of the returned x, that its certificate really bounds its excess over
the optimal value, fixed variables, and that the solver's answer does not depend on
which QP solver is used.
"""

from __future__ import annotations

import itertools
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

import tocopt
from tocopt.problem.paper_cases import example_problem
from tocopt.solver.steps import GaussNewtonQP
from tocopt.solver.steps.interior_point import certificate, solve_box_qp
from tocopt.solver.settings import GaussNewtonSettings

from _reference import bvls_gauss_newton_qp
from _reference import gauss_newton_qp_value as _value


def _solve_exact(A, b):
    """Gaussian elimination on lists of Fractions."""
    n = len(b)
    M = [row[:] + [bi] for row, bi in zip(A, b)]
    for c in range(n):
        p = next(i for i in range(c, n) if M[i][c] != 0)
        M[c], M[p] = M[p], M[c]
        for i in range(n):
            if i != c and M[i][c] != 0:
                f = M[i][c] / M[c][c]
                M[i] = [a - f * bb for a, bb in zip(M[i], M[c])]
    return [M[i][n] / M[i][i] for i in range(n)]


def _enumerated_minimiser(S, r, w, N, eps, lo, hi):
    """The exact minimiser by trying every active set (3^nv of them), in rationals."""
    n, nv = S.shape
    F_ = Fraction
    Sf = [[F_(S[i, j]) for j in range(nv)] for i in range(n)]
    wf, rf = [F_(v) for v in w], [F_(v) for v in r]
    H = [[2 * ((F_(eps) if j == k else 0) + sum(Sf[i][j] * wf[i] * Sf[i][k] for i in range(n)))
          for k in range(nv)] for j in range(nv)]
    q = [(F_(N) if j == nv - 1 else 0) + 2 * sum(Sf[i][j] * wf[i] * rf[i] for i in range(n))
         for j in range(nv)]
    lof, hif = [F_(v) for v in lo], [F_(v) for v in hi]
    for assign in itertools.product((0, 1, 2), repeat=nv):  # 0 lower, 1 upper, 2 free
        x = [lof[j] if a == 0 else hif[j] for j, a in enumerate(assign)]
        free = [j for j, a in enumerate(assign) if a == 2]
        if free:
            A = [[H[j][k] for k in free] for j in free]
            b = [-(q[j] + sum(H[j][k] * x[k] for k in range(nv) if assign[k] != 2)) for j in free]
            for j, v in zip(free, _solve_exact(A, b)):
                x[j] = v
        if any(x[j] < lof[j] or x[j] > hif[j] for j in free):
            continue
        grad = [q[j] + sum(H[j][k] * x[k] for k in range(nv)) for j in range(nv)]
        if all(grad[j] >= 0 for j, a in enumerate(assign) if a == 0) and all(
            grad[j] <= 0 for j, a in enumerate(assign) if a == 1
        ):
            return np.array([float(v) for v in x])
    raise AssertionError("no KKT point found")  # pragma: no cover


def _random_qp(rng, n, nv, w_scale, r_scale):
    S = rng.normal(size=(n, nv)) * rng.uniform(0.1, 10.0, size=(n, 1))
    r = rng.normal(size=n) * r_scale
    w = np.full(n, w_scale) * rng.uniform(0.5, 2.0, size=n)
    lo = -rng.uniform(0.1, 3.0, size=nv)
    hi = rng.uniform(0.1, 3.0, size=nv)
    return S, r, w, lo, hi


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("eps", [1e-8, 1e-3])
def test_small_qps_match_exhaustive_kkt(seed, eps):
    rng = np.random.default_rng(seed)
    S, r, w, lo, hi = _random_qp(rng, n=2, nv=5, w_scale=1e4, r_scale=1e-2)
    N = 5
    ref = _enumerated_minimiser(S, r, w, N, eps, lo, hi)
    scale = max(1.0, float(r @ (w * r)))
    res = solve_box_qp(S, r, w, N, eps, lo, hi, scale=scale)
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    excess = _value(res.x, S, r, w, N, eps) - _value(ref, S, r, w, N, eps)
    # the bound is honest (up to the rounding of the values themselves) ...
    assert -1e-12 * scale <= excess <= res.bound + 1e-12 * scale
    # ... and a certified x is within the tolerance. At eps = 1e-8 the bound can stop at
    # the rounding of the gradient in the flat directions (1e-9 to 1e-8 here); such a
    # QP goes to proxsuite.
    if res.certified:
        assert excess <= 1e-9 * scale
    if eps == 1e-3:
        # well conditioned: certified, unless rounding holds even the exact minimiser's
        # bound above the tolerance (the gradient's entries, ~|H| |x| ~ 1e6 here, carry
        # 1e-16 relative error each, times box widths of ~3: seed 4 gives 1.35e-9 on AMD
        # EPYC's OpenBLAS kernels); then the interior point must reach that floor
        floor = certificate(S, r, w, N, eps, lo, hi, ref)
        assert res.certified or (floor > 1e-9 * scale and res.bound <= 2 * floor)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("w_scale", [1e4, 1e7])
def test_gauss_newton_steps_match_bvls_and_bounds_are_honest(seed, w_scale):
    rng = np.random.default_rng(100 + seed)
    n, nv, N, eps = 10, 101, 20, 1e-5
    S, r, w, lo, hi = _random_qp(rng, n, nv, w_scale, r_scale=1e-1)
    ref = bvls_gauss_newton_qp(S, r, w, N, eps, lo, hi)
    scale = max(1.0, float(r @ (w * r)))
    res = solve_box_qp(S, r, w, N, eps, lo, hi, scale=scale)
    excess = _value(res.x, S, r, w, N, eps) - _value(ref, S, r, w, N, eps)
    # the reference is itself only accurate to rounding: allow 1e-12 of the scale
    assert excess <= res.bound + 1e-12 * scale
    # the step the solver takes (interior point, or proxsuite where it is not certified)
    qp = GaussNewtonQP(nv, n, GaussNewtonSettings(eps=eps))
    d = qp.step(S, r, w, N, lo, hi, scale=scale)
    assert qp.solved
    assert abs(_value(d, S, r, w, N, eps) - _value(ref, S, r, w, N, eps)) <= 1e-8 * scale


@pytest.mark.slow
def test_the_mk2_gauss_newton_qps_are_certified():
    """On the solver's own QPs the interior point needs no fallback, save near the end."""
    problem = example_problem("mk2")
    sol = tocopt.solve(problem)
    assert sol.status == tocopt.Status.CONVERGED
    counts = sol.qp_counts
    assert counts["interior-point"] >= 3 * counts["proxsuite"]


def test_fixed_variables_stay_at_their_value():
    rng = np.random.default_rng(7)
    S, r, w, lo, hi = _random_qp(rng, n=2, nv=5, w_scale=1e4, r_scale=1e-2)
    lo[1] = hi[1] = 0.3  # pinned, as a bound the trust region reaches exactly
    lo[-1] = hi[-1] = -0.2
    ref = _enumerated_minimiser(S, r, w, 5, 1e-3, lo, hi)
    res = solve_box_qp(S, r, w, 5, 1e-3, lo, hi, scale=1.0)
    assert res.certified
    assert res.x[1] == 0.3 and res.x[-1] == -0.2
    assert _value(res.x, S, r, w, 5, 1e-3) == pytest.approx(_value(ref, S, r, w, 5, 1e-3), abs=1e-9)


def test_all_fixed_returns_the_point():
    S = np.ones((2, 3))
    lo = hi = np.array([0.1, -0.2, 0.3])
    res = solve_box_qp(S, np.zeros(2), np.ones(2), 3, 1e-3, lo, hi, scale=1.0)
    assert res.certified and np.array_equal(res.x, lo)


def test_gauss_newton_qp_uses_each_solver_as_asked():
    rng = np.random.default_rng(3)
    S, r, w, lo, hi = _random_qp(rng, n=4, nv=21, w_scale=1e4, r_scale=1e-2)
    scale = max(1.0, float(r @ (w * r)))
    ipm = GaussNewtonQP(21, 4, GaussNewtonSettings(eps=1e-3))
    prox = GaussNewtonQP(21, 4, GaussNewtonSettings(eps=1e-3, qp_solver="proxsuite"))
    d1 = ipm.step(S, r, w, 4, lo, hi, scale=scale)
    d2 = prox.step(S, r, w, 4, lo, hi, scale=scale)
    # the interior point's answer is used when it certifies it; otherwise the answer is
    # the best by the same certificate, never worse than the interior point's
    direct = solve_box_qp(S, r, w, 4, 1e-3, lo, hi, scale=scale)
    if direct.certified:
        assert ipm.last_solver == "interior-point" and np.array_equal(d1, direct.x)
    assert certificate(S, r, w, 4, 1e-3, lo, hi, d1) <= direct.bound
    assert sum(ipm.counts.values()) == 1 and ipm.solved
    assert prox.counts == {"interior-point": 0, "proxsuite": 1} and prox.solved
    assert _value(d1, S, r, w, 4, 1e-3) == pytest.approx(_value(d2, S, r, w, 4, 1e-3), abs=1e-8 * scale)


@pytest.mark.slow
@pytest.mark.parametrize("example", ["2dof", "mk2"])
def test_solution_does_not_depend_on_the_qp_solver(example):
    problem = example_problem(example)
    base = tocopt.SolverSettings()
    prox = replace(base, gauss_newton=replace(base.gauss_newton, qp_solver="proxsuite"))
    a = tocopt.solve(problem)
    b = tocopt.solve(problem, prox)
    assert a.status == b.status == tocopt.Status.CONVERGED
    assert b.qp_counts["interior-point"] == 0
    assert a.t_final == pytest.approx(b.t_final, rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("example", ["2dof", "mk2"])
def test_default_solve_is_bitwise_repeatable(example):
    """Without proxsuite (not bitwise repeatable, see methods/gauss_newton.py) the whole
    default solve is: the interior point certifies every QP of these two examples."""
    problem = example_problem(example)
    a = tocopt.solve(problem)
    b = tocopt.solve(problem)
    assert a.qp_counts["proxsuite"] == 0 and b.qp_counts["proxsuite"] == 0
    assert a.iterations == b.iterations and a.dt == b.dt
    assert np.array_equal(a.controls, b.controls)


def test_bad_boxes_and_non_finite_input_are_refused():
    S, r, w = np.ones((2, 3)), np.zeros(2), np.ones(2)
    with pytest.raises(ValueError, match="lower > upper"):
        solve_box_qp(S, r, w, 3, 1e-3, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.5, 1.0]), scale=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        solve_box_qp(S, np.array([np.nan, 0.0]), w, 3, 1e-3, -np.ones(3), np.ones(3), scale=1.0)
    qp = GaussNewtonQP(3, 2, GaussNewtonSettings())
    d = qp.step(np.full((2, 3), np.inf), r, w, 3, -np.ones(3), np.ones(3))
    assert not qp.solved and np.array_equal(d, np.zeros(3))


def test_bound_holds_at_the_returned_point_near_a_large_gradient_and_for_nearly_fixed_boxes():
    """Two cases where the bound used to be taken at the wrong point: slacks a few ulps
    off x - lo where the gradient is large, and a box of width 1e-14 left out."""
    S = np.array([[-31.38098081992189, -37.43344149949402, -2.366117224149375, -45.39005461328935],
                  [-0.25294739616051215, -0.17177639979466852, -0.2723896121054328, 0.05741845021993473]])
    r = np.array([-0.002368917750122394, -0.0017533420692961677])
    w = np.array([9507.755404564909, 18655.396347399852])
    lo = np.array([-0.0004416791356790774, -3.1611126611373224, -0.420221300692676, -5.835165510475018e-07])
    hi = np.array([0.001439720807092797, -2.7499946739094923, 0.8509546536779891, 3.5591367877137143e-07])
    for S_, r_, w_, lo_, hi_, N, eps in (
        (S, r, w, lo, hi, 5, 1e-5),
        (np.array([[1e3, 1.0, 0.0], [0.0, 1.0, 1.0]]), np.array([-10.0, 0.0]), np.array([1e6, 1.0]),
         np.array([0.0, -1.0, -1.0]), np.array([1e-14, 1.0, 1.0]), 1, 1e-8),
    ):
        ref = _enumerated_minimiser(S_, r_, w_, N, eps, lo_, hi_)
        res = solve_box_qp(S_, r_, w_, N, eps, lo_, hi_, scale=1.0)
        f_ref = _value(ref, S_, r_, w_, N, eps)
        excess = _value(res.x, S_, r_, w_, N, eps) - f_ref
        # up to the rounding of the values themselves (|f| ~ 1e8 in the second case)
        assert excess <= res.bound + 1e-12 + 1e-15 * abs(f_ref)
        if res.certified:
            assert excess <= 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_reduced_proxsuite_step_recovers_the_minimiser_from_its_active_set(seed):
    """Given a point whose clear bounds are those of the optimum, proxsuite on the
    remaining variables (dt always among them) gives the optimum of the whole QP."""
    rng = np.random.default_rng(50 + seed)
    # a residual the box cannot cancel, as far from the goal: most variables end on a bound
    S, r, w, lo, hi = _random_qp(rng, n=2, nv=7, w_scale=1e4, r_scale=1e2)
    N, eps = 5, 1e-8
    ref = _enumerated_minimiser(S, r, w, N, eps, lo, hi)
    qp = GaussNewtonQP(7, 2, GaussNewtonSettings(eps=eps))
    out = qp._reduced_step(S, r, w, N, lo, hi, ref)
    assert out is not None
    d, _ = out
    assert np.all(d >= lo) and np.all(d <= hi)
    f_ref = _value(ref, S, r, w, N, eps)
    assert _value(d, S, r, w, N, eps) == pytest.approx(f_ref, rel=1e-9)
    assert certificate(S, r, w, N, eps, lo, hi, d) <= 1e-9 * f_ref


def _offset_copy(a: np.ndarray, offset: int) -> np.ndarray:
    """``a`` copied into a buffer whose data starts ``offset`` bytes (a multiple of 8) past
    a 64-byte boundary: the same values at another alignment."""
    raw = np.zeros(a.size * 8 + 128, dtype=np.uint8)
    start = (-raw.ctypes.data) % 64 + offset
    out = raw[start : start + a.size * 8].view(np.float64).reshape(a.shape)
    out[...] = a
    return out


@pytest.mark.parametrize("seed", range(3))
def test_answers_repeat_to_the_bit_whatever_the_alignment(seed):
    # The solver's steps repeat exactly only if its QPs do (proxsuite's do not: see
    # GaussNewtonQP); the interior point's answer must not depend on where its inputs sit
    rng = np.random.default_rng(seed)
    S, r, w, lo, hi = _random_qp(rng, n=10, nv=101, w_scale=1e4, r_scale=1e-2)
    scale = max(1.0, float(r @ (w * r)))
    answers = []
    for offset in (0, 8, 16, 24, 40):
        args = [_offset_copy(a, offset) for a in (S, r, w, lo, hi)]
        junk = [np.empty(int(k)) for k in rng.integers(1, 4000, size=offset)]  # another heap
        res = solve_box_qp(args[0], args[1], args[2], 20, 1e-8, args[3], args[4], scale=scale)
        answers.append((res.x, res.bound, res.iterations))
        del junk
    for x, bound, iterations in answers[1:]:
        assert np.array_equal(x, answers[0][0])
        assert bound == answers[0][1] and iterations == answers[0][2]
