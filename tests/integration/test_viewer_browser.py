"""Rerun's own web viewer in headless Chromium (software WebGL) on the demo's execution file:
the 3-D panel shows the robot and no panel is blank. Marked `browser` (two minutes on a
quiet machine: the demo, then the viewer's start in software); skipped without Chromium."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.logging_rerun.blueprint import EXECUTE_LEFT_ROWS, EXECUTE_ROWS, EXECUTE_SPLIT
from lfd_daemon.logging_rerun.screenshot import find_chromium, screenshot

pytestmark = [pytest.mark.browser,
              pytest.mark.skipif(find_chromium() is None,
                                 reason="no Chromium (scripts/setup.sh installs it as root)")]
SIZE = (1600, 900)
TOP_PX, BOTTOM_PX = 50, 45  # the viewer's top bar and the collapsed time panel
# the execute layout (blueprint.py): the 3-D view over the status on the left, the plots on
# the right
SPLIT = EXECUTE_SPLIT[0] / sum(EXECUTE_SPLIT)
LEFT_ROWS = np.array(EXECUTE_LEFT_ROWS)
ROWS = np.array(EXECUTE_ROWS)


def test_demo_execution_in_the_web_viewer(tmp_path, figures):
    assert main(["demo", "--fast", "--out", str(tmp_path / "demo")]) == 0
    png = screenshot(tmp_path / "demo" / "execute" / "run.rrd", tmp_path / "shot.png", SIZE)
    img = cv2.imread(str(png))
    h, w = img.shape[:2]
    assert (w, h) == SIZE
    top, bottom, split = TOP_PX, h - BOTTOM_PX, int(w * SPLIT)
    under = top + int(LEFT_ROWS[0] / LEFT_ROWS.sum() * (bottom - top))  # the 3-D view's end
    panel = cv2.cvtColor(img[top:under, : split - 5], cv2.COLOR_BGR2HSV)
    # the arm's light grey (panda.xml rgba 0.9) against the view's dark, green-tinted
    # background: light and unsaturated pixels
    robot = (panel[..., 2] > 110) & (panel[..., 1] < 50)
    figures.record("robot pixels in the 3-D panel", 100 * robot.mean(), "%", ">= 3")
    assert robot.mean() >= 0.03
    edges = top + np.r_[0.0, np.cumsum(ROWS) / ROWS.sum()] * (bottom - top)
    crops = {"3-D": img[top + 30 : under - 10, 10 : split - 10],
             "status": img[under + 30 : bottom - 10, 10 : split - 10]}
    for name, a, b in zip(("torques", "tracking error", "gripper"), edges[:-1], edges[1:],
                          strict=True):
        crops[name] = img[int(a) + 30 : int(b) - 10, split + 10 : w - 10]
    for name, crop in crops.items():
        figures.record(f"{name} panel pixel std", float(crop.std()), "", "> 8")
        assert crop.std() > 8, f"the {name} panel is blank"
