"""Every module but the shells imports without a device, viewer, network or simulator library:
the functional core is pure. A new module is pure unless it is listed in SHELLS here."""

from __future__ import annotations

import pkgutil
import subprocess
import sys

import lfd_daemon

BLOCKED = ("cv2", "mediapipe", "zenoh", "mujoco", "rerun", "pyrealsense2", "sounddevice")
SHELLS = {  # modules that talk to a device, a viewer, the network or the simulator
    "lfd_daemon.__main__", "lfd_daemon.bench.frame_stages", "lfd_daemon.bench.sim_rate",
    "lfd_daemon.bench.trackers", "lfd_daemon.bench.zenoh_latency",
    "lfd_daemon.calibration.charuco", "lfd_daemon.daemon.live", "lfd_daemon.daemon.node",
    "lfd_daemon.daemon.sinks", "lfd_daemon.daemon.workers", "lfd_daemon.execution.motion",
    "lfd_daemon.execution.run", "lfd_daemon.logging_rerun.blueprint",
    "lfd_daemon.logging_rerun.logger", "lfd_daemon.logging_rerun.robot",
    "lfd_daemon.logging_rerun.screenshot", "lfd_daemon.logging_rerun.status", "lfd_daemon.offline",
    "lfd_daemon.perception.hands", "lfd_daemon.robot.drive", "lfd_daemon.robot.impedance",
    "lfd_daemon.robot.model", "lfd_daemon.robot.sim", "lfd_daemon.skills.rerun_log",
    "lfd_daemon.sources.bundle", "lfd_daemon.sources.images", "lfd_daemon.sources.realsense",
    "lfd_daemon.sources.record", "lfd_daemon.sources.video", "lfd_daemon.synth.generate",
    "lfd_daemon.synth.photo", "lfd_daemon.synth.pinch", "lfd_daemon.synth.render",
    "lfd_daemon.transport.link", "lfd_daemon.transport.session", "lfd_daemon.robot.node",
}


def test_pure_modules_import_with_heavy_libraries_blocked() -> None:
    modules = sorted(m.name for m in pkgutil.walk_packages(lfd_daemon.__path__, "lfd_daemon.")
                     if m.name not in SHELLS)
    assert {"lfd_daemon.session.core", "lfd_daemon.contracts", "lfd_daemon.skills.store",
            "lfd_daemon.segmentation.online", "lfd_daemon.filtering.kalman"} <= set(modules)
    code = (f"import sys\nfor m in {BLOCKED!r}: sys.modules[m] = None\n"
            + "".join(f"import {m}\n" for m in modules) + "print('ok')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "ok"
