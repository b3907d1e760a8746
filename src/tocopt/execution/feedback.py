"""Time-varying LQR gains around a time-optimal motion.

The motion's discrete zero-order-hold map ``x_{k+1} = F(x_k, u_k, dt)`` is linearised
along it (the interval Jacobians ``A_k = dF/dx``, ``B_k = dF/du`` that the solver uses,
:meth:`tocopt.TimeOptimalProblem.linearize`), and the finite-horizon discrete LQR problem

    min  sum_k (dx_k' Q dx_k + du_k' R du_k) + dx_N' Q_N dx_N,
    dx_{k+1} = A_k dx_k + B_k du_k

is solved by the backward Riccati recursion. The feedback law is then

    u_k = u*_k + K_k (x_k - x*_k),

held on interval k like the planned torque, with ``x*_k`` the planned state at the
switch ``t_k = k dt``. With ``substeps = s > 1`` the feedback runs s times per control
interval (a controller faster than the plan's switches): the same motion on the grid of
``N s`` intervals of width ``dt / s``, each planned torque held on s of them, is
linearised and the gains are those of that grid, ``K_j`` held on ``[j dt/s, (j+1) dt/s)``. The torque it adds is the share of the torque range that a
``torque_margin`` keeps free.

Default weights (Bryson's rule, each entry one over the square of an acceptable size):
``Q = diag(1 / 0.01 rad, ..., 1 / 0.1 rad/s, ...)^2`` (a deviation of 0.01 rad in
position weighs as much as 0.1 rad/s in velocity), ``R = diag(1 / (0.1 h_i))^2`` with
``h_i`` half the width of joint i's physical torque range (an action of 10 % of the
range weighs as much as those deviations), and ``Q_N = 100 Q`` (the goal counts most).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tocopt.errors import InputError

__all__ = ["Gains", "riccati_gains", "default_weights", "feedback_gains", "gains_for",
           "POSITION_SCALE", "VELOCITY_SCALE", "TORQUE_SHARE", "FINAL_WEIGHT"]

#: Acceptable position deviation of the default Q [rad].
POSITION_SCALE = 0.01
#: Acceptable velocity deviation of the default Q [rad/s].
VELOCITY_SCALE = 0.1
#: Acceptable feedback torque of the default R, as a share of half the torque range.
TORQUE_SHARE = 0.1
#: Default Q_N as a multiple of Q.
FINAL_WEIGHT = 100.0


@dataclass(frozen=True, eq=False)
class Gains:
    """Feedback gains of a motion and the weights they were computed with.

    Attributes
    ----------
    K : ndarray, shape (N, m, n)
        Gain of interval k [N m / rad, N m s / rad]: ``u_k = u*_k + K[k] (x_k - x*_k)``.
    Q : ndarray, shape (n, n)
        State weight on the switches 0..N-1.
    R : ndarray, shape (m, m)
        Torque weight.
    Q_final : ndarray, shape (n, n)
        State weight at the end.
    substeps : int
        Feedback updates per control interval; ``K`` then has ``N substeps`` rows.
    """

    K: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    Q_final: np.ndarray
    substeps: int = 1

    def to_dict(self) -> dict:
        return {"K": self.K.tolist(), "Q": self.Q.tolist(), "R": self.R.tolist(),
                "Q_final": self.Q_final.tolist(), "substeps": self.substeps}

    @classmethod
    def from_dict(cls, d: dict, N: int, m: int, n: int, where: str = "gains") -> "Gains":
        """Gains from :meth:`to_dict`'s output, shapes checked (:class:`InputError`)."""
        s = d.get("substeps", 1) if isinstance(d, dict) else None
        if isinstance(s, bool) or not isinstance(s, int) or s < 1:
            raise InputError(f"{where}: 'substeps' must be a whole number >= 1, got {s!r}")
        out = {"substeps": s}
        for key, shape in (("K", (N * s, m, n)), ("Q", (n, n)), ("R", (m, m)), ("Q_final", (n, n))):
            try:
                arr = np.array(d[key], dtype=float)
            except (KeyError, TypeError, ValueError):
                raise InputError(f"{where}: '{key}' must be numbers of shape {shape}") from None
            if arr.shape != shape or not np.all(np.isfinite(arr)):
                raise InputError(f"{where}: '{key}' must be finite numbers of shape {shape}, "
                                 f"got shape {arr.shape}")
            out[key] = arr
        return cls(**out)


def riccati_gains(A, B, Q, R, Q_final) -> tuple[np.ndarray, np.ndarray]:
    """The finite-horizon discrete LQR gains by the backward Riccati recursion.

    ``P_N = Q_N``; for k = N-1..0:
    ``K_k = -(R + B_k' P_{k+1} B_k)^{-1} B_k' P_{k+1} A_k``,
    ``P_k = Q + A_k' P_{k+1} (A_k + B_k K_k)``.

    Parameters
    ----------
    A : ndarray, shape (N, n, n)
    B : ndarray, shape (N, n, m)
    Q, Q_final : ndarray, shape (n, n)
        Symmetric positive semi-definite.
    R : ndarray, shape (m, m)
        Symmetric positive definite.

    Returns
    -------
    K : ndarray, shape (N, m, n)
        ``du_k = K_k dx_k``.
    P : ndarray, shape (N + 1, n, n)
        The cost-to-go matrices.
    """
    N, n, m = B.shape
    K = np.empty((N, m, n))
    P = np.empty((N + 1, n, n))
    P[N] = Q_final
    for k in range(N - 1, -1, -1):
        Pn = P[k + 1]
        BtP = B[k].T @ Pn
        K[k] = -np.linalg.solve(R + BtP @ B[k], BtP @ A[k])
        Pk = Q + A[k].T @ Pn @ (A[k] + B[k] @ K[k])
        P[k] = 0.5 * (Pk + Pk.T)  # symmetric against rounding
    return K, P


