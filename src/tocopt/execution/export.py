"""Writing a sampled motion for a controller: CSV, Parquet, or a ROS JointTrajectory.

- ``csv`` and ``parquet``: one row per sample (:class:`tocopt.execution.sampling.Samples`),
  named columns with their units in the name: ``t [s]``, ``q_<joint> [rad]``,
  ``v_<joint> [rad/s]``, ``a_<joint> [rad/s^2]``, ``tau_<joint> [N m]``.
- ``ros``: a YAML (or, for a ``.json`` path, JSON) mapping shaped like
  ``trajectory_msgs/msg/JointTrajectory``: ``header`` (``stamp {sec, nanosec}``,
  ``frame_id``), ``joint_names`` (the URDF's), and ``points``, each with ``positions``,
  ``velocities``, ``accelerations``, ``effort`` and ``time_from_start {sec, nanosec}``
  (the sample time rounded to the nanosecond), so that a ROS 2 node can fill the message
  from it field by field.

Feedback gains go to a file of their own beside it (``<name>.gains.<ext>``): one row (or
entry) per feedback interval, its start and end [s] and the gain
``K[joint, state]`` (``u = u* + K (x - x*)``, x = [q, v]) [N m/rad, N m s/rad].

Every file is written atomically (:func:`tocopt.io.atomic.atomic_write`); the checks of
:func:`check_target` come first, so a bad target leaves nothing on disk.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path

import numpy as np

from tocopt.io.atomic import atomic_write
from tocopt.errors import InputError

__all__ = ["FORMATS", "joint_trajectory", "split_time", "sample_table", "gains_table",
           "gains_path", "check_target", "write_samples", "write_gains"]

#: The formats :func:`write_samples` writes.
FORMATS = ("csv", "parquet", "ros")


def split_time(t: float) -> dict:
    """``{"sec", "nanosec"}`` of a time [s] >= 0, rounded to the nanosecond
    (``builtin_interfaces/Duration``)."""
    total = int(round(float(t) * 1e9))
    return {"sec": total // 1_000_000_000, "nanosec": total % 1_000_000_000}


def joint_trajectory(samples, joint_names, frame_id: str = "") -> dict:
    """The samples as a ``trajectory_msgs/JointTrajectory``-shaped dict (plain lists)."""
    points = []
    for i in range(samples.t.shape[0]):
        points.append({
            "positions": samples.q[i].tolist(),
            "velocities": samples.v[i].tolist(),
            "accelerations": samples.a[i].tolist(),
            "effort": samples.tau[i].tolist(),
            "time_from_start": split_time(samples.t[i]),
        })
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
            "joint_names": list(joint_names), "points": points}


def sample_table(samples, joint_names) -> dict:
    """Column name (with unit) -> 1-D array, one entry per sample, in file order."""
    cols = {"t [s]": samples.t}
    for label, arr, unit in (("q", samples.q, "rad"), ("v", samples.v, "rad/s"),
                             ("a", samples.a, "rad/s^2"), ("tau", samples.tau, "N m")):
        for j, name in enumerate(joint_names):
            cols[f"{label}_{name} [{unit}]"] = arr[:, j]
    return cols


def gains_table(gains, dt: float, joint_names) -> dict:
    """Column name (with unit) -> 1-D array, one entry per feedback interval: start and end
    [s] and each ``K[joint, state]``."""
    K = np.asarray(gains.K)
    rows, m, n = K.shape
    h = dt / gains.substeps
    cols = {"t_start [s]": h * np.arange(rows), "t_end [s]": h * np.arange(1, rows + 1)}
    states = [(f"q_{name}", "N m/rad") for name in joint_names] + \
             [(f"v_{name}", "N m s/rad") for name in joint_names]
    for i, joint in enumerate(joint_names):
        for s, (state, unit) in enumerate(states):
            cols[f"K_{joint}_{state} [{unit}]"] = K[:, i, s]
    return cols


def gains_path(path: str | os.PathLike) -> Path:
    """Where the gains of an export to ``path`` go: ``name.gains.ext`` beside it."""
    p = Path(path)
    return p.with_name(f"{p.stem}.gains{p.suffix}")


def check_target(path: str | os.PathLike) -> Path:
    """``path`` as a Path if a file can be written there, else :class:`InputError`.

    The path must not be a folder; its nearest existing parent must be a writable
    folder (missing folders below it are created on writing)."""
    p = Path(path)
    if p.is_dir():
        raise InputError(f"cannot write '{p}': it is a folder; give a file name")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"cannot write '{p}': '{parent}' is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"cannot write '{p}': the folder '{parent}' is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(f"cannot write '{p}': the file is read-only")
    return p


def _ros_text(data: dict, path: Path) -> str:
    if path.suffix.lower() == ".json":
        return json.dumps(data, indent=1, allow_nan=False) + "\n"
    import yaml

    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def _write_table(cols: dict, path: Path, fmt: str, metadata: dict) -> Path:
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table({k: np.asarray(v) for k, v in cols.items()})
        table = table.replace_schema_metadata({k: json.dumps(v) for k, v in metadata.items()})
        buf = io.BytesIO()
        pq.write_table(table, buf)
        return atomic_write(path, lambda f: f.write(buf.getvalue()), binary=True)
    names = list(cols)
    data = np.column_stack([np.asarray(cols[k], dtype=float) for k in names])

    def write(f):
        f.write(",".join(names) + "\n")
        for row in data:
            f.write(",".join(repr(float(x)) for x in row) + "\n")

    return atomic_write(path, write)


def write_samples(samples, joint_names, path, fmt: str, metadata: dict | None = None) -> Path:
    """Write samples in format ``fmt`` (one of :data:`FORMATS`) to ``path``, atomically."""
    p = check_target(path)
    if fmt == "ros":
        text = _ros_text(joint_trajectory(samples, joint_names), p)
        return atomic_write(p, lambda f: f.write(text))
    if fmt not in FORMATS:
        raise InputError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    return _write_table(sample_table(samples, joint_names), p, fmt, metadata or {})


def write_gains(gains, dt: float, joint_names, path, fmt: str) -> Path:
    """Write feedback gains in format ``fmt`` beside an export to ``path``
    (:func:`gains_path`), atomically."""
    p = check_target(gains_path(path))
    if fmt == "ros":
        K = np.asarray(gains.K)
        h = dt / gains.substeps
        data = {"joint_names": list(joint_names),
                "state_names": [f"q_{j}" for j in joint_names] + [f"v_{j}" for j in joint_names],
                "law": "effort = effort* + K (x - x*), x = [positions, velocities] at the "
                       "start of each interval",
                "intervals": [{"time_from_start": split_time(h * k),
                               "duration": split_time(h), "K": K[k].tolist()}
                              for k in range(K.shape[0])]}
        text = _ros_text(data, p)
        return atomic_write(p, lambda f: f.write(text))
    return _write_table(gains_table(gains, dt, joint_names), p, fmt, {})
