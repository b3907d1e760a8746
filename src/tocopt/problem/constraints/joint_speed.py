"""Joint speed limits: ``|v_i| <= vmax_i`` [rad/s] over the whole motion."""

from __future__ import annotations

import numpy as np

from tocopt.problem.constraints.base import PathConstraint

__all__ = ["JointSpeed"]


class JointSpeed(PathConstraint):
    """Rows ``v_i / vmax_i - 1 <= 0`` and ``-v_i / vmax_i - 1 <= 0`` (relative to the
    limit, so that rows of fast and slow joints weigh alike) for the joints with a finite
    limit (state ``x = [q, v]``, m joints).

    Parameters
    ----------
    vmax : array_like, shape (m,)
        Speed limit per joint [rad/s], > 0; ``inf`` gives no row.
    names : list of str
    tolerance : float
        Largest accepted excess in the DOP853 check, as a share of the limit (1e-3).
    near : float
        Rows whose speed is above ``(1 - near) vmax`` enter the QP at their peak per
        interval; above ``(1 - tight) vmax`` at every substep (0.2 %: the substeps of a
        cruise on the limit, which the peak alone does not hold flat; UR5 move of
        ``examples/ur5_move.py``: 159 iterations instead of 173).
    """

    name = "joint speed"

    def __init__(self, vmax, names, tolerance: float = 1e-3, near: float = 0.4, tight: float = 0.002):
        vmax = np.asarray(vmax, float)
        self.m = vmax.size
        idx = np.flatnonzero(np.isfinite(vmax))
        self._idx = idx
        self.vmax = vmax
        self.rows = 2 * int(idx.size)
        self.joints = np.concatenate((idx, idx)).astype(int)
        self.labels = ([f"joint '{names[i]}' speed +{vmax[i]:.6g} rad/s" for i in idx]
                       + [f"joint '{names[i]}' speed -{vmax[i]:.6g} rad/s" for i in idx])
        self.tolerance = np.full(self.rows, float(tolerance))
        self.near = np.full(self.rows, float(near))
        self.tight = np.full(self.rows, float(tight))

    @classmethod
    def of(cls, robot):
        """The robot's speed limits as a constraint, or None if no joint has one."""
        c = cls(robot.velocity_limit, robot.joint_names)
        return c if c.rows else None

    def values(self, X):
        r = X[:, self.m + self._idx] / self.vmax[self._idx]
        return np.concatenate((r - 1.0, -r - 1.0), axis=1)

    def state_jacobian(self, X):
        J = np.zeros((X.shape[0], self.rows, X.shape[1]))
        k = self._idx.size
        inv = 1.0 / self.vmax[self._idx]
        J[:, np.arange(k), self.m + self._idx] = inv
        J[:, k + np.arange(k), self.m + self._idx] = -inv
        return J
