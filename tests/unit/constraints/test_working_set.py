"""The working set of the path constraints and the cheap path taken when it is empty.

References: the working-set rule of :meth:`ConstraintSet.linearize` read substep by
substep in plain loops here (an interval's peak within ``near`` with the substeps either
side and the interval's knots, every substep within ``tight``), the summed squared
violation over every substep and row, the Gauss-Newton QP step with every interval peak
as a row, and the generic one-substep rollout.
"""

import numpy as np
import pytest

import tocopt
from tocopt.problem.constraints import ConstraintSet
from tocopt.model.dynamics import Dynamics
from tocopt.problem.paper_cases import example_problem
from tocopt.model.integration import rk4_rollout, substep_rollout
from tocopt.solver.steps.gauss_newton import GaussNewtonQP, QPRows
from tocopt.solver.steps.objective import Objective
from tocopt.solver.settings import GaussNewtonSettings

UR5_Q0 = np.array([0.0, -1.2, 1.2, 0.0, 0.0, 0.0])
UR5_QF = UR5_Q0 + np.array([1.0, -0.8, 0.8, 0.0, 0.0, 0.0])


def _rule(cs, values, N, S):
    """{(substep, row)} of the working set, read from g + margin at substeps 0 .. N S."""
    out = set()
    for r in range(cs.rows):
        for k in range(N):
            block = range(1 + k * S, 1 + (k + 1) * S)
            peak = max(block, key=lambda t: (values[t, r], -t))  # the first maximum
            if values[peak, r] > -cs.near[r]:
                for t in (peak - 1, peak, peak + 1, k * S, (k + 1) * S):
                    if 1 <= t <= N * S:
                        out.add((t, r))
            out.update((t, r) for t in block if values[t, r] > -cs.tight[r])
    return out


def _ur5_point(ur5, N=5, seed=4):
    problem = tocopt.TimeOptimalProblem(ur5, UR5_Q0, UR5_QF, N=N)
    rng = np.random.default_rng(seed)
    U = rng.uniform(-0.7, 0.7, (N, 6)) * problem.u_upper
    return problem, U, 0.03


@pytest.mark.parametrize("shift", [-0.5, 0.0, 0.35, 0.6])
def test_working_set_is_the_rule(ur5, shift):
    """Margins from well inside every limit (an empty working set, the cheap path) to
    past some: the rows taken are those of the rule, their Jacobians those of the
    every-row linearisation, the violation the plain sum of squares."""
    problem, U, dt = _ur5_point(ur5)
    cs = ConstraintSet(problem.constraints())
    cv0 = cs.evaluate(problem, U, dt)
    # speed rows are shares of the limit, range rows radians: move both by `shift`
    # relative to the largest value, so that 0.0 puts the peak row just on its limit
    cs.margin[:] = shift - cv0.worst.max()
    cv = cs.evaluate(problem, U, dt)
    N, S = U.shape[0], cv.S
    expected = _rule(cs, cv.values, N, S)
    cl = cs.linearize(problem, U, dt, cv)
    got = set(zip(cl.samples.tolist(), cl.rows.tolist()))
    assert got == expected
    assert (len(expected) == 0) == (shift < 0)
    assert cl.G.shape == (len(expected), problem.num_variables)
    violated = np.maximum(cv.values[1:], 0.0)
    assert cv.violation == pytest.approx(float(np.sum(violated ** 2)), rel=1e-12, abs=0.0)
    assert (cv.violation == 0.0) == (shift <= 0)
    if got:
        full = cs.linearize(problem, U, dt, cv, all_rows=True)
        index = {(t, r): i for i, (t, r) in enumerate(zip(full.samples, full.rows))}
        pick = [index[(t, r)] for t, r in zip(cl.samples, cl.rows)]
        assert np.allclose(cl.G, full.G[pick], rtol=1e-12, atol=1e-14)
        assert np.array_equal(cl.g, full.g[pick])


