"""Bad input to ``tocopt.solve``, its settings and initial guesses (and the corners of the
robot and problem constructors that ``test_inputs.py`` does not visit) raises
:class:`tocopt.InputError` with a message that says what was wrong and what would be
right, before any work.

"Before any work" is checked by replacing Pinocchio's ABA and its derivatives (every
rollout and linearisation goes through them) with a function that fails the test.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import tocopt

Q0 = np.array([0.0, -np.pi / 2, 0.0, 0.0, 0.0])  # MK2 upright: holdable with any bounds
QF = Q0 + np.array([0.3, 0.0, 0.0, 0.0, 0.0])
N = 3


@pytest.fixture(scope="module")
def problem(mk2):
    return tocopt.TimeOptimalProblem(mk2, Q0, QF, N=N, dt_bounds=(0.005, 0.1))


@pytest.fixture
def no_work(monkeypatch):
    """Fail the test if any dynamics are evaluated."""

    def forbidden(*args, **kwargs):
        raise AssertionError("dynamics evaluated before the input was checked")

    monkeypatch.setattr(pin, "aba", forbidden)
    monkeypatch.setattr(pin, "computeABADerivatives", forbidden)


def test_the_no_work_guard_catches_a_real_solve(problem, no_work):
    with pytest.raises(AssertionError, match="dynamics evaluated"):
        tocopt.solve(problem, tocopt.SolverSettings(max_iterations=1))


def raises(words, func, *args, **kwargs):
    """Call ``func`` expecting InputError whose message contains every word given."""
    with pytest.raises(tocopt.InputError) as info:
        func(*args, **kwargs)
    message = str(info.value)
    for word in words:
        assert word in message, (word, message)
    return message


def settings(**kwargs):
    return tocopt.SolverSettings(**{"max_iterations": 5, **kwargs})


# ------------------------------------------------------------------ the problem argument
@pytest.mark.parametrize("thing", ["mk2.urdf", None, 3.0, {"N": 20}])
def test_solve_needs_a_time_optimal_problem(thing, no_work):
    raises(["TimeOptimalProblem", type(thing).__name__], tocopt.solve, thing)


def test_solve_refuses_a_robot_in_place_of_a_problem(mk2, no_work):
    raises(["TimeOptimalProblem", "Robot"], tocopt.solve, mk2)


# ------------------------------------------------------------------ settings
@pytest.mark.parametrize("preset", ["fast", "Paper", ""])
def test_unknown_preset_names_the_choices(problem, preset, no_work):
    msg = raises([repr(preset), "'default'", "'paper'"], tocopt.solve, problem, preset)
    assert msg == raises([], tocopt.SolverSettings.preset, preset)


@pytest.mark.parametrize("value", [3, {"max_iterations": 5}, tocopt.PenaltySettings()])
def test_settings_of_the_wrong_type(problem, value, no_work):
    raises(["SolverSettings", "'paper'"], tocopt.solve, problem, value)


@pytest.mark.parametrize("q", [-1, 0, -1e-12, np.nan, np.inf, -np.inf])
def test_penalty_weight_must_be_positive(problem, q, no_work):
    raises(["q_initial", "positive", "10"], tocopt.solve, problem,
           settings(penalty=tocopt.PenaltySettings(q_initial=q)))


@pytest.mark.parametrize(
    "q",
    [
        [1.0, 2.0, 3.0],  # wrong length: the state has 2 m = 10 entries
        np.ones(5),  # one per joint is not one per state
        np.ones(11),
        np.ones((2, 5)),
        np.r_[np.ones(9), -1.0],  # one bad entry
        np.r_[np.ones(9), 0.0],
        np.r_[np.ones(9), np.nan],
    ],
)
def test_penalty_weight_vector(problem, q, no_work):
    raises(["q_initial", "10 positive numbers"], tocopt.solve, problem,
           settings(penalty=tocopt.PenaltySettings(q_initial=q)))


def test_positive_penalty_vector_is_accepted(problem):
    q = np.r_[np.full(5, 1e4), np.full(5, 1e3)]
    sol = tocopt.solve(problem, settings(penalty=tocopt.PenaltySettings(q_initial=q)))
    assert sol.iterations >= 1
    np.testing.assert_array_equal(sol.history[0].q_max, 1e4)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"max_iterations": 0}, ["max_iterations", ">= 1", "0"]),
        ({"max_iterations": -5}, ["max_iterations", ">= 1"]),
        ({"method": "newton"}, ["method", "'switching'", "'cg'", "'gn'", "'newton'"]),
        ({"cg_line_search": tocopt.LineSearchSettings(kind="armijo")},
         ["cg_line_search.kind", "'grid'", "'armijo'"]),
        ({"gn_line_search": tocopt.LineSearchSettings(kind="grid", trials=1)},
         ["gn_line_search.trials", ">= 2"]),
        ({"gn_line_search": tocopt.LineSearchSettings(span=1.5)}, ["gn_line_search", "span"]),
        ({"cg_line_search": tocopt.LineSearchSettings(kind="backtracking", factor=1.0)},
         ["cg_line_search", "factor"]),
        ({"gn_line_search": tocopt.LineSearchSettings(kind="backtracking", expand=0.5)},
         ["gn_line_search.expand", "None or > 1"]),
        ({"gauss_newton": tocopt.GaussNewtonSettings(eps=0.0)}, ["gauss_newton.eps", "> 0"]),
        ({"gauss_newton": tocopt.GaussNewtonSettings(eps=-1e-3)}, ["gauss_newton.eps", "> 0"]),
        ({"gauss_newton": tocopt.GaussNewtonSettings(qp_solver="osqp")},
         ["gauss_newton.qp_solver", "'interior-point'", "'proxsuite'", "'osqp'"]),
        ({"penalty": tocopt.PenaltySettings(tol_position=0.0)}, ["tol_position", "> 0"]),
        ({"penalty": tocopt.PenaltySettings(tol_velocity=-1e-4)}, ["tol_velocity", "> 0"]),
        ({"trust_region": tocopt.TrustRegionSettings(du_fraction=0.0)}, ["trust_region.du_fraction", "> 0"]),
        ({"trust_region": tocopt.TrustRegionSettings(ddt_max=-0.5)}, ["trust_region.ddt_max", "> 0"]),
        ({"switching": tocopt.SwitchingSettings(n_cg=0)}, ["switching.n_cg", ">= 1"]),
        ({"switching": tocopt.SwitchingSettings(tol=0.0)}, ["switching.tol", "> 0"]),
        ({"max_iterations": 2.5}, ["max_iterations", "whole number"]),
        ({"max_iterations": "a"}, ["max_iterations", "whole number"]),
        ({"penalty": tocopt.PenaltySettings(q_initial="a")}, ["q_initial", "positive"]),
        ({"penalty": tocopt.PenaltySettings(q_max=10.0)}, ["q_max", "largest initial weight"]),
        ({"penalty": tocopt.PenaltySettings(tol_position=float("nan"))}, ["tol_position", "finite"]),
        ({"gauss_newton": tocopt.GaussNewtonSettings(eps=float("nan"))}, ["gauss_newton.eps", "finite"]),
        ({"callback": 3}, ["callback", "callable"]),
        ({"stopping": tocopt.StoppingSettings(max_refinements=-1)}, ["stopping.max_refinements", ">= 0"]),
        ({"stopping": tocopt.StoppingSettings(max_refinements=1.5)},
         ["stopping.max_refinements", "whole number"]),
        ({"stopping": tocopt.StoppingSettings(check_rtol=float("nan"))}, ["stopping.check_rtol", "finite"]),
        ({"stopping": tocopt.StoppingSettings(check_atol=-1.0)}, ["stopping.check_atol", "> 0"]),
        ({"stopping": tocopt.PenaltySettings()}, ["stopping", "StoppingSettings"]),
        ({"jacobians": ["analytic"]}, ["jacobians", "'analytic'"]),
        ({"jacobians": "fd"}, ["jacobians", "'analytic'"]),
    ],
)
def test_settings_that_cannot_work(problem, kwargs, words, no_work):
    args = {"max_iterations": 5, **kwargs}
    raises(words, tocopt.solve, problem, tocopt.SolverSettings(**args))


def test_unknown_jacobian_override(problem):
    raises(["'fd'", "analytic", "perturbation"], tocopt.solve, problem,
           settings(jacobians="fd"))


# ------------------------------------------------------------------ initial guesses
@pytest.mark.parametrize(
    "controls, dt, words",
    [
        (np.zeros((N - 1, 5)), 0.01, ["controls", f"({N}, 5)", f"({N - 1}, 5)"]),
        (np.zeros((N, 4)), 0.01, ["controls", f"({N}, 5)"]),
        (np.zeros(N * 5), 0.01, ["controls", f"({N}, 5)"]),
        (np.zeros((5, N)), 0.01, ["controls", f"({N}, 5)"]),
        (np.full((N, 5), np.nan), 0.01, ["controls", "NaN"]),
        (np.r_[np.zeros((N - 1, 5)), [[0, 0, np.inf, 0, 0]]], 0.01, ["controls", "finite"]),
        ([["x"] * 5] * N, 0.01, ["controls", "numeric"]),
        (np.zeros((N, 5)), np.nan, ["dt", "finite"]),
        (np.zeros((N, 5)), np.inf, ["dt", "finite"]),
        (np.zeros((N, 5)), 0.0, ["dt", "> 0"]),
        (np.zeros((N, 5)), -0.02, ["dt", "> 0"]),
        (np.zeros((N, 5)), "fast", ["dt", "number"]),
    ],
)
def test_bad_initial_guess(problem, controls, dt, words, no_work):
    raises(words, tocopt.solve, problem, settings(), initial_guess=(controls, dt))


@pytest.mark.parametrize("guess", [0.01, (np.zeros((N, 5)),), (np.zeros((N, 5)), 0.01, 1), "ab"])
def test_initial_guess_that_is_not_a_pair(problem, guess, no_work):
    with pytest.raises(tocopt.InputError) as info:
        tocopt.solve(problem, settings(), initial_guess=guess)
    msg = str(info.value)
    assert "initial_guess" in msg or "controls" in msg, msg


def test_solution_of_another_grid_as_initial_guess(mk2, problem):
    other = tocopt.TimeOptimalProblem(mk2, Q0, QF, N=N + 2, dt_bounds=(0.005, 0.1))
    warm = tocopt.solve(other, settings(max_iterations=2))
    raises(["controls", f"({N}, 5)", f"({N + 2}, 5)"], tocopt.solve, problem, settings(),
           initial_guess=warm)


def test_out_of_bounds_guess_is_projected_not_refused(problem):
    # finite but outside the torque box / dt bounds: clipped into them (documented)
    big = np.full((N, 5), 1e3)
    sol = tocopt.solve(problem, settings(max_iterations=1), initial_guess=(big, 10.0))
    np.testing.assert_array_equal(np.array(sol.initial_guess["controls"]),
                                  np.tile(problem.u_upper, (N, 1)))
    assert sol.initial_guess["dt"] == problem.dt_bounds[1]


# ------------------------------------------------------------------ problem corners
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"N": -1}, ["N", ">= 1", "-1"]),
        ({"N": 0}, ["N", ">= 1"]),
        ({"N": 2.5}, ["N", "whole number", "2.5"]),
        ({"N": True}, ["N", "whole number"]),
        ({"N": np.nan}, ["N", "whole number"]),
        ({"N": None}, ["N", "whole number"]),
        ({"dt_bounds": (0.005, np.inf)}, ["dt_max", "finite"]),
        ({"dt_bounds": (-np.inf, 0.1)}, ["dt_min", "finite"]),
        ({"dt_bounds": 0.1}, ["dt_bounds", "pair"]),
        ({"dt_bounds": (0.1, 0.2, 0.3)}, ["dt_bounds", "pair"]),
        ({"dt_bounds": None}, ["dt_bounds", "pair"]),
        ({"dt_bounds": ("a", 0.1)}, ["dt_min", "number"]),
        ({"v0": [0, 0, np.nan, 0, 0]}, ["v0", "finite"]),
        ({"vf": [0.0, 0.0]}, ["vf", "5 entries"]),
        ({"control_bounds": 5.0}, ["control_bounds", "pair"]),
        ({"control_bounds": ([-1] * 5, [1] * 5, [2] * 5)}, ["control_bounds", "pair"]),
        ({"control_bounds": ([-1] * 4, [1] * 4)}, ["control_bounds lower", "5 entries"]),
        ({"control_bounds": ([-1] * 5, [1, 1, np.inf, 1, 1])},
         ["control_bounds upper", "finite", "[2]"]),
        ({"control_bounds": ([-1, np.nan, -1, -1, -1], [1] * 5)},
         ["control_bounds lower", "finite", "[1]"]),
        ({"integrator": "rk4"}, ["integrator", "Integrator"]),
    ],
)
def test_problem_corners(mk2, kwargs, words):
    args = {"q0": Q0, "qf": QF, "N": 4, "dt_bounds": (0.005, 0.1), **kwargs}
    raises(words, tocopt.TimeOptimalProblem, mk2, **args)


def test_problem_needs_a_robot():
    raises(["Robot", "ODESystem", "str"], tocopt.TimeOptimalProblem, "mk2.urdf", Q0, QF)


def test_from_states_lengths(mk2):
    raises(["x0", "10 entries"], tocopt.TimeOptimalProblem.from_states, mk2, Q0, np.r_[QF, QF])
    raises(["xf", "finite"], tocopt.TimeOptimalProblem.from_states, mk2, np.r_[Q0, Q0 * 0],
           np.r_[QF, [np.nan] * 5])


# ------------------------------------------------------------------ robot corners
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"torque_limits": [np.inf] * 5}, ["torque_limits", "finite"]),
        ({"torque_limits": [15, 10, 5, 5, -np.inf]}, ["torque_limits", "finite", "[4]"]),
        ({"torque_limits": [0.0] * 5}, ["torque_limits", "> 0", "'joint1'", "'joint5'"]),
        ({"torque_limits": 5.0}, ["torque_limits", "5 entries"]),
        ({"torque_limits": "strong"}, ["torque_limits", "5 numbers"]),
        ({"torque_bounds": 5.0}, ["torque_bounds", "pair"]),
        ({"torque_bounds": ([-1] * 5,)}, ["torque_bounds", "pair"]),
        ({"torque_bounds": ([-np.inf] * 5, [1] * 5)}, ["torque_bounds lower", "finite"]),
        ({"torque_bounds": ([-1] * 5, [1, 1, 1, np.nan, 1])}, ["torque_bounds upper", "finite"]),
        ({"friction": np.inf}, ["friction", "finite"]),
        ({"friction": -0.5}, ["friction", ">= 0"]),
        ({"friction": [0.5, 0.5, 0.5, np.inf, 0.5]}, ["friction", "finite", "[3]"]),
        ({"friction": "sticky"}, ["friction", "number", "'sticky'"]),
        ({"friction": [0.5] * 6}, ["friction", "5 entries"]),
    ],
)
def test_robot_overrides(mk2_urdf, kwargs, words):
    raises(words, tocopt.Robot.from_urdf, mk2_urdf, **kwargs)


def _urdf(tmp_path, joints, inertia='ixx="0.01" iyy="0.01" izz="0.01"', mass="1"):
    """A chain with one link per (name, type, extra xml) joint."""
    parts = ['<?xml version="1.0"?>', '<robot name="corner">', '<link name="base"/>']
    parent = "base"
    for name, jtype, extra in joints:
        child = f"{name}_link"
        parts += [
            f'<joint name="{name}" type="{jtype}"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>{extra}</joint>',
            f'<link name="{child}"><inertial><origin xyz="0.1 0 0"/><mass value="{mass}"/>'
            f'<inertia {inertia} ixy="0" ixz="0" iyz="0"/></inertial></link>',
        ]
        parent = child
    parts.append("</robot>")
    path = tmp_path / "corner.urdf"
    path.write_text("\n".join(parts))
    return path


LIMIT = '<limit effort="5" lower="-3" upper="3" velocity="10"/>'


def test_planar_joint_is_refused(tmp_path):
    path = _urdf(tmp_path, [("slide_plane", "planar", ""), ("hinge", "revolute", LIMIT)])
    raises(["'slide_plane'", "planar", "revolute"], tocopt.Robot.from_urdf, path)


def test_prismatic_joint_is_refused_unless_locked(tmp_path):
    path = _urdf(tmp_path, [("hinge", "revolute", LIMIT), ("finger", "prismatic", LIMIT)])
    raises(["'finger'", "prismatic", "locked_joints=['finger']"], tocopt.Robot.from_urdf, path)
    robot = tocopt.Robot.from_urdf(path, locked_joints=["finger"])
    assert robot.joint_names == ["hinge"]
    raises(["'thumb'", "lock"], tocopt.Robot.from_urdf, path,
           locked_joints=["finger", "thumb"])


def test_continuous_joint_after_a_revolute_one(tmp_path):
    path = _urdf(tmp_path, [("hinge", "revolute", LIMIT),
                            ("spin", "continuous", '<limit effort="5" velocity="10"/>')])
    raises(["'spin'", "continuous", "revolute"], tocopt.Robot.from_urdf, path)


@pytest.mark.parametrize(
    "inertia, mass, words",
    [
        # principal moments that break the triangle inequality: no real body has them
        ('ixx="0.01" iyy="0.01" izz="0.05"', "1", ["'hinge'", "non-physical", "0.05"]),
        ('ixx="-0.01" iyy="0.01" izz="0.01"', "1", ["'hinge'", "non-physical"]),
        ('ixx="0.01" iyy="0.01" izz="0.01"', "-2", ["'hinge'", "mass -2"]),
    ],
)
def test_non_physical_inertia_is_refused(tmp_path, inertia, mass, words):
    path = _urdf(tmp_path, [("hinge", "revolute", LIMIT)], inertia=inertia, mass=mass)
    raises(words, tocopt.Robot.from_urdf, path)


def test_physical_inertia_on_the_edge_loads(tmp_path):
    # a thin rod: Izz = Ixx + Iyy exactly (the triangle inequality's boundary)
    path = _urdf(tmp_path, [("hinge", "revolute", LIMIT)],
                 inertia='ixx="0.01" iyy="0.02" izz="0.03"')
    assert tocopt.Robot.from_urdf(path).nq == 1
