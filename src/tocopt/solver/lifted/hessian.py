"""Curvature of the lifted Lagrangian, block by block.

The constraints' part of the Lagrangian is a sum over the intervals,
``sum_k lambda_k^T F(x_k, u_k, dt)`` with lambda_k the multiplier of interval k's
equation (its defect; the goal for the last), so its Hessian is block diagonal in the
local variables ``z_k = (x_k, u_k, dt)`` (n + m + 1 each; dt is shared, and its entries
add up when the blocks are condensed). Each block is the forward difference of the local
gradient ``J_k^T lambda_k``, ``J_k = [A_k, B_k, c_k]``, the exact interval Jacobians:
perturbing coordinate j of every interval at once is one lifted linearisation (the
intervals are independent given their nodes), so the blocks cost n + m + 1 of them.
Each block is then made positive definite by mirroring its negative eigenvalues and
flooring them (in scaled variables), so that the step QP stays convex and the condensed
and uncondensed QPs stay the same problem.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["local_gradients", "block_hessians", "convexified"]

#: forward-difference step, relative to each variable's scale
DIFFERENCE = 1e-6


def local_gradients(A: np.ndarray, B: np.ndarray, c: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """``J_k^T lambda_k`` for every interval, shape (N, n + m + 1). lam (N, n)."""
    gx = np.einsum("kij,ki->kj", A, lam)
    gu = np.einsum("kij,ki->kj", B, lam)
    gt = np.einsum("ki,ki->k", c, lam)
    return np.concatenate((gx, gu, gt[:, None]), axis=1)


def block_hessians(jacobians: Callable[[np.ndarray], tuple], Z: np.ndarray, lam: np.ndarray,
                   scale: np.ndarray, base: tuple) -> np.ndarray:
    """Forward-difference Hessians of ``lambda_k^T F_k`` in z_k, shape (N, nz, nz).

    ``jacobians(Z)`` gives (A, B, c) of every interval at the local points Z (N, nz);
    ``scale`` (nz,) the variables' scales (the difference step is DIFFERENCE times it);
    ``base`` the (A, B, c) at Z itself.
    """
    N, nz = Z.shape
    g0 = local_gradients(*base, lam)
    H = np.empty((N, nz, nz))
    for j in range(nz):
        h = DIFFERENCE * scale[j]
        Zj = Z.copy()
        Zj[:, j] += h
        H[:, :, j] = (local_gradients(*jacobians(Zj), lam) - g0) / h
    return 0.5 * (H + np.swapaxes(H, 1, 2))


def convexified(H: np.ndarray, scale: np.ndarray, floor: float) -> np.ndarray:
    """Every block with its eigenvalues replaced by ``max(|e|, floor)`` in the scaled
    variables ``z / scale`` (H (N, nz, nz), scale (nz,), floor > 0)."""
    Hs = H * scale[None, :, None] * scale[None, None, :]
    e, V = np.linalg.eigh(Hs)
    e = np.maximum(np.abs(e), floor)
    Hs = np.einsum("kij,kj,klj->kil", V, e, V)
    return Hs / scale[None, :, None] / scale[None, None, :]
