"""Input checks shared by the public constructors: each raises :class:`InputError`."""

from __future__ import annotations

from typing import Any

import numpy as np

from tocopt.errors import InputError


def finite_vector(value: Any, length: int, name: str, unit: str = "") -> np.ndarray:
    """Return ``value`` as a float array of shape (length,), or raise InputError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a list of {length} numbers{unit}, got {value!r}") from None
    if arr.ndim == 0 and length == 1:
        arr = arr.reshape(1)
    if arr.shape != (length,):
        raise InputError(
            f"{name} must have {length} entries (one per joint{unit}), got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        bad = [int(i) for i in np.flatnonzero(~np.isfinite(arr))]
        raise InputError(f"{name} must be finite; entries {bad} are {arr[bad].tolist()}")
    return arr


def finite_array(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """Return ``value`` as a float array of the given shape, or raise InputError."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a numeric array of shape {shape}") from None
    if arr.shape != shape:
        raise InputError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name} must be finite everywhere; it holds NaN or infinity")
    return arr


def finite_scalar(value: Any, name: str) -> float:
    """Return ``value`` as a finite float, or raise InputError."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x):
        raise InputError(f"{name} must be finite, got {x}")
    return x


def positive_int(value: Any, name: str) -> int:
    """Return ``value`` as an int >= 1, or raise InputError."""
    if isinstance(value, (bool, np.bool_)):
        raise InputError(f"{name} must be a whole number >= 1, got {value!r}")
    if not isinstance(value, (int, np.integer)):
        try:
            as_float = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{name} must be a whole number >= 1, got {value!r}") from None
        if not as_float.is_integer():
            raise InputError(f"{name} must be a whole number >= 1, got {value!r}")
        value = int(as_float)
    if int(value) < 1:
        raise InputError(f"{name} must be >= 1, got {value}")
    return int(value)


def bounded_number(value: Any, name: str, *, low: float = 0.0, strict: bool = True) -> float:
    """Return ``value`` as a finite float above ``low`` (at or above it if not ``strict``),
    or raise InputError."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(x) or (x <= low if strict else x < low):
        sign = ">" if strict else ">="
        raise InputError(f"{name} must be finite and {sign} {low:g}, got {value!r}")
    return x


def whole_number(value: Any, name: str, low: int) -> int:
    """Return ``value``, an int (not a bool, not a float), if it is >= ``low``; else raise
    InputError."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be a whole number >= {low}, got {value!r}")
    if value < low:
        raise InputError(f"{name} must be >= {low}, got {value}")
    return int(value)


def frozen(arr: np.ndarray) -> np.ndarray:
    """A read-only copy of ``arr``: immutable objects hand out arrays nobody can edit."""
    out = np.array(arr, dtype=float, copy=True)
    out.flags.writeable = False
    return out
