"""The pieces of the paper's optimiser (section 3), each usable on its own.

- :mod:`.objective`     J = t_f + |x_N - x_f|_Q^2, its costate gradient, rollout counting
- :mod:`.gradient`      steepest descent with clipping (eqs. 9-10)
- :mod:`.conjugate`     the conjugate direction of eq. 12
- :mod:`.linesearch`    the trust region (eq. 13) and the fixed-cost line search
- :mod:`.gauss_newton`  the box-constrained Gauss-Newton QP (interior point, proxsuite)
- :mod:`.interior_point` the structured interior point for that QP, and its certificate
- :mod:`.newton`        the Newton (SQP) step on the Lagrangian where Gauss-Newton steps are cut
- :mod:`.switching`     the CG / Gauss-Newton switching rule within a penalty stage
- :mod:`.continuation`  the growth of the penalty weights Q from stage to stage
- :mod:`.stopping`      after a stage: grow Q, refine the integrator, or stop with a status
"""

from tocopt.solver.steps.conjugate import conjugate_direction
from tocopt.solver.steps.gauss_newton import GaussNewtonQP
from tocopt.solver.steps.gradient import clip, projected_direction
from tocopt.solver.steps.linesearch import LineSearchResult, line_search, trust_region_alpha
from tocopt.solver.steps.continuation import PenaltyContinuation
from tocopt.solver.steps.objective import Objective
from tocopt.solver.stopping import Decision, StageState, decide
from tocopt.solver.steps.switching import SwitchingRule

__all__ = [
    "Objective",
    "clip",
    "projected_direction",
    "conjugate_direction",
    "trust_region_alpha",
    "line_search",
    "LineSearchResult",
    "GaussNewtonQP",
    "SwitchingRule",
    "PenaltyContinuation",
    "StageState",
    "Decision",
    "decide",
]
