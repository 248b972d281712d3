"""Write RealSense `.db3` recordings with `rs.software_device` + `rs.recorder` (tests, synth).

The frames go through librealsense's own recorder, so playback exercises the real reader.
"""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.messages import Intrinsics


def _rs_intrinsics(rs, k: Intrinsics):  # noqa: ANN001, ANN202 - pyrealsense2 types
    i = rs.intrinsics()
    i.width, i.height = k.width, k.height
    i.fx, i.fy, i.ppx, i.ppy = k.fx, k.fy, k.cx, k.cy
    i.model = rs.distortion.brown_conrady
    i.coeffs = [float(c) for c in k.dist]
    return i


def write_db3(path: Path, frames: Iterable[tuple[float, np.ndarray, np.ndarray | None]],
              intrinsics: Intrinsics, fps: float, *, depth_scale: float = 0.001) -> int:
    """Record `(t, bgr, depth_m)` frames, depth registered to colour; returns frames written.

    Written to a temporary name and renamed, so a reader never sees half a recording.
    """
    import pyrealsense2 as rs

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.part.db3")
    tmp.unlink(missing_ok=True)
    w, h = intrinsics.width, intrinsics.height
    dev = rs.software_device()
    depth_sensor, color_sensor = dev.add_sensor("Depth"), dev.add_sensor("Color")
    streams = []
    for uid, (kind, fmt, bpp) in enumerate(((rs.stream.depth, rs.format.z16, 2),
                                            (rs.stream.color, rs.format.bgr8, 3))):
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = kind, 0, uid
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = w, h, int(round(fps)), bpp, fmt
        vs.intrinsics = _rs_intrinsics(rs, intrinsics)
        streams.append(vs)
    depth_profile = depth_sensor.add_video_stream(streams[0])
    color_profile = color_sensor.add_video_stream(streams[1])
    depth_sensor.add_read_only_option(rs.option.depth_units, depth_scale)
    identity = rs.extrinsics()
    identity.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    identity.translation = [0.0, 0.0, 0.0]
    depth_profile.register_extrinsics_to(color_profile, identity)
    recorder = rs.recorder(str(tmp), dev)
    sink = rs.frame_queue(4)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(sink)
    color_sensor.start(sink)
    n = 0
    try:
        for n, (t, bgr, depth_m) in enumerate(frames, start=1):
            stamp_ms = 1000.0 * t
            pairs = [(color_sensor, color_profile, np.ascontiguousarray(bgr, np.uint8), 3)]
            if depth_m is not None:
                raw = np.clip(np.rint(np.nan_to_num(depth_m) / depth_scale), 0, 65535)
                pairs.insert(0, (depth_sensor, depth_profile, raw.astype(np.uint16), 2))
            for sensor, profile, pixels, bpp in pairs:
                f = rs.software_video_frame()
                f.pixels, f.bpp, f.stride = pixels, bpp, w * bpp
                f.timestamp, f.domain = stamp_ms, rs.timestamp_domain.hardware_clock
                f.frame_number = n - 1
                f.profile = profile.as_video_stream_profile()
                sensor.on_video_frame(f)
            while sink.poll_for_frame():
                pass
    except BaseException:
        _close(depth_sensor, color_sensor)
        del recorder
        tmp.unlink(missing_ok=True)
        raise
    _close(depth_sensor, color_sensor)
    del recorder  # the recorder writes the file's end when it is destroyed
    try:
        _check_frames(tmp, n, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return n


def _check_frames(path: Path, n: int, shown_as: Path) -> None:
    """The recorder drops what it cannot write (a full disk) without a word: count the colour
    frames in the bag's SQLite table and raise OSError when any is missing."""
    with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True)) as db:
        (kept,) = db.execute(
            "SELECT COUNT(*) FROM messages JOIN topics ON messages.topic_id = topics.id "
            "WHERE topics.name LIKE '%/Color_0/image/data%'").fetchone()
    if kept != n:
        full = shutil.disk_usage(path.parent).free < 1 << 20
        raise OSError(errno.ENOSPC if full else errno.EIO,
                      f"{os.strerror(errno.ENOSPC) if full else 'the RealSense recorder'} "
                      f"(kept {kept} of {n} frames)", str(shown_as))


def _close(*sensors: Any) -> None:
    for s in sensors:
        s.stop()
        s.close()
