"""MkDocs hook: the CLI reference quotes the command's own ``--help``, run at build time.

A line ``<!-- tocopt-help solve -->`` in a page becomes a code block with the output of
``python -m tocopt.cli solve --help`` (``<!-- tocopt-help -->``: the top-level help), run
on the tocopt of this clone (its ``src`` first on the path), so the reference cannot
drift from the options. A command that fails stops the build.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from mkdocs.exceptions import PluginError

_MARK = re.compile(r"^<!-- tocopt-help(?P<args>( [a-z]+)*) -->$", re.MULTILINE)
_SRC = Path(__file__).resolve().parents[2] / "src"


def _help(args: list[str]) -> str:
    env = dict(os.environ, COLUMNS="72")  # the width of the page's code column
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(_SRC), env.get("PYTHONPATH")]))
    run = subprocess.run([sys.executable, "-m", "tocopt.cli", *args, "--help"],
                         capture_output=True, text=True, env=env, timeout=120)
    if run.returncode != 0:
        raise PluginError(f"tocopt {' '.join(args)} --help failed: {run.stderr.strip()}")
    return run.stdout.rstrip()


def on_page_markdown(markdown: str, **kwargs) -> str:
    def block(match: re.Match) -> str:
        return "```text\n" + _help(match["args"].split()) + "\n```"

    return _MARK.sub(block, markdown)
