"""The progress line of a batch (``tocopt batch``, ``tocopt map``,
``solve_many(progress=True)``): a bar, tasks done and failed, the rate and the time left,
redrawn in place on a terminal and silent elsewhere (logs, CI, a pipe)."""

from __future__ import annotations

import math
import sys
import time

__all__ = ["Progress"]

#: Statuses counted as failed: a refused problem, an unexpected exception (or a task that
#: killed its workers), a solve stopped by a signal.
FAILED = ("failed", "error", "interrupted")


class Progress:
    """One line on ``stream``, redrawn at most every ``interval`` seconds and at the end.

    Parameters
    ----------
    total : int
        Tasks to run in this call.
    skipped : int
        Tasks finished before (shown, not counted in the rate).
    stream : file, optional
        Default ``sys.stderr``; nothing is drawn unless it is a terminal.
    enabled : bool
    label : str
        The line's first word(s).
    interval : float
        Least time between redraws [s] (default 0.2): at hundreds of tasks per second,
        drawing each would cost more than the tasks.
    """

    def __init__(self, total: int, skipped: int = 0, stream=None, enabled: bool = True,
                 label: str = "tocopt batch", interval: float = 0.2) -> None:
        self.total, self.skipped, self.label, self.interval = total, skipped, label, interval
        self.done = self.failed = 0
        self.stream = stream or sys.stderr
        tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.enabled = enabled and total > 0 and tty
        self.start = time.monotonic()
        self.last = -math.inf
        self.draw(force=True)

    def restart(self) -> None:
        """Count the rate from now (after a cluster has started)."""
        self.start = time.monotonic()

    def update(self, status: str) -> None:
        """One more task finished with ``status``."""
        self.done += 1
        if status in FAILED:
            self.failed += 1
        self.draw(force=self.done == self.total)

    def line(self, now: float | None = None) -> str:
        """The text of the line."""
        width = 24
        fill = int(width * self.done / self.total) if self.total else width
        elapsed = (time.monotonic() if now is None else now) - self.start
        rate = self.done / elapsed if elapsed > 0 and self.done else 0.0
        left = (self.total - self.done) / rate if rate else float("nan")
        if not math.isfinite(left):
            eta = "--:--"
        elif left >= 3600:
            eta = f"{left / 3600:.1f} h"
        else:
            eta = time.strftime("%M:%S", time.gmtime(left))
        skipped = f", {self.skipped} skipped (done before)" if self.skipped else ""
        return (f"{self.label} [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
                f"done, {self.failed} failed{skipped}, {rate:.1f} tasks/s, {eta} left")

    def draw(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < self.interval:
            return
        self.stream.write("\r" + self.line(now) + "\x1b[K")
        if self.done == self.total:
            self.stream.write("\n")
        self.last = now
        self.stream.flush()

    def close(self) -> None:
        """End the line (after an interruption, when the bar is not full)."""
        if self.enabled and self.done != self.total:
            self.stream.write("\n")
            self.stream.flush()
