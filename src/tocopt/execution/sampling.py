"""The motion at a controller's rate: the piecewise-constant torques re-simulated with
DOP853 and sampled on a uniform clock, with every control switch as a sample of its own.

Each control interval is integrated as its own initial-value problem, with the same
scipy DOP853 call and tolerances as the solver's final-state check
(``StoppingSettings.check_rtol`` and ``check_atol`` of the solution's settings): the
adaptive step never straddles a torque switch, and the samples inside an interval are
read from DOP853's dense output, which leaves the step sequence (and so the state at
each switch) exactly that of the check.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from tocopt.errors import InputError

__all__ = ["Samples", "sample_times", "sample", "check_rate", "MAX_RATE_HZ", "SNAP"]

#: The highest sample rate accepted [Hz]: 1 MHz, well above any arm controller (500 Hz
#: for a UR, 1 kHz for a Franka).
MAX_RATE_HZ = 1.0e6

#: A clock sample closer than this share of the sample period to a control switch is
#: taken at the switch itself, so that no two samples lie a rounding error apart (at
#: 1 MHz they stay more than 1 ns apart: distinct in a ROS time_from_start).
SNAP = 2e-3

# the solver's check tolerances, for solutions whose settings do not record them
_CHECK_RTOL, _CHECK_ATOL = 1e-10, 1e-12


@dataclass(frozen=True)
class Samples:
    """A motion sampled in time; unpacks as ``t, q, v, a, tau = samples``.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times [s], strictly increasing, from 0 to t_f: the clock ticks ``j / rate``
        and the control switches ``k dt`` (each once).
    q, v, a : ndarray, shape (K, m)
        Joint positions [rad], velocities [rad/s] and accelerations [rad/s^2] (the ABA
        acceleration under the held torque, friction included).
    tau : ndarray, shape (K, m)
        The torque held at each sample [N m]: ``u_k`` on ``[k dt, (k + 1) dt)``; at t_f
        the last interval's torque (the motion's end, approached from the left).
    knots : ndarray of int, shape (N + 1,)
        The rows of the control switches ``t = k dt``, k = 0..N.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    knots: np.ndarray

    def __iter__(self):
        return iter((self.t, self.q, self.v, self.a, self.tau))

    @property
    def interval(self) -> np.ndarray:
        """The control interval k of each sample, shape (K,) (N - 1 for t_f)."""
        k = np.searchsorted(self.knots, np.arange(self.t.shape[0]), side="right") - 1
        return np.minimum(k, self.knots.shape[0] - 2)


def check_rate(rate_hz) -> float:
    """``rate_hz`` as a float in (0, 1 MHz], else :class:`InputError`."""
    if isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float, np.integer, np.floating)):
        raise InputError(f"the sample rate must be a number of Hz, got {rate_hz!r}")
    r = float(rate_hz)
    if not (math.isfinite(r) and 0.0 < r <= MAX_RATE_HZ):
        raise InputError(f"the sample rate must be > 0 and at most {MAX_RATE_HZ:g} Hz "
                         f"(1 MHz), got {rate_hz!r}")
    return r


def sample_times(N: int, dt: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The sample clock of :func:`sample`: the ticks ``j / rate_hz`` in ``[0, N dt]`` merged
    with the switches ``k dt``.

    A tick within :data:`SNAP` of a period of a switch is taken at the switch.

    Parameters
    ----------
    N : int
        Control intervals.
    dt : float
        Interval width [s].
    rate_hz : float
        Clock rate [Hz].

    Returns
    -------
    t : ndarray, shape (K,)
        Strictly increasing times [s], ``t[0] = 0``, ``t[-1] = N dt``.
    knots : ndarray of int, shape (N + 1,)
        The rows of ``t`` that are the switches.
    """
    period = 1.0 / rate_hz
    switches = dt * np.arange(N + 1)
    t_f = switches[-1]
    ticks = np.arange(int(math.floor(t_f * rate_hz * (1 + 1e-12))) + 1) * period
    # distance of each tick to its nearest switch
    k = np.clip(np.rint(ticks / dt).astype(int), 0, N)
    keep = (np.abs(ticks - switches[k]) > SNAP * period) & (ticks < t_f)
    t = np.concatenate((switches, ticks[keep]))
    order = np.argsort(t, kind="stable")
    t = t[order]
    knots = np.flatnonzero(order < N + 1)
    return t, knots


def check_tolerances(solution) -> tuple[float, float]:
    """(rtol, atol) of the solution's DOP853 final-state check (its recorded stopping
    settings; 1e-10 and 1e-12 when none are recorded)."""
    stopping = solution.settings.get("stopping", {}) if isinstance(solution.settings, dict) else {}
    return (float(stopping.get("check_rtol", _CHECK_RTOL)),
            float(stopping.get("check_atol", _CHECK_ATOL)))


def sample(solution, rate_hz: float) -> Samples:
    """The solution's motion re-simulated with DOP853 and sampled at ``rate_hz``.

    Parameters
    ----------
    solution : tocopt.Solution
        A solution of a robot problem.
    rate_hz : float
        The controller's rate [Hz], in (0, 1e6].

    Returns
    -------
    Samples
        At the switches the states are those of the solver's DOP853 check
        (:meth:`tocopt.TimeOptimalProblem.resimulate` at the check's tolerances), bit for
        bit; between them, DOP853's dense output of the same steps.

    Raises
    ------
    InputError
        A rate outside (0, 1 MHz], or a problem that is not a robot (its state is not
        ``[q, v]``).
    """
    rate = check_rate(rate_hz)
    problem = solution.problem
    if not getattr(problem, "is_robot", False):
        raise InputError("sample() needs a robot problem: the state of an ODESystem is not "
                         "[q, v]")
    U = np.asarray(solution.controls, dtype=float)
    dt = float(solution.dt)
    N, m = U.shape
    rtol, atol = check_tolerances(solution)
    t, knots = sample_times(N, dt, rate)
    dyn = problem.workspace().dynamics
    X = np.empty((t.shape[0], 2 * m))
    X[0] = problem.x0
    tau = np.empty((t.shape[0], m))
    for k in range(N):
        u = U[k]
        lo, hi = knots[k], knots[k + 1]
        tau[lo:hi] = u
        t0 = k * dt
        sol = solve_ivp(lambda _t, x: dyn.f(x, u), (t0, t0 + dt), X[lo], method="DOP853",
                        rtol=rtol, atol=atol, dense_output=hi > lo + 1)
        if not sol.success:  # pragma: no cover - DOP853 on a smooth ODE
            raise RuntimeError(f"DOP853 failed on interval {k}: {sol.message}")
        if hi > lo + 1:
            X[lo + 1 : hi] = sol.sol(t[lo + 1 : hi]).T
        # the switch from the last step, not the interpolant: the check's own state
        X[hi] = sol.y[:, -1]
    tau[-1] = U[-1]
    q, v = X[:, :m], X[:, m:]
    a = np.array([dyn.acceleration(q[i], v[i], tau[i]) for i in range(t.shape[0])])
    return Samples(t, q.copy(), v.copy(), a, tau, knots)
