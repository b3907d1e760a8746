"""Path constraints on the motion (joint ranges, joint speeds, clearance).

See :mod:`tocopt.problem.constraints.base` for the concept: each kind gives values ``g(x) <= 0``
and ``dg/dx``; :class:`ConstraintSet` samples them along the motion and turns them into
the Gauss-Newton QP's linear inequalities.
"""

from tocopt.problem.constraints.base import ConstraintLinearization, ConstraintSet, ConstraintValues, PathConstraint
from tocopt.problem.constraints.clearance import Clearance, ClearanceReport, clearance_report
from tocopt.problem.constraints.joint_range import JointRange
from tocopt.problem.constraints.joint_speed import JointSpeed
from tocopt.problem.constraints.report import DENSE_POINTS, LimitsReport, limits_report, solution_limits

__all__ = ["PathConstraint", "ConstraintSet", "ConstraintValues", "ConstraintLinearization",
           "JointRange", "JointSpeed", "LimitsReport", "limits_report", "solution_limits",
           "DENSE_POINTS", "Clearance", "ClearanceReport", "clearance_report"]
