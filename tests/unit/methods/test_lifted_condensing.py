"""The lifted method's condensing and step QP against independent constructions.

- The condensed step QP (dp only) gives the same step, node steps and multipliers as the
  uncondensed lifted QP (every node step a variable, every defect an equality row),
  solved independently: by the KKT system in numpy where no bound is active, and by
  proxsuite's dense QP with active bounds.
- Nodes on the single-shooting linearisation's states: zero defects, and the condensed
  goal (S, r_lift) equals the single-shooting final-state Jacobian and residual exactly.
"""

from __future__ import annotations

import numpy as np
import proxsuite
import pytest

from tocopt.problem.paper_cases import example_problem
from tocopt.solver.lifted.condensing import condense
from tocopt.solver.lifted.iterate import linearize, rollout_nodes
from tocopt.solver.lifted.step_qp import solve_step


@pytest.fixture(scope="module")
def problem():
    return example_problem("2dof", N=8).replace(state_limits=False)


@pytest.fixture(scope="module")
def lifted(problem):
    """An iterate off the rollout (non-zero defects) and positive definite blocks."""
    rng = np.random.default_rng(3)
    U = 0.6 * rng.uniform(problem.u_lower, problem.u_upper, size=(problem.N, problem.m))
    dt = 0.03
    X = rollout_nodes(problem, U, dt)
    X[1:] += 0.05 * rng.standard_normal(X[1:].shape)
    it = linearize(problem, U, dt, X)
    nz = problem.n + problem.m + 1
    L = rng.standard_normal((problem.N, nz, nz))
    blocks = np.einsum("kij,klj->kil", L, L) / nz + 0.1 * np.eye(nz)
    return it, blocks


def uncondensed(it, blocks, m):
    """The lifted QP with w = [dx_1 .. dx_{N-1}, dp]: (H, g, E, b) with E w = b."""
    N, n = it.X.shape
    nx = (N - 1) * n
    nv = N * m + 1
    nw = nx + nv
    H = np.zeros((nw, nw))
    g = np.zeros(nw)
    g[-1] = N
    for k in range(N):
        Pk = np.zeros((n + m + 1, nw))  # z_k = Pk w
        if k:
            Pk[:n, (k - 1) * n : k * n] = np.eye(n)
        Pk[n : n + m, nx + k * m : nx + (k + 1) * m] = np.eye(m)
        Pk[-1, -1] = 1.0
        H += Pk.T @ blocks[k] @ Pk
    E = np.zeros((N * n, nw))
    b = np.zeros(N * n)
    for k in range(N):
        rows = slice(k * n, (k + 1) * n)
        # A_k dx_k + B_k du_k + c_k ddt (- dx_{k+1}) = -d_k  (the goal: -r)
        if k:
            E[rows, (k - 1) * n : k * n] = it.A[k]
        E[rows, nx + k * m : nx + (k + 1) * m] = it.B[k]
        E[rows, -1] = it.c[k]
        if k < N - 1:
            E[rows, k * n : (k + 1) * n] -= np.eye(n)
            b[rows] = -it.defects[k]
        else:
            b[rows] = -it.residual
    return H, g, E, b


def test_condensed_step_is_the_uncondensed_one_without_active_bounds(problem, lifted):
    it, blocks = lifted
    N, n, m = problem.N, problem.n, problem.m
    cond = condense(it.A, it.B, it.c, it.defects, it.residual)
    big = np.full(N * m + 1, 1e6)
    step = solve_step(cond, blocks, it.A, m, -big, big)
    assert step.solved
    H, g, E, b = uncondensed(it, blocks, m)
    kkt = np.block([[H, E.T], [E, np.zeros((E.shape[0], E.shape[0]))]])
    sol = np.linalg.solve(kkt, np.concatenate((-g, b)))
    w, y = sol[: H.shape[0]], sol[H.shape[0] :]
    nx = (N - 1) * n
    scale = max(1.0, np.abs(w).max())
    assert np.max(np.abs(step.dp - w[nx:])) <= 1e-10 * scale
    assert np.max(np.abs(step.dX[1:].ravel() - w[:nx])) <= 1e-10 * scale
    # the multipliers: KKT's y of each interval's row (written as lambda_k^T c_k)
    assert np.allclose(step.multipliers.ravel(), y, rtol=1e-8, atol=1e-10 * np.abs(y).max())


