"""TimeOptimalProblem(torque_margin=...): planned bounds inside the physical ones."""

import numpy as np
import pytest

import tocopt
from tocopt.io.writing import solution_to_dict
from tocopt.io.reading import solution_from_dict

GOAL = np.radians([90, -90, 90, 0, 0])


def test_symmetric_bounds_are_scaled(mk2):
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6, torque_margin=0.1)
    np.testing.assert_allclose(p.u_upper, 0.9 * mk2.torque_upper, rtol=1e-15)
    np.testing.assert_allclose(p.u_lower, 0.9 * mk2.torque_lower, rtol=1e-15)
    np.testing.assert_array_equal(p.u_upper_physical, mk2.torque_upper)
    assert p.describe()["torque_margin"] == 0.1


def test_asymmetric_bounds_shrink_about_their_middle(mk2):
    lo, hi = -0.5 * mk2.torque_upper, mk2.torque_upper
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6, control_bounds=(lo, hi),
                                  torque_margin=0.2)
    # each side gives up 10 % of the width 1.5 ub
    np.testing.assert_allclose(p.u_upper, hi - 0.15 * mk2.torque_upper, rtol=1e-14)
    np.testing.assert_allclose(p.u_lower, lo + 0.15 * mk2.torque_upper, rtol=1e-14)


def test_no_margin_is_the_old_problem(mk2):
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6)
    assert p.torque_margin == 0.0
    np.testing.assert_array_equal(p.u_upper, mk2.torque_upper)
    np.testing.assert_array_equal(p.u_upper_physical, p.u_upper)


@pytest.mark.parametrize("bad", [-0.1, 1.0, 1.5, float("nan"), "0.1", True, None])
def test_bad_margins_are_refused(mk2, bad):
    with pytest.raises(tocopt.InputError, match=r"torque_margin must be"):
        tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6, torque_margin=bad)


@pytest.fixture(scope="module")
def short_solution(mk2):
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), GOAL, N=6, torque_margin=0.1)
    return tocopt.solve(p, tocopt.SolverSettings(max_iterations=1))


def test_the_margin_survives_a_result_file(short_solution, tmp_path):
    back = tocopt.load(short_solution.save(tmp_path / "r.json"))
    assert back.problem.torque_margin == 0.1
    np.testing.assert_array_equal(back.problem.u_upper, short_solution.problem.u_upper)
    np.testing.assert_array_equal(back.problem.u_upper_physical,
                                  short_solution.problem.u_upper_physical)
    assert np.all(short_solution.controls <= short_solution.problem.u_upper)


def test_a_file_without_the_margin_loads_as_none(short_solution):
    data = solution_to_dict(short_solution)
    # a result file of a tocopt before the margin: no such keys, bounds = planned
    for key in ("torque_margin", "u_lower_physical", "u_upper_physical"):
        del data["problem"][key]
    data["result"].pop("gains")
    back = solution_from_dict(data, check=False)
    assert back.problem.torque_margin == 0.0
    np.testing.assert_array_equal(back.problem.u_upper_physical, short_solution.problem.u_upper)
    assert back.gains is None


def test_the_controls_plot_draws_both_bounds(short_solution):
    from tocopt.viz.plots import plot_controls

    fig = plot_controls(short_solution)
    levels = sorted(line.get_ydata()[0] for line in fig.axes[0].lines)
    p = short_solution.problem
    np.testing.assert_allclose(levels, sorted([p.u_lower[0], p.u_upper[0], p.u_lower_physical[0],
                                              p.u_upper_physical[0]]))
