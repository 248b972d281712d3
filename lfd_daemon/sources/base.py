"""What every frame source shares: the interface, depth clipping and real-time pacing."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from lfd_daemon.config import CameraConfig
from lfd_daemon.messages import Frame, Intrinsics

LIVE_KINDS = ("webcam", "realsense")  # stamped with time.monotonic(), as a microphone is


class FrameSource:
    """A stream of `Frame`s, opened as a context manager, read once, never held in memory.

    `n_frames` is known for files (None for live devices); the sidecar paths are set by
    sources that carry audio, a transcript or ground truth (bundles, synthetic `.db3`).
    """

    kind: str = "?"
    intrinsics: Intrinsics
    has_depth: bool = False
    n_frames: int | None = None
    audio_path: Path | None = None
    transcript_path: Path | None = None
    audio_offset_s: float = 0.0
    truth_path: Path | None = None
    paced: bool = False  # deliver recorded frames at their own rate (set by `open_source`)

    def frames(self) -> Iterator[Frame]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        return paced(self.frames()) if self.paced else self.frames()

    def close(self) -> None:
        """Release the device or file; safe to call twice."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def clip_depth(depth_m: np.ndarray, max_depth_m: float | None) -> np.ndarray:
    """Zero (= no reading) beyond the clip distance, in place, as the source paper clips at 1 m."""
    if max_depth_m is not None:
        depth_m[depth_m > max_depth_m] = 0.0
    return depth_m


def paced(frames: Iterator[Frame]) -> Iterator[Frame]:
    """Deliver recorded frames no earlier than their timestamps, on the monotonic clock."""
    t0 = None
    for f in frames:
        now = time.monotonic()
        if t0 is None:
            t0 = now - f.t
        wait = t0 + f.t - now
        if wait > 0:
            time.sleep(wait)
        yield f


def with_size(k: Intrinsics | None, width: int, height: int, cam: CameraConfig) -> Intrinsics:
    """`--intrinsics` (which carry no size) completed with the image size, else the config's
    calibrated ones (rescaled if the image is another size), else from the field of view."""
    if k is not None:
        return Intrinsics(k.fx, k.fy, k.cx, k.cy, width, height, k.dist)
    if not cam.intrinsics:
        return Intrinsics.from_fov(width, height, cam.hfov_deg)
    fx, fy, cx, cy = cam.intrinsics
    sx, sy = width / cam.intrinsics_size[0], height / cam.intrinsics_size[1]
    dist = tuple(cam.distortion) or (0.0, 0.0, 0.0, 0.0, 0.0)
    return Intrinsics(fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5,
                      width, height, dist)