def test_empty_working_set_gives_the_step_of_all_rows():
    """On the MK2 paper case (+-pi ranges, 100 rad/s) the working set is empty at the
    start; the Gauss-Newton step without rows is the step with every row's peak per
    interval held (400 rows, none active) to the QP's accuracy, and the objective's
    gradient is J's alone."""
    problem = example_problem("mk2")
    cs = ConstraintSet(problem.constraints())
    weights = np.full(problem.n, 100.0)
    with_cs = Objective(problem, weights, constraints=cs, rho=100.0)
    without = Objective(problem, weights)
    p = with_cs.pack(np.clip(0.6 * problem.u_upper * np.sign(np.arange(problem.N) - 9.5)[:, None],
                             problem.u_lower, problem.u_upper), 0.02)
    a, b = with_cs.linearize(p), without.linearize(p)
    assert a.clin.G.shape[0] == 0 and a.violation == 0.0
    assert np.array_equal(a.gradient, b.gradient) and a.J == b.J

    # every interval peak as a row (the rule with `near` = infinity, peaks only)
    cv = a.cvals
    N, S = problem.N, cv.S
    full = cs.linearize(problem, *with_cs.unpack(p), cv, all_rows=True)
    peaks = set(zip(cv.sample.ravel().tolist(), np.tile(np.arange(cs.rows), N).tolist()))
    keep = [i for i, tr in enumerate(zip(full.samples.tolist(), full.rows.tolist())) if tr in peaks]
    assert len(keep) == N * cs.rows
    assert np.all(full.g[keep] < -0.5)  # far from every limit
    box = np.full(problem.num_variables, 0.05)
    lo, hi = np.maximum(with_cs.lower - p, -box), np.minimum(with_cs.upper - p, box)
    Sx = a.lin.final_state_jacobian()
    step, gain = {}, {}
    for name, rows in (("none", None), ("peaks", QPRows(full.G[keep], -full.g[keep], rho=100.0))):
        qp = GaussNewtonQP(problem.num_variables, problem.n, GaussNewtonSettings())
        step[name] = qp.step(Sx, a.residual, weights, N, lo, hi, scale=max(1.0, abs(a.J)), rows=rows)
        assert qp.solved
        gain[name] = qp.predicted_decrease(Sx, a.residual, weights, N, step[name])
    # the model is flat along most of the 101 variables (rank 10 plus eps): the steps
    # agree to the QPs' tolerance, their predicted decreases closely
    assert gain["none"] > 0
    assert gain["peaks"] == pytest.approx(gain["none"], rel=1e-7)
    assert np.allclose(step["none"], step["peaks"], rtol=0, atol=1e-4 * box[0])


class _Generic(Dynamics):
    """The robot's right-hand side behind the generic interface only (no kernels)."""

    def __init__(self, robot_dyn):
        self._d = robot_dyn
        self.nx, self.nu = robot_dyn.nx, robot_dyn.nu

    def f(self, x, u):
        return self._d.f(x, u)

    def derivatives(self, x, u, fx, fu):  # pragma: no cover - not used here
        return self._d.derivatives(x, u, fx, fu)


def test_substep_rollout_is_the_one_substep_rollout(ur5):
    """The robot kernel recording every substep gives the states of N S one-substep
    intervals of repeated controls: the same kernel exactly, the generic RK4 loop of the
    right-hand side to rounding."""
    problem, U, dt = _ur5_point(ur5, N=4, seed=7)
    dyn = problem.workspace().dynamics
    S = problem.substeps(dt)
    x0 = np.array(problem.x0)
    X = substep_rollout(dyn, x0, U, dt, S)
    assert X.shape == (U.shape[0] * S + 1, problem.n)
    assert np.array_equal(X, dyn.rollout(x0, np.repeat(U, S, axis=0), dt / S, 1))
    assert np.array_equal(X[::S], problem.rollout(U, dt))
    generic = _Generic(dyn)
    ref = rk4_rollout(generic, x0, np.repeat(U, S, axis=0), dt / S, 1)
    assert np.allclose(X, ref, rtol=1e-12, atol=1e-12)
    # the generic dynamics' own substep rollout is that loop
    assert np.array_equal(substep_rollout(generic, x0, U, dt, S), ref)
