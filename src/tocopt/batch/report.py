"""What a batch run did: :class:`BatchReport`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["BatchReport"]


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out : Path
    table : Path
        ``results.parquet``.
    data : pyarrow.Table
        Every task's row on disk, in table order (what ``results.parquet`` holds).
    ran, skipped : int
        Tasks solved in this run, and tasks already done before it.
    interrupted : bool
    wall_time : float
        [s].
    """

    out: Path
    table: Path
    data: Any
    ran: int
    skipped: int
    interrupted: bool = False
    wall_time: float = 0.0
    _rows: list | None = field(default=None, repr=False, compare=False)

    @property
    def rows(self) -> list[dict]:
        """The rows as dicts, in table order (made on first use: at 100,000 tasks that
        takes seconds, which the command line does not spend)."""
        if self._rows is None:
            self._rows = self.data.to_pylist()
        return self._rows

    def counts(self) -> dict[str, int]:
        """Tasks on disk by status."""
        statuses = self.data.column("status").value_counts().to_pylist()
        return {entry["values"]: entry["counts"] for entry in statuses}

    def summary(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in sorted(self.counts().items()))
        rate = self.ran / self.wall_time if self.wall_time > 0 else 0.0
        state = "interrupted: " if self.interrupted else ""
        return (f"{state}{len(self.rows)} tasks on disk ({counts or 'none'}); {self.ran} solved in "
                f"this run, {self.skipped} skipped as done before; {self.wall_time:.1f} s, "
                f"{rate:.2f} tasks/s\ntable: {self.table}")

