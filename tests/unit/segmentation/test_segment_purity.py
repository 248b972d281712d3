"""The filtering and segmentation modules import without any device, viewer or network library."""

from __future__ import annotations

import subprocess
import sys

BLOCKED = ("cv2", "mediapipe", "zenoh", "mujoco", "rerun", "pyrealsense2", "sounddevice")
MODULES = ("lfd_daemon.filtering.kalman", "lfd_daemon.filtering.bench",
           "lfd_daemon.segmentation", "lfd_daemon.segmentation.bench",
           "lfd_daemon.segmentation.records", "lfd_daemon.filtering.rotation",
           "lfd_daemon.perception.orientation", "lfd_daemon.quaternion",
           "lfd_daemon.skills.orientation")


def test_pure_modules_import_with_heavy_libraries_blocked() -> None:
    code = (f"import sys\nfor m in {BLOCKED!r}: sys.modules[m] = None\n"
            + "".join(f"import {m}\n" for m in MODULES) + "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "ok"
