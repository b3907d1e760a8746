"""The page-rendering tests without Chromium: skipped on a developer's machine, failed
under CI (where .ci/run installs the browser, so a skip would hide untested pages).

The browser test files are run by a pytest of their own with an empty PATH, so that no
Chromium is found."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from fixtures import ROOT, missing_chromium_fails

BROWSER_TESTS = ["tests/solve/test_safety_camera.py", "tests/solve/test_replay_browser.py"]


@pytest.mark.parametrize("value, fails", [
    (None, False), ("", False), ("0", False), ("false", False), ("No", False),
    ("true", True), ("1", True), ("yes", True),
])
def test_ci_decides(value, fails):
    environ = {} if value is None else {"CI": value}
    assert missing_chromium_fails(environ) is fails


def _pytest_without_chromium(ci: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    env["PATH"] = ""  # no chromium, chromium-browser nor google-chrome
    if ci is not None:
        env["CI"] = ci
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-k", "renders or camera",
         *BROWSER_TESTS],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=600,
    )


def test_without_chromium_under_ci_the_browser_tests_fail():
    proc = _pytest_without_chromium("true")
    assert proc.returncode == 1, proc.stdout[-3000:]
    # the page test and the camera test's two cases, each failed at its setup, before
    # any solve, with the reason
    assert "3 errors" in proc.stdout and "passed" not in proc.stdout, proc.stdout[-3000:]
    assert proc.stdout.count("CI is set but there is no Chromium to render the page") >= 3


def test_without_chromium_elsewhere_they_skip():
    proc = _pytest_without_chromium(None)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "3 skipped" in proc.stdout and "no Chromium to render the page" in proc.stdout
