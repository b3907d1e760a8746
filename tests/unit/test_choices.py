"""The named choices (tocopt.options): one definition, accepted as members or strings."""

import json

import numpy as np
import pytest

import tocopt
from tocopt.options import JacobianMethod, LineSearchKind, QPSolver, SolverMethod


def test_names_are_the_documented_strings():
    assert SolverMethod.names() == ("switching", "cg", "gn", "lifted")
    assert LineSearchKind.names() == ("grid", "backtracking", "model")
    assert QPSolver.names() == ("interior-point", "proxsuite")
    assert JacobianMethod.names() == ("analytic", "perturbation", "perturbation-central")
    assert tocopt.problem.time_optimal.JACOBIAN_METHODS == JacobianMethod.names()


def test_members_and_strings_are_interchangeable(mk2):
    by_member = tocopt.SolverSettings(
        method=SolverMethod.GN,
        gn_line_search=tocopt.LineSearchSettings(kind=LineSearchKind.MODEL),
        gauss_newton=tocopt.GaussNewtonSettings(qp_solver=QPSolver.PROXSUITE),
        jacobians=JacobianMethod.PERTURBATION)
    by_name = tocopt.SolverSettings(
        method="gn", gn_line_search=tocopt.LineSearchSettings(kind="model"),
        gauss_newton=tocopt.GaussNewtonSettings(qp_solver="proxsuite"), jacobians="perturbation")
    by_member.validate(10)
    # a result file stores the plain names either way
    assert json.dumps(by_member.describe()) == json.dumps(by_name.describe())
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.full(5, 0.1), N=3,
                                  jacobians=JacobianMethod.PERTURBATION_CENTRAL)
    assert p.jacobians == "perturbation-central" and type(p.jacobians) is str
    assert p.describe()["jacobians"] == "perturbation-central"


def test_qp_counts_are_keyed_by_the_solver_names(mk2):
    p = tocopt.TimeOptimalProblem(mk2, np.zeros(5), np.full(5, 0.1), N=3)
    sol = tocopt.solve(p, tocopt.SolverSettings(max_iterations=2))
    assert tuple(sol.qp_counts) == QPSolver.names()


@pytest.mark.parametrize("value", ["osqp", "", None, 3, ["proxsuite"]])
def test_parse_lists_the_names(value):
    with pytest.raises(tocopt.InputError) as info:
        QPSolver.parse(value, "gauss_newton.qp_solver")
    msg = str(info.value)
    assert "gauss_newton.qp_solver" in msg and "'interior-point', 'proxsuite'" in msg
    assert repr(value) in msg
