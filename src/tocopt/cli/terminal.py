"""One line at a time onto the terminal: each line is a single write.

``print(text, file=sys.stderr)`` writes the text and its newline as two writes when the
stream writes through (as ``sys.stderr`` does when it is a pipe). The starts of a
multi-start solve run in processes of their own that share one stderr, so two such writes
from two processes could interleave into one glued line. :func:`say` hands the stream the
whole line, newline included, in one call and flushes it: a line shorter than the pipe's
atomic size (4096 bytes on Linux) reaches the reader whole.
"""

from __future__ import annotations

import sys
from typing import TextIO


def say(text: str, stream: TextIO | None = None) -> None:
    """Write ``text`` and a newline to ``stream`` (default: the current ``sys.stderr``) as one
    write, then flush it."""
    stream = sys.stderr if stream is None else stream
    stream.write(text + "\n")
    stream.flush()