def default_weights(problem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q, R, Q_final) of the module's defaults for a robot problem."""
    m = problem.m
    Q = np.diag(np.r_[np.full(m, POSITION_SCALE ** -2.0), np.full(m, VELOCITY_SCALE ** -2.0)])
    lo = getattr(problem, "u_lower_physical", problem.u_lower)
    hi = getattr(problem, "u_upper_physical", problem.u_upper)
    half = 0.5 * (np.asarray(hi) - np.asarray(lo))
    R = np.diag((TORQUE_SHARE * half) ** -2.0)
    return Q, R, FINAL_WEIGHT * Q


def _weight(value, size: int, name: str, definite: bool) -> np.ndarray:
    """A weight matrix from a matrix or its diagonal; checked symmetric and (semi-)definite."""
    try:
        W = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a {size} x {size} matrix or {size} diagonal entries") from None
    if W.ndim == 1 and W.shape == (size,):
        W = np.diag(W)
    if W.shape != (size, size) or not np.all(np.isfinite(W)):
        raise InputError(f"{name} must be a finite {size} x {size} matrix or {size} diagonal "
                         f"entries, got shape {W.shape}")
    if not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
        raise InputError(f"{name} must be symmetric")
    low = float(np.linalg.eigvalsh(W).min())
    if (low <= 0.0) if definite else (low < -1e-12 * max(1.0, float(np.abs(W).max()))):
        raise InputError(f"{name} must be positive {'definite' if definite else 'semi-definite'}"
                         f" (smallest eigenvalue {low:.3g})")
    return W


def fine_grid(problem, controls, dt, substeps: int):
    """The same motion on ``substeps`` times as many intervals: (problem, controls
    (N s, m), dt / s)."""
    if substeps == 1:
        return problem, np.asarray(controls, dtype=float), float(dt)
    h = float(dt) / substeps
    fine = problem.replace(N=problem.N * substeps, dt_bounds=(h, h))
    return fine, np.repeat(np.asarray(controls, dtype=float), substeps, axis=0), h


def gains_for(problem, controls, dt, Q=None, R=None, Q_final=None, substeps: int = 1) -> Gains:
    """:class:`Gains` along the motion of ``controls`` (N, m) [N m] at interval width ``dt``
    [s]; weights default to :func:`default_weights` (a matrix or its diagonal each);
    ``substeps`` feedback updates per interval."""
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or not 1 <= substeps <= 10_000:
        raise InputError(f"substeps must be a whole number from 1 to 10000, got {substeps!r}")
    n, m = problem.n, problem.m
    Qd, Rd, Qfd = default_weights(problem) if problem.is_robot else (np.eye(n), np.eye(m), np.eye(n))
    Qw = Qd if Q is None else _weight(Q, n, "Q", definite=False)
    Rw = Rd if R is None else _weight(R, m, "R", definite=True)
    Qf = (Qfd if Q is None else FINAL_WEIGHT * Qw) if Q_final is None else _weight(
        Q_final, n, "Q_final", definite=False)
    fine, U, h = fine_grid(problem, controls, dt, int(substeps))
    lin = fine.linearize(U, h)
    K, _ = riccati_gains(lin.A, lin.B, Qw, Rw, Qf)
    return Gains(K, Qw, Rw, Qf, int(substeps))


def feedback_gains(solution, Q=None, R=None, Q_final=None, substeps: int = 1) -> np.ndarray:
    """Time-varying LQR gains along a solution, shape (N, m, n).

    Parameters
    ----------
    solution : tocopt.Solution
    Q : array_like, shape (n, n) or (n,), optional
        State weight (a matrix or its diagonal) on the switches 0..N-1; default
        ``diag(1/0.01^2 rad^-2 per joint, 1/0.1^2 (rad/s)^-2 per joint)``.
    R : array_like, shape (m, m) or (m,), optional
        Torque weight, positive definite; default ``diag(1 / (0.1 h_i)^2)`` [(N m)^-2],
        ``h_i`` half the width of joint i's physical torque range.
    Q_final : array_like, shape (n, n) or (n,), optional
        State weight at t_f; default ``100 Q``.
    substeps : int
        Feedback updates per control interval (default 1: at the switches only).

    Returns
    -------
    ndarray, shape (N substeps, m, n)
        ``K[j]`` for ``u_j = u*_j + K[j] (x_j - x*_j)`` on (sub-)interval j, x = [q, v].

    Raises
    ------
    InputError
        A weight of the wrong shape, not symmetric or not (semi-)definite.
    """
    return gains_for(solution.problem, solution.controls, solution.dt, Q, R, Q_final, substeps).K
