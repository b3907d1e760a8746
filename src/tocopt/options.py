"""The names a setting can take, each defined once.

Each is a ``str`` Enum: its members compare equal to their names as strings, so the
string API (``jacobians="perturbation"``, ``qp_solver="proxsuite"``) keeps working and a
result file stores the plain name. :meth:`Choice.parse` turns a user's string into a
member, or raises :class:`~tocopt.InputError` listing the valid names.
"""

from __future__ import annotations

from enum import Enum

from tocopt.errors import InputError

__all__ = ["Choice", "SolverMethod", "LineSearchKind", "QPSolver", "JacobianMethod"]


class Choice(str, Enum):
    """A named choice; ``str(member)`` is its name as the user spells it."""

    def __str__(self) -> str:
        return self.value

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The valid names, in definition order."""
        return tuple(member.value for member in cls)

    @classmethod
    def parse(cls, value, what: str) -> "Choice":
        """The member named ``value``; InputError naming ``what`` and the valid names if
        there is none."""
        try:
            return cls(value)
        except ValueError:
            listing = ", ".join(repr(n) for n in cls.names())
            raise InputError(f"{what} must be one of {listing}, got {value!r}") from None


class SolverMethod(Choice):
    """The optimiser of :func:`tocopt.solve` (``SolverSettings.method``)."""

    SWITCHING = "switching"
    """The paper's switching rule between conjugate gradients and Gauss-Newton."""
    CG = "cg"
    """Conjugate gradients alone."""
    GN = "gn"
    """Gauss-Newton alone."""
    LIFTED = "lifted"
    """Lifted (multiple-shooting) SQP with the goal as an equality
    (:mod:`tocopt.solver.lifted`)."""


class LineSearchKind(Choice):
    """How the step size along a direction is chosen (``LineSearchSettings.kind``)."""

    GRID = "grid"
    """The paper's fixed-cost search: log-spaced trials, then refined ones."""
    BACKTRACKING = "backtracking"
    """From alpha = 1 (or the last accepted step), shrinking until J decreases."""
    MODEL = "model"
    """Backtracking from the minimiser of the Gauss-Newton model along the direction."""


class QPSolver(Choice):
    """Who solves the Gauss-Newton QP (:class:`tocopt.solver.settings.GaussNewtonSettings`)."""

    INTERIOR_POINT = "interior-point"
    """The structured interior point first, proxsuite where it does not certify."""
    PROXSUITE = "proxsuite"
    """proxsuite's dense QP only."""


class JacobianMethod(Choice):
    """How the interval maps are differentiated (:meth:`TimeOptimalProblem.linearize`)."""

    ANALYTIC = "analytic"
    """Chain rule through every RK4 stage with Pinocchio's ABA derivatives (exact)."""
    PERTURBATION = "perturbation"
    """Forward differences of each interval map."""
    PERTURBATION_CENTRAL = "perturbation-central"
    """Central differences of each interval map."""
