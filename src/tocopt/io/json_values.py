"""Python and numpy values as plain JSON values: the one conversion every file tocopt
writes goes through (result files, problem descriptions, batch rows, benchmark tables)."""

from __future__ import annotations

import math
from dataclasses import asdict, is_dataclass
from enum import Enum
from typing import Any

import numpy as np

__all__ = ["plain"]


def plain(value: Any, nonfinite_as_none: bool = False) -> Any:
    """``value`` as JSON-ready Python values.

    Dicts (keys as ``str``), lists, tuples, numpy arrays and dataclass instances become
    dicts and lists of plain values; numpy scalars become ``bool``, ``int`` or ``float``;
    an Enum member becomes its value. ``nonfinite_as_none``: inf and nan become None (JSON
    has no such numbers); otherwise they stay floats.
    """
    if isinstance(value, dict):
        return {str(k): plain(v, nonfinite_as_none) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, nonfinite_as_none) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), nonfinite_as_none)
    if is_dataclass(value) and not isinstance(value, type):
        return plain(asdict(value), nonfinite_as_none)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return None if nonfinite_as_none and not math.isfinite(value) else value
    return value
