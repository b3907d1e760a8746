"""tocopt: time-optimal point-to-point motions for robot arms.

Piecewise-constant ("digital") torques that move an arm from rest to rest in minimum time,
with gravity and viscous friction, the states obtained by integrating the equations of
motion (no state parametrisation). The optimiser combines steepest descent with clipping,
conjugate gradients, a fixed-cost trust-region line search and Gauss-Newton on the
linearised final-state map.

The public names::

    tocopt.Robot                 a URDF or example-robot-data arm
    tocopt.TimeOptimalProblem    start, goal, grid, bounds; final-state map and Jacobian
    tocopt.solve                 the optimiser
    tocopt.solve_many            many problems at once on Dask (tocopt.batch)
    tocopt.Scene                 obstacles (boxes, spheres, cylinders, meshes...) for clearance
    tocopt.robustness            the motion on perturbed models, open loop and with feedback
    Solution.sample              the motion at a controller's rate (tocopt.execution)
    tocopt.InputError            raised for bad input, before any work
"""

from . import startup as _startup

_startup.guard()  # the command only: a Ctrl-C while importing ends it with one line

from .choices import JacobianMethod, LineSearchKind, QPSolver, SolverMethod
from .errors import InfeasibleProblemError, InputError
from .io import load
from .integration import Integrator
from .problem import Linearization, ODESystem, TimeOptimalProblem
from .robot import Robot
from .scene import Obstacle, Scene
from .settings import (
    GaussNewtonSettings,
    LineSearchSettings,
    PenaltySettings,
    SolverSettings,
    StoppingSettings,
    SwitchingSettings,
    TrustRegionSettings,
)
from .solution import FinalStateError, IterationRecord, Solution, StartRecord, Status
from .solver import solve
from .batch import solve_many  # Dask is imported only when it is called
from .execution.feedback import Gains
from .execution.robustness import RobustnessReport, robustness
from .execution.sampling import Samples

__all__ = [
    "Robot",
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

from ._version import __version__  # noqa: E402
