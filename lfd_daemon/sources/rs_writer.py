"""Write RealSense `.db3` recordings with `rs.software_device` + `rs.recorder` (tests, synth).

The frames go through librealsense's own recorder, so playback exercises the real reader.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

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
    finally:
        for s in (depth_sensor, color_sensor):
            s.stop()
            s.close()
        del recorder
    os.replace(tmp, path)
    return n
