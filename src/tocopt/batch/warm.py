"""Warm starts of a batch: each task starts from the converged solution of the nearest
finished task (distance between the (q0, qf) pairs, in rad), resampled onto its grid."""

from __future__ import annotations

import numpy as np

__all__ = ["resample_guess", "Neighbours"]


def resample_guess(controls: np.ndarray, dt: float, N: int) -> tuple[np.ndarray, float]:
    """Piecewise-constant controls (N0, m) on width dt resampled onto N intervals of the
    same total time: interval k takes the value at its midpoint. Returns (controls
    (N, m), dt * N0 / N)."""
    U = np.asarray(controls, dtype=float)
    N0 = U.shape[0]
    if N0 == N:
        return U.copy(), float(dt)
    mid = (np.arange(N) + 0.5) / N
    return U[np.minimum((mid * N0).astype(int), N0 - 1)], float(dt) * N0 / N


class Neighbours:
    """The converged finished tasks, by (q0, qf); the nearest one to a new task."""

    def __init__(self) -> None:
        self.keys: list[np.ndarray] = []
        self.items: list[tuple[str, np.ndarray, float]] = []

    def add(self, task, controls, dt) -> None:
        self.keys.append(np.concatenate((task.q0, task.qf)))
        self.items.append((task.id, np.asarray(controls), float(dt)))

    def guess(self, task):
        if not self.keys:
            return None, None
        key = np.concatenate((task.q0, task.qf))
        i = int(np.argmin(np.linalg.norm(np.asarray(self.keys) - key, axis=1)))
        tid, U, dt = self.items[i]
        return resample_guess(U, dt, task.N), tid

