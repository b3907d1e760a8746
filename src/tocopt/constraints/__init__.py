"""Path constraints on the motion (joint ranges, joint speeds, clearance).

See :mod:`tocopt.constraints.base` for the concept: each kind gives values ``g(x) <= 0``
and ``dg/dx``; :class:`ConstraintSet` samples them along the motion and turns them into
the Gauss-Newton QP's linear inequalities.
"""

from .base import ConstraintLinearization, ConstraintSet, ConstraintValues, PathConstraint
from .clearance import Clearance, ClearanceReport, clearance_report
from .joint_range import JointRange
from .joint_speed import JointSpeed
from .report import DENSE_POINTS, LimitsReport, limits_report, solution_limits

__all__ = ["PathConstraint", "ConstraintSet", "ConstraintValues", "ConstraintLinearization",
           "JointRange", "JointSpeed", "LimitsReport", "limits_report", "solution_limits",
           "DENSE_POINTS", "Clearance", "ClearanceReport", "clearance_report"]
