"""The meshcat replay: the standalone page renders the robot in headless Chromium and
animates it without script errors; the live viewer serves on loopback and stops."""

from __future__ import annotations

import socket
import subprocess
import urllib.error
import urllib.parse
import urllib.request

import numpy as np
import pytest

import tocopt.viz
from PIL import Image

from fixtures import CHROMIUM, needs_chromium, mk2_result, temp_files  # noqa: F401 - fixture



def _render(page, png, profile, budget_ms):
    """Screenshot ``page`` after ``budget_ms`` of virtual time; returns the console log."""
    proc = subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={profile}", f"--screenshot={png}", "--window-size=800,600",
         f"--virtual-time-budget={budget_ms}", "--enable-logging=stderr", "--v=0",
         page.as_uri()],
        capture_output=True, text=True, timeout=120,
    )
    assert png.is_file(), proc.stderr[-2000:]
    return proc.stderr


def _robot_pixels(png) -> np.ndarray:
    """Mask of warm-coloured pixels: the MK2's orange and red links. meshcat's background
    is a blue gradient and its grid grey, so an empty scene has none."""
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    return (rgb[..., 0] - rgb[..., 2]) > 60


@pytest.fixture(scope="module")
def page(mk2_result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("replay")
    path = tocopt.viz.to_html(mk2_result, folder / "replay.html")
    assert temp_files(folder) == []
    return path


def test_page_is_standalone(page):
    html = page.read_text()
    assert html.lstrip().lower().startswith("<!doctype html>")
    # the viewer's script is inlined and nothing is fetched from the network
    assert "<script src=" not in html and "http://" not in html.split("<script>")[0]
    assert "set_animation" in html or "animation" in html


@needs_chromium
def test_page_renders_and_animates(page, tmp_path):
    early, late = tmp_path / "early.png", tmp_path / "late.png"
    log_early = _render(page, early, tmp_path / "profile1", 300)
    log_late = _render(page, late, tmp_path / "profile2", 2500)
    for log in (log_early, log_late):
        console = [l for l in log.splitlines() if "CONSOLE" in l or "Uncaught" in l]
        assert not [l for l in console if "Uncaught" in l or "Error" in l.split("source:")[0]], console
    img = np.asarray(Image.open(late).convert("L")).astype(float)
    assert img.var() > 50, "blank screenshot"
    a, b = _robot_pixels(early), _robot_pixels(late)
    assert a.sum() > 200 and b.sum() > 200, "the robot is not drawn"
    # 2.2 s of playback at quarter speed is ~0.55 s of motion: the arm has moved
    assert (a ^ b).sum() > 100


def _port_open(url) -> bool:
    parts = urllib.parse.urlsplit(url)
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((parts.hostname, parts.port)) == 0


def test_live_viewer_on_loopback_stops(mk2_result):
    replay = tocopt.viz.play(mk2_result)
    try:
        assert urllib.parse.urlsplit(replay.url).hostname == "127.0.0.1"
        assert replay.running
        with urllib.request.urlopen(replay.url, timeout=10) as r:
            assert r.status == 200 and b"meshcat" in r.read().lower()
        assert replay.q_frames.shape[1] == 5
        assert np.allclose(replay.q_frames[0], 0.0) and np.allclose(replay.q_frames[-1], mk2_result.problem.xf[:5], atol=1e-4)
    finally:
        replay.close()
    assert not replay.running
    assert not _port_open(replay.url)
    replay.close()  # idempotent
