"""What a motion does against its joint limits, from a dense re-simulation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["LimitsReport", "limits_report", "solution_limits", "DENSE_POINTS"]

#: samples per interval of the DOP853 check (the acceptance test samples at least 20)
DENSE_POINTS = 20
#: how far a range end may be passed [rad], and a speed limit, as a share of it
RANGE_TOLERANCE = 1e-4
SPEED_TOLERANCE = 1e-3


@dataclass(frozen=True)
class LimitsReport:
    """Per joint (arrays of shape (m,)): the peak speed [rad/s], its limit (inf for none),
    their ratio and when [s]; the closest approach to each range end [rad] (negative:
    outside by that much) and when. ``worst`` names the largest violation over every
    row, ``worst_value`` its size (rad for a range, share of the limit for a speed; <= 0
    when within), ``worst_time`` when; ``within`` whether every row is within its
    tolerance (1e-4 rad, 1e-3 of the speed limit). ``enforced`` says whether the solve
    enforced the limits or only measured them.
    """

    joint_names: tuple
    peak_speed: np.ndarray
    speed_limit: np.ndarray
    speed_ratio: np.ndarray
    peak_speed_time: np.ndarray
    lower_clearance: np.ndarray
    lower_time: np.ndarray
    upper_clearance: np.ndarray
    upper_time: np.ndarray
    worst: str
    worst_value: float
    worst_time: float
    within: bool
    enforced: bool = True
    samples_per_interval: int = DENSE_POINTS
    margins: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        def lst(a):
            return [float(x) if np.isfinite(x) else None for x in np.asarray(a, float)]

        return {
            "joint_names": list(self.joint_names),
            "peak_speed": lst(self.peak_speed),
            "speed_limit": lst(self.speed_limit),
            "speed_ratio": lst(self.speed_ratio),
            "peak_speed_time": lst(self.peak_speed_time),
            "lower_clearance": lst(self.lower_clearance),
            "lower_time": lst(self.lower_time),
            "upper_clearance": lst(self.upper_clearance),
            "upper_time": lst(self.upper_time),
            "worst": self.worst,
            "worst_value": float(self.worst_value),
            "worst_time": float(self.worst_time),
            "within": bool(self.within),
            "enforced": bool(self.enforced),
            "samples_per_interval": int(self.samples_per_interval),
            "margins": dict(self.margins),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "LimitsReport":
        def arr(key, none=np.inf):
            return np.array([none if x is None else x for x in d[key]], dtype=float)

        return cls(
            joint_names=tuple(d["joint_names"]),
            peak_speed=arr("peak_speed"), speed_limit=arr("speed_limit"),
            speed_ratio=arr("speed_ratio", np.nan), peak_speed_time=arr("peak_speed_time"),
            lower_clearance=arr("lower_clearance"), lower_time=arr("lower_time", np.nan),
            upper_clearance=arr("upper_clearance"), upper_time=arr("upper_time", np.nan),
            worst=str(d["worst"]), worst_value=float(d["worst_value"]),
            worst_time=float(d["worst_time"]), within=bool(d["within"]),
            enforced=bool(d.get("enforced", True)),
            samples_per_interval=int(d.get("samples_per_interval", DENSE_POINTS)),
            margins=dict(d.get("margins", {})),
        )

    def lines(self) -> list[str]:
        """Per joint: peak speed over limit, closest approach to the range; then the worst."""
        out = []
        for i, name in enumerate(self.joint_names):
            lim = self.speed_limit[i]
            ratio = f"{self.speed_ratio[i]:.3f}" if np.isfinite(lim) else "no limit"
            out.append(
                f"  {name}: peak |v| {self.peak_speed[i]:.3f} rad/s / {lim:.4g} = {ratio}"
                f" (t = {self.peak_speed_time[i]:.4f} s); range clearance "
                f"{min(self.lower_clearance[i], self.upper_clearance[i]):.4g} rad"
            )
        word = "within" if self.within else "VIOLATED"
        out.append(f"  limits {word}: worst {self.worst} at t = {self.worst_time:.4f} s "
                   f"({self.worst_in_words()})")
        return out

    def worst_in_words(self) -> str:
        """How far the worst row is from its limit, in its unit and with the side said:
        ``86.8 rad/s under the limit of 100 rad/s``, ``1.42e-05 rad outside the range,
        within the tolerance of 0.0001 rad``."""
        value = self.worst_value
        if not np.isfinite(value):
            return "no finite limit"
        speeds = [f"joint '{name}' speed" for name in self.joint_names]
        if self.worst in speeds:
            limit = float(self.speed_limit[speeds.index(self.worst)])
            size, unit, tolerance = abs(value) * limit, "rad/s", SPEED_TOLERANCE * limit
            text = f"{size:.3g} rad/s {'under' if value <= 0 else 'over'} the limit of {limit:.4g} rad/s"
        else:
            size, unit, tolerance = abs(value), "rad", RANGE_TOLERANCE
            text = f"{size:.3g} rad {'inside' if value <= 0 else 'outside'} the range"
        if value > 0 and self.within:
            text += f", within the tolerance of {tolerance:.3g} {unit}"
        return text


def limits_report(robot, t_dense, X_dense, enforced: bool = True, margins=None) -> LimitsReport:
    """The :class:`LimitsReport` of dense states ``X_dense`` (k, 2 m) at times ``t_dense``."""
    m = robot.nq
    q, v = X_dense[:, :m], X_dense[:, m:]
    lo, hi, vmax = (np.asarray(robot.position_lower), np.asarray(robot.position_upper),
                    np.asarray(robot.velocity_limit))
    speed = np.abs(v)
    i_v = np.argmax(speed, axis=0)
    peak = speed[i_v, np.arange(m)]
    ratio = np.where(np.isfinite(vmax), peak / vmax, 0.0)
    dlo = q - lo
    dhi = hi - q
    i_lo = np.argmin(dlo, axis=0)
    i_hi = np.argmin(dhi, axis=0)
    lo_c = dlo[i_lo, np.arange(m)]
    hi_c = dhi[i_hi, np.arange(m)]
    names = list(robot.joint_names)
    # the worst row: ranges in rad, speeds as share of the limit; compared in units of
    # their tolerance
    cands = []
    for i in range(m):
        cands.append((-lo_c[i] / RANGE_TOLERANCE, -lo_c[i],
                      f"joint '{names[i]}' lower range end", t_dense[i_lo[i]]))
        cands.append((-hi_c[i] / RANGE_TOLERANCE, -hi_c[i],
                      f"joint '{names[i]}' upper range end", t_dense[i_hi[i]]))
        if np.isfinite(vmax[i]):
            cands.append(((ratio[i] - 1) / SPEED_TOLERANCE, ratio[i] - 1, f"joint '{names[i]}' speed",
                          t_dense[i_v[i]]))
    score, value, label, when = max(cands, key=lambda c: c[0])
    return LimitsReport(
        joint_names=tuple(names), peak_speed=peak, speed_limit=vmax.copy(), speed_ratio=ratio,
        peak_speed_time=t_dense[i_v], lower_clearance=lo_c, lower_time=t_dense[i_lo],
        upper_clearance=hi_c, upper_time=t_dense[i_hi], worst=label, worst_value=float(value),
        worst_time=float(when), within=bool(score <= 1.0), enforced=enforced,
        margins=dict(margins or {}),
    )


def solution_limits(solution, dense_points: int = DENSE_POINTS) -> LimitsReport:
    """Re-simulate a robot solution (DOP853, ``dense_points`` per interval) and report its
    joint limits, whether or not the solve enforced them."""
    problem = solution.problem
    _, t, X = problem.resimulate(solution.controls, solution.dt, dense_points=dense_points,
                                 rtol=1e-10, atol=1e-12)
    return limits_report(problem.robot, t, X, enforced=bool(problem.state_limits))
