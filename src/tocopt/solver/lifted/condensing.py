"""Condensing the lifted step onto the controls and dt.

The linearised lifted constraints are

    dx_0 = 0,   dx_{k+1} = A_k dx_k + B_k du_k + c_k ddt + d_k   (k = 0 .. N-2),
    r + A_{N-1} dx_{N-1} + B_{N-1} du_{N-1} + c_{N-1} ddt = 0     (the goal),

with d_k the defects and r the goal residual. The forward recursion gives every node's
step as an affine function of ``dp = [du_0 .. du_{N-1}, ddt]``,
``dx_k = Sx_k dp + ex_k``, and the goal becomes ``S dp = -(r + e)`` with S the
single-shooting final-state Jacobian (:func:`tocopt.model.integration.final_state_jacobian`,
the same arithmetic, so the same numbers) and ``e = sum_k Phi_{N,k+1} d_k`` the defects
carried to the end. With zero defects ``e = 0`` and the condensed goal is single
shooting's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tocopt.model.integration import final_state_jacobian

__all__ = ["Condensed", "condense", "block_maps"]


@dataclass(frozen=True)
class Condensed:
    """The lifted constraints condensed onto dp.

    Attributes
    ----------
    S : ndarray, shape (n, N m + 1)
        ``d x_N / d p``: the goal rows of the condensed step.
    r_lift : ndarray, shape (n,)
        The lifted prediction of the goal residual at dp = 0, ``r + e``.
    Sx : ndarray, shape (N, n, N m + 1)
        ``dx_k = Sx[k] dp + ex[k]`` for the nodes k = 0 .. N-1 (row 0 zero).
    ex : ndarray, shape (N, n)
    """

    S: np.ndarray
    r_lift: np.ndarray
    Sx: np.ndarray
    ex: np.ndarray

    def node_steps(self, dp: np.ndarray) -> np.ndarray:
        """The node steps ``dx_k`` (N, n) that go with dp (the forward recursion's)."""
        return self.Sx @ dp + self.ex


def condense(A: np.ndarray, B: np.ndarray, c: np.ndarray, defects: np.ndarray,
             residual: np.ndarray) -> Condensed:
    """Condense the lifted constraints (see the module). Shapes: A (N, n, n), B (N, n, m),
    c (N, n), defects (N - 1, n), residual (n,)."""
    N, n, m = B.shape
    nv = N * m + 1
    Sx = np.zeros((N, n, nv))
    ex = np.zeros((N, n))
    for k in range(N - 1):
        Sx[k + 1] = A[k] @ Sx[k]
        Sx[k + 1][:, k * m : (k + 1) * m] += B[k]
        Sx[k + 1][:, -1] += c[k]
        ex[k + 1] = A[k] @ ex[k] + defects[k]
    r_lift = residual + A[-1] @ ex[-1]
    return Condensed(final_state_jacobian(A, B, c), r_lift, Sx, ex)


def block_maps(cond: Condensed, m: int) -> np.ndarray:
    """``P_k`` (N, n + m + 1, N m + 1): interval k's local step ``z_k = (dx_k, du_k, ddt)``
    is ``P_k dp + (ex_k, 0, 0)``; what a block Hessian is condensed with."""
    N, n, nv = cond.Sx.shape
    P = np.zeros((N, n + m + 1, nv))
    P[:, :n] = cond.Sx
    for k in range(N):
        P[k, n + np.arange(m), k * m + np.arange(m)] = 1.0
    P[:, -1, -1] = 1.0
    return P
