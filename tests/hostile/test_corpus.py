"""Every case of the hostile-input corpus (``corpus.jsonl``, files made by
``make_corpus.py``), run as a user would: ``python -m tocopt.cli ARGS`` in a child
process with a time limit and a memory limit.

A case fails on a traceback, a death by a signal, a hang, a ``.tmp`` file left behind,
an answer other than its expected exit code, or (exit 2) anything on stderr but one line
``tocopt: error: ...`` holding the expected words (``tocopt: warning:`` lines aside).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import make_corpus

# Each case is the command in a child process (seconds of imports each): the command
# line is `slow` by the suite's rule (pyproject.toml); tests/unit/test_hostile_*.py hold
# the same defects in process, in the quick loop.
pytestmark = pytest.mark.slow

#: address space of a case [bytes]: the imports take about 1.5 GB of it; a case that
#: tries to allocate without bound (10^8 start names, a 90 GiB frame array) fails here
MEMORY_LIMIT = 4 << 30
#: wall time of a case [s]: an answer up front takes seconds; a whole solve more
TIME_LIMIT = {False: 90, True: 600}


def _limits():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


@pytest.mark.parametrize("case", [pytest.param(c, id=c["id"]) for c in make_corpus.cases()])
def test_case(case, tmp_path):
    folder = tmp_path / "case"
    argv = make_corpus.build(case, folder)
    env = dict(os.environ, MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(Path(make_corpus.HERE).parents[1] / "src"),
                                           os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "tocopt.cli", *argv], cwd=folder,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_limits, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=TIME_LIMIT[bool(case.get("slow"))])
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"{case['id']}: still running after {TIME_LIMIT[bool(case.get('slow'))]} s")
    where = f"{case['id']} (corpus.jsonl line {case['line']}): exit {proc.returncode}\n{err[-3000:]}"
    assert proc.returncode >= 0, f"killed by signal {-proc.returncode}: {where}"
    assert "Traceback (most recent call last)" not in err, where
    leftovers = [str(p.relative_to(folder)) for p in folder.rglob("*.tmp")]
    assert not leftovers, f"{where}\nleft behind: {leftovers}"
    assert proc.returncode == case["exit"], where
    if case["exit"] == 2:
        lines = [line for line in err.splitlines() if not line.startswith("tocopt: warning:")]
        assert len(lines) == 1 and lines[0].startswith("tocopt: error: "), where
        for word in case["says"]:
            assert word in lines[0], (word, where)
    if "status" in case:
        recorded = json.loads((folder / "out" / "result.json").read_text())
        assert recorded["result"]["status"] == case["status"], where
