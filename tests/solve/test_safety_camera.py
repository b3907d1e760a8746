"""The replay's camera frames the robot: rendered in headless Chromium, the MK2's links
fill a good share of the view at the start and at the goal, and none is cut off."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from PIL import Image

import tocopt.viz

from fixtures import CHROMIUM, needs_chromium





def _shot(page, png, profile, budget_ms):
    subprocess.run(
        [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
         "--disable-background-networking", f"--user-data-dir={profile}", f"--screenshot={png}",
         "--window-size=800,600", f"--virtual-time-budget={budget_ms}", page.as_uri()],
        capture_output=True, timeout=120,
    )
    assert png.is_file()
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    # the MK2's orange and red links (the background is a blue gradient, the grid grey)
    return (rgb[..., 0] - rgb[..., 2]) > 60


@needs_chromium
@pytest.mark.parametrize("budget_ms, when", [(300, "start"), (4000, "goal held")])
def test_camera_frames_the_robot(mk2_result, tmp_path, budget_ms, when):
    page = tocopt.viz.to_html(mk2_result, tmp_path / "replay.html")
    mask = _shot(page, tmp_path / "shot.png", tmp_path / "profile", budget_ms)
    ys, xs = np.nonzero(mask)
    assert len(xs) > 500, f"the robot is hardly visible at the {when}"
    h, w = mask.shape
    # the warm links span at least 40 % of the width (the old camera: 17-31 %)...
    assert (xs.max() - xs.min()) / w >= 0.4, (xs.min(), xs.max())
    # ... and lie inside the view, clear of its edges
    assert xs.min() > 0.02 * w and xs.max() < 0.98 * w
    assert ys.min() > 0.02 * h and ys.max() < 0.98 * h
