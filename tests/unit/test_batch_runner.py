"""Pure decisions of the batch runner: how many tasks go into one Dask task, and the
progress line (drawn on a terminal only)."""

from __future__ import annotations

import io

from tocopt.batch.progress import Progress
from tocopt.batch.runner import chunk_size


def test_chunk_size():
    assert chunk_size(None, 10_000, 2) == 1  # nothing measured yet: one task at a time
    assert chunk_size(0.0, 10_000, 2) == 256  # tasks that take no time: the largest chunk
    assert chunk_size(0.001, 10_000, 2) == 256  # at most 256
    assert chunk_size(0.1, 10_000, 2) == 10  # 1 s of work per chunk
    assert chunk_size(0.41, 10_000, 2) == 2
    assert chunk_size(2.0, 10_000, 2) == 1  # a solve of seconds: alone
    assert chunk_size(0.0, 40, 2) == 10  # the last tasks spread over both workers
    assert chunk_size(0.0, 3, 2) == 1


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_line_on_a_terminal_only():
    quiet = io.StringIO()
    bar = Progress(4, 1, quiet)
    for status in ("converged", "failed", "error", "converged"):
        bar.update(status)
    bar.close()
    assert quiet.getvalue() == ""
    tty = _Terminal()
    bar = Progress(4, 1, tty, label="tocopt map", interval=0.0)
    for status in ("converged", "failed", "interrupted", "converged"):
        bar.update(status)
    bar.close()
    last = tty.getvalue().split("\r")[-1]
    assert last.startswith("tocopt map [########################] 4/4 done, 2 failed, "
                           "1 skipped (done before), ")
    assert "tasks/s, 00:00 left" in last and last.endswith("\x1b[K\n")
    half = Progress(4, 0, _Terminal())
    half.done, half.start = 2, 0.0
    assert "2/4 done" in half.line(now=10.0) and "0.2 tasks/s, 00:10 left" in half.line(now=10.0)
