"""The exceptions tocopt raises.

Every check of user input raises :class:`InputError` (a :class:`ValueError`) before any
work starts, with a message that says what was wrong and what would be right. A solve that
does not converge is *not* an exception: it returns a :class:`tocopt.Solution` whose
``status`` says so.
"""

from __future__ import annotations

__all__ = ["InputError", "InfeasibleProblemError"]


class InputError(ValueError):
    """Bad input: a URDF, a robot, a problem definition, settings or a result file."""


class InfeasibleProblemError(InputError):
    """The problem can be seen to have no solution before solving it.

    Raised, for example, when the gravity torque needed to hold the start or the goal
    configuration exceeds a joint's torque bounds.
    """
