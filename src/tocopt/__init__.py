"""tocopt: time-optimal point-to-point motions for robot arms.

Piecewise-constant ("digital") torques that move an arm from rest to rest in minimum time,
with gravity and viscous friction, the states obtained by integrating the equations of
motion (no state parametrisation). The optimiser combines steepest descent with clipping,
conjugate gradients, a fixed-cost trust-region line search and Gauss-Newton on the
linearised final-state map.

The public names::

    tocopt.Robot                 a URDF or example-robot-data arm
    tocopt.robot_file            the path of a URDF tocopt ships (mk2, two_link)
    tocopt.example_problem       the paper's cases (mk2, 2dof) as problems
    tocopt.TimeOptimalProblem    start, goal, grid, bounds; final-state map and Jacobian
    tocopt.solve                 the optimiser
    tocopt.solve_many            many problems at once on Dask (tocopt.batch)
    tocopt.Scene                 obstacles (boxes, spheres, cylinders, meshes...) for clearance
    tocopt.robustness            the motion on perturbed models, open loop and with feedback
    Solution.sample              the motion at a controller's rate (tocopt.execution)
    tocopt.InputError            raised for bad input, before any work
"""

from tocopt import startup as _startup

_startup.guard()  # the command only: a Ctrl-C while importing ends it with one line

from tocopt.options import JacobianMethod, LineSearchKind, QPSolver, SolverMethod
from tocopt.errors import InfeasibleProblemError, InputError
from tocopt.io.reading import load
from tocopt.model.integration import Integrator
from tocopt.problem.time_optimal import Linearization, ODESystem, TimeOptimalProblem
from tocopt.model.catalog import robot_file
from tocopt.model.robot import Robot
from tocopt.problem.paper_cases import example_problem
from tocopt.problem.scene import Obstacle, Scene
from tocopt.solver.settings import (
    GaussNewtonSettings,
    LineSearchSettings,
    PenaltySettings,
    SolverSettings,
    StoppingSettings,
    SwitchingSettings,
    TrustRegionSettings,
)
from tocopt.solver.solution import FinalStateError, IterationRecord, Solution, StartRecord, Status
from tocopt.solver.entry import solve
from tocopt.batch import solve_many  # Dask is imported only when it is called
from tocopt.execution.feedback import Gains
from tocopt.execution.robustness import RobustnessReport, robustness
from tocopt.execution.sampling import Samples

__all__ = [
    "Robot",
    "robot_file",
    "example_problem",
    "TimeOptimalProblem",
    "Scene",
    "Obstacle",
    "ODESystem",
    "Integrator",
    "Linearization",
    "solve",
    "solve_many",
    "Solution",
    "Status",
    "IterationRecord",
    "FinalStateError",
    "StartRecord",
    "SolverSettings",
    "LineSearchSettings",
    "TrustRegionSettings",
    "GaussNewtonSettings",
    "SwitchingSettings",
    "PenaltySettings",
    "StoppingSettings",
    "SolverMethod",
    "LineSearchKind",
    "QPSolver",
    "JacobianMethod",
    "InputError",
    "InfeasibleProblemError",
    "load",
    "robustness",
    "RobustnessReport",
    "Samples",
    "Gains",
]

from tocopt._version import __version__  # noqa: E402
