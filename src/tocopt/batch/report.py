"""What a batch run did: :class:`BatchReport`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["BatchReport"]


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out : Path
    table : Path
        ``results.parquet``.
    rows : list of dict
        Every task's row on disk, in table order.
    ran, skipped : int
        Tasks solved in this run, and tasks already done before it.
    interrupted : bool
    wall_time : float
        [s].
    """

    out: Path
    table: Path
    rows: list
    ran: int
    skipped: int
    interrupted: bool = False
    wall_time: float = 0.0

    def counts(self) -> dict[str, int]:
        c: dict[str, int] = {}
        for r in self.rows:
            c[r["status"]] = c.get(r["status"], 0) + 1
        return c

    def summary(self) -> str:
        counts = ", ".join(f"{v} {k}" for k, v in sorted(self.counts().items()))
        rate = self.ran / self.wall_time if self.wall_time > 0 else 0.0
        state = "interrupted: " if self.interrupted else ""
        return (f"{state}{len(self.rows)} tasks on disk ({counts or 'none'}); {self.ran} solved in "
                f"this run, {self.skipped} skipped as done before; {self.wall_time:.1f} s, "
                f"{rate:.2f} tasks/s\ntable: {self.table}")

