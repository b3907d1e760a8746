"""Weighted Gram matrices ``G^T diag(w) G`` of rows that vanish beyond a leading block.

A path-constraint row sampled at a substep of interval k is ``dg/dx P_t`` with
``P_t = dx_t/dp``, which is zero on the controls of the intervals after k: the rows of
the constrained Gauss-Newton QP form a staircase (dt, the first intervals' controls, then
fewer and fewer rows). The interior point forms ``G^T diag(w) G`` at every iteration
with new weights w; a dense product spends about two thirds of its work on those zeros
(the Panda move with joint limits: 680 rows of 141 columns). Here the columns are
ordered by how many rows use them and the rows grouped by how far into that order they
reach; each group adds its leading block only.

The result is the same matrix up to rounding (the sums run in another order) for any G:
the structure decides only how much work is saved.
"""

from __future__ import annotations

import numpy as np

__all__ = ["StaircaseGram"]


class StaircaseGram:
    """``G^T diag(w) G`` for one G and many weight vectors w.

    Parameters
    ----------
    G : ndarray, shape (k, nv)
        The rows; any pattern of zeros (the saving comes from a staircase).
    max_groups : int
        At most this many row groups (each is one matrix product per call); rows are
        put into the group of the next larger reach where there would be more. Default 24.
    """

    def __init__(self, G: np.ndarray, max_groups: int = 24) -> None:
        G = np.asarray(G, float)
        if G.ndim != 2:
            raise ValueError(f"StaircaseGram: G must be 2-D, got shape {G.shape}")
        if max_groups < 1:
            raise ValueError(f"StaircaseGram: max_groups must be >= 1, got {max_groups}")
        k, nv = G.shape
        self.shape = (k, nv)
        nz = G != 0.0
        # columns used by the most rows first: in a staircase that is dt, then the
        # intervals in time order
        cols = np.argsort(-nz.sum(axis=0), kind="stable")
        nzp = nz[:, cols]
        # reach of each row: one past its last nonzero column in that order
        reach = np.where(nzp.any(axis=1), nv - np.argmax(nzp[:, ::-1], axis=1), 0)
        ends = np.unique(reach)
        if ends.size > max_groups:
            ends = np.unique(np.quantile(reach, np.linspace(0, 1, max_groups + 1)[1:],
                                         method="higher"))
        group = np.searchsorted(ends, reach)  # the smallest end >= each reach
        order = np.argsort(group, kind="stable")
        bounds = np.searchsorted(group[order], np.arange(ends.size + 1))
        Gp = G[order][:, cols]
        # per group: its rows (indices into G) and their leading block, contiguous so
        # that the product is one BLAS rank-k update
        self._groups = [(order[bounds[i]:bounds[i + 1]],
                         np.ascontiguousarray(Gp[bounds[i]:bounds[i + 1], : ends[i]]))
                        for i in range(ends.size) if bounds[i + 1] > bounds[i] and ends[i] > 0]
        self._inv = np.argsort(cols)

    def weighted(self, w: np.ndarray) -> np.ndarray:
        """``G^T diag(w) G``, shape (nv, nv), for weights w (k,) >= 0."""
        k, nv = self.shape
        w = np.asarray(w, float)
        if w.shape != (k,):
            raise ValueError(f"StaircaseGram: weights must have shape ({k},), got {w.shape}")
        sw = np.sqrt(w)
        M = np.zeros((nv, nv))
        for rows, block in self._groups:
            Bw = sw[rows][:, None] * block
            c = block.shape[1]
            M[:c, :c] += Bw.T @ Bw
        return M.take(self._inv, axis=0).take(self._inv, axis=1)
