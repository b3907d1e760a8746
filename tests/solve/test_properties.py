"""Properties of ``tocopt.solve`` on random serial arms (hypothesis, derandomized).

Each draw is a fixed-base chain of 2-6 revolute joints written as a URDF: masses
0.2-2 kg, link lengths 0.1-0.4 m, inertias of solid boxes (so the triangle inequality
holds), random unit joint axes, damping 0.1-1 N m s/rad, and a start and a goal inside the
joint ranges. The effort limits are set from the gravity torques at start and goal (from
Pinocchio directly) with a comfortable margin, so every draw is holdable. For every draw:

- the solver does not crash (only InputError would be acceptable, for an infeasible draw,
  and the draws are built feasible);
- the status agrees with an independent DOP853 re-simulation (CONVERGED => within
  tolerance; STALLED / UNREACHABLE, i.e. the switching rule done at the largest weight
  => not within tolerance);
- the same input gives the same output, bit for bit (checked with conjugate gradients
  only: the Gauss-Newton step falls back to proxsuite for QPs the interior point does
  not certify, and proxsuite's dense QP is not bitwise repeatable for identical inputs,
  see ``methods/gauss_newton.py``; the full default solve is checked on the examples,
  whose QPs the interior point all certifies, in ``test_interior_point.py``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import tocopt
from _status_check import assert_status_consistent
from tocopt.model.chain_urdf import LIMIT, chain_urdf, unit_vector

MAX_ITERATIONS = 150
floats = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731
vec3 = st.tuples(floats(-1, 1), floats(-1, 1), floats(-1, 1))


@st.composite
def chains(draw):
    m = draw(st.integers(2, 6))
    links = []
    for _ in range(m):
        links.append(
            {
                "mass": draw(floats(0.2, 2.0)),
                "length": draw(floats(0.1, 0.4)),
                "box": draw(st.tuples(floats(0.05, 0.2), floats(0.05, 0.2), floats(0.05, 0.2))),
                "axis": unit_vector(draw(vec3)),
                "direction": draw(vec3),
                "damping": draw(floats(0.1, 1.0)),
            }
        )
    q0 = np.array(draw(st.lists(floats(-2.0, 2.0), min_size=m, max_size=m)))
    step = np.array(draw(st.lists(floats(-0.6, 0.6), min_size=m, max_size=m)))
    qf = np.clip(q0 + step, -LIMIT, LIMIT)
    factor = draw(floats(1.5, 3.0))  # effort = factor * max |g| + offset
    offset = draw(floats(1.0, 3.0))
    N = draw(st.integers(6, 10))
    return links, q0, qf, factor, offset, N


def build(tmp_path_factory, case):
    links, q0, qf, factor, offset, N = case
    folder = tmp_path_factory.mktemp("chain")
    # gravity torques at start and goal from Pinocchio on a model with placeholder limits
    probe = folder / "probe.urdf"
    probe.write_text(chain_urdf(links, [1.0] * len(links)))
    model = pin.buildModelFromUrdf(str(probe))
    data = model.createData()
    g = np.maximum(np.abs(pin.computeGeneralizedGravity(model, data, q0)),
                   np.abs(pin.computeGeneralizedGravity(model, data, qf)))
    efforts = factor * g + offset
    path = folder / "chain.urdf"
    path.write_text(chain_urdf(links, efforts.tolist()))
    robot = tocopt.Robot.from_urdf(path)
    problem = tocopt.TimeOptimalProblem(robot, q0, qf, N=N, dt_bounds=(0.005, 0.25))
    return robot, problem, efforts, g


def _common(n):
    return dict(
        max_examples=n,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                               HealthCheck.function_scoped_fixture],
    )


def check_answer(problem, sol, solver_settings):
    """Whatever the status: finite, within the bounds, and the status agrees with an
    independent DOP853 re-simulation."""
    assert sol.status in (tocopt.Status.CONVERGED, tocopt.Status.MAX_ITERATIONS,
                          tocopt.Status.STALLED, tocopt.Status.UNREACHABLE)
    assert np.all(np.isfinite(sol.controls)) and np.isfinite(sol.dt)
    assert np.all(sol.controls >= problem.u_lower) and np.all(sol.controls <= problem.u_upper)
    assert problem.dt_bounds[0] <= sol.dt <= problem.dt_bounds[1]
    assert sol.iterations <= solver_settings.max_iterations
    assert_status_consistent(problem, sol, solver_settings)


def assert_same(first, second):
    assert second.status is first.status
    assert np.array_equal(second.controls, first.controls)
    assert second.dt == first.dt
    assert second.iterations == first.iterations
    assert np.array_equal(second.final_state_error.residual_resimulated,
                          first.final_state_error.residual_resimulated)


@settings(**_common(10))
@given(case=chains())
def test_random_chains_never_crash_and_report_truthfully(tmp_path_factory, case):
    robot, problem, efforts, g = build(tmp_path_factory, case)
    # the draw is feasible by construction: the limits exceed the holding torques
    assert np.all(robot.torque_upper > g) and np.all(robot.torque_lower < -g)
    solver_settings = tocopt.SolverSettings(max_iterations=MAX_ITERATIONS)
    check_answer(problem, tocopt.solve(problem, solver_settings), solver_settings)


@settings(**_common(8))
@given(case=chains())
def test_same_input_same_output_without_the_qp(tmp_path_factory, case):
    # conjugate gradients only: everything but the Gauss-Newton QP, bit for bit
    _, problem, _, _ = build(tmp_path_factory, case)
    solver_settings = tocopt.SolverSettings(method="cg", max_iterations=60)
    first = tocopt.solve(problem, solver_settings)
    check_answer(problem, first, solver_settings)
    assert_same(first, tocopt.solve(problem, solver_settings))
