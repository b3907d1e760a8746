"""Joint ranges: ``lower_i <= q_i <= upper_i`` [rad] over the whole motion."""

from __future__ import annotations

import numpy as np

from tocopt.problem.constraints.base import PathConstraint

__all__ = ["JointRange"]


class JointRange(PathConstraint):
    """Rows ``q_i - upper_i <= 0`` and ``lower_i - q_i <= 0`` [rad] for the joints with
    a finite range (state ``x = [q, v]``, m joints).

    Parameters
    ----------
    lower, upper : array_like, shape (m,)
        Range per joint [rad]; infinite entries give no row.
    names : list of str
        Joint names, for messages.
    tolerance : float
        Largest accepted excursion in the DOP853 check [rad] (1e-4).
    near : float
        Rows within this distance of their limit [rad] enter the QP at their peak per
        interval; within ``tight`` at every substep.
    """

    name = "joint range"

    def __init__(self, lower, upper, names, tolerance: float = 1e-4, near: float = 0.1, tight: float = 0.0):
        lower = np.asarray(lower, float)
        upper = np.asarray(upper, float)
        self.m = lower.size
        hi = np.flatnonzero(np.isfinite(upper))
        lo = np.flatnonzero(np.isfinite(lower))
        self._hi, self._lo = hi, lo
        self.upper, self.lower = upper, lower
        self.rows = int(hi.size + lo.size)
        self.joints = np.concatenate((hi, lo)).astype(int)
        self.labels = ([f"joint '{names[i]}' upper range end {upper[i]:.6g} rad" for i in hi]
                       + [f"joint '{names[i]}' lower range end {lower[i]:.6g} rad" for i in lo])
        self.tolerance = np.full(self.rows, float(tolerance))
        self.near = np.full(self.rows, float(near))
        self.tight = np.full(self.rows, float(tight))

    @classmethod
    def of(cls, robot):
        """The robot's ranges as a constraint, or None if no joint has a finite one."""
        c = cls(robot.position_lower, robot.position_upper, robot.joint_names)
        return c if c.rows else None

    def values(self, X):
        q = X[:, : self.m]
        return np.concatenate((q[:, self._hi] - self.upper[self._hi],
                               self.lower[self._lo] - q[:, self._lo]), axis=1)

    def state_jacobian(self, X):
        J = np.zeros((X.shape[0], self.rows, X.shape[1]))
        nh = self._hi.size
        J[:, np.arange(nh), self._hi] = 1.0
        J[:, nh + np.arange(self._lo.size), self._lo] = -1.0
        return J