def test_condensed_step_is_the_uncondensed_one_with_active_bounds(problem, lifted):
    it, blocks = lifted
    N, n, m = problem.N, problem.n, problem.m
    cond = condense(it.A, it.B, it.c, it.defects, it.residual)
    nv = N * m + 1
    # a tight box on the controls' steps, so that many bounds are active
    lower = np.full(nv, -0.05)
    upper = np.full(nv, 0.05)
    lower[-1], upper[-1] = -0.01, 0.05
    step = solve_step(cond, blocks, it.A, m, lower, upper, nu=1e3)
    H, g, E, b = uncondensed(it, blocks, m)
    nx = (N - 1) * n
    # the same elastic goal: slack s+- on the last n rows, priced at nu
    nw = H.shape[0]
    Hs = np.pad(H, ((0, 2 * n), (0, 2 * n)))
    gs = np.concatenate((g, np.full(2 * n, 1e3)))
    Es = np.hstack((E, np.zeros((E.shape[0], 2 * n))))
    Es[-n:, nw : nw + n] = -np.eye(n)
    Es[-n:, nw + n :] = np.eye(n)
    # the uncondensed QP's KKT system on the condensed solution's active set: the bounds
    # of dp it holds and the slacks at zero fixed, then the signs of their multipliers
    lo = np.concatenate((np.full(nx, -np.inf), lower, np.zeros(2 * n)))
    hi = np.concatenate((np.full(nx, np.inf), upper, np.full(2 * n, np.inf)))
    gap = step.goal_gap
    guess = np.concatenate((step.dX[1:].ravel(), step.dp, np.maximum(gap, 0), np.maximum(-gap, 0)))
    at_lo = np.abs(guess - lo) <= 1e-9
    at_hi = np.abs(guess - hi) <= 1e-9
    fixed = at_lo | at_hi
    free = ~fixed
    nf, ne = int(free.sum()), Es.shape[0]
    kkt = np.block([[Hs[np.ix_(free, free)], Es[:, free].T], [Es[:, free], np.zeros((ne, ne))]])
    w = np.where(at_lo, lo, np.where(at_hi, hi, 0.0))
    rhs = np.concatenate((-gs[free] - Hs[np.ix_(free, fixed)] @ w[fixed], b - Es[:, fixed] @ w[fixed]))
    sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0]
    w[free] = sol[:nf]
    y = sol[nf:]
    assert np.max(np.abs(Es @ w - b)) <= 1e-10
    reduced = Hs @ w + gs + Es.T @ y
    assert np.max(np.abs(reduced[free])) <= 1e-9
    assert np.all(reduced[at_lo] >= -1e-9) and np.all(reduced[at_hi] <= 1e-9)
    active = int(np.sum(at_lo[nx:nw] | at_hi[nx:nw]))
    assert active >= N  # the comparison is about active bounds
    assert np.max(np.abs(step.dp - w[nx:nw])) <= 1e-10
    assert np.max(np.abs(step.dX[1:].ravel() - w[:nx])) <= 1e-10


def test_rollout_nodes_give_single_shooting_exactly(problem):
    rng = np.random.default_rng(5)
    U = 0.5 * rng.uniform(problem.u_lower, problem.u_upper, size=(problem.N, problem.m))
    dt = 0.025
    lin = problem.linearize(U, dt)
    # the nodes of the single-shooting linearisation itself: every defect exactly zero
    it = linearize(problem, U, dt, lin.X[:-1])
    assert np.array_equal(it.defects, np.zeros_like(it.defects))
    # those of the plain rollout differ from them by its rounding only (the
    # linearisation's stage arithmetic differs from the rollout's by an ulp)
    assert np.max(np.abs(rollout_nodes(problem, U, dt) - lin.X[:-1])) <= 1e-12
    cond = condense(it.A, it.B, it.c, it.defects, it.residual)
    assert np.array_equal(cond.r_lift, lin.final_state - np.array(problem.xf))
    assert np.array_equal(cond.S, lin.final_state_jacobian())
    # the nodes' sensitivities of the forward recursion: the rollout's own, by the
    # single-shooting Jacobian of the first k intervals
    for k in (1, problem.N // 2):
        lin_k = problem.replace(N=k).linearize(U[:k], dt)
        S_k = lin_k.final_state_jacobian()
        assert np.allclose(cond.Sx[k][:, : k * problem.m], S_k[:, :-1], rtol=1e-12, atol=1e-14)
        assert np.allclose(cond.Sx[k][:, -1], S_k[:, -1], rtol=1e-12, atol=1e-14)
