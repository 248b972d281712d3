"""Colour-only sources through OpenCV: video files (monocular) and webcams (stamped at grab)."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2

from lfd_daemon.config import CameraConfig
from lfd_daemon.errors import DeviceError, InputError
from lfd_daemon.messages import Frame, Intrinsics
from lfd_daemon.sources.base import FrameSource, with_size

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".webm")


class VideoFileSource(FrameSource):
    """A video file; timestamps index / fps (the container's rate unless `fps` is given)."""

    kind = "video"

    def __init__(self, path: Path, cam: CameraConfig, intrinsics: Intrinsics | None,
                 fps: float | None) -> None:
        self.path = path
        self.cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
        ok, first = self.cap.read() if self.cap.isOpened() else (False, None)
        if not ok or first is None or first.ndim != 3:
            self.cap.release()
            raise InputError(f"{path}: not a readable video")
        self._first = first
        rate = fps or self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = rate if rate and 1.0 <= rate <= 1000.0 else cam.fps
        n = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.n_frames = n if n > 0 else None
        h, w = first.shape[:2]
        self.intrinsics = with_size(intrinsics, w, h, cam)

    def frames(self) -> Iterator[Frame]:
        img, i = self._first, 0
        while img is not None:
            yield Frame(i, i / self.fps, img, "bgr", None, self.intrinsics)
            ok, img = self.cap.read()
            img = img if ok else None
            i += 1

    def close(self) -> None:
        self.cap.release()


class WebcamSource(FrameSource):
    """A live camera: buffer of one frame, each stamped with `time.monotonic()` at grab.

    `device` is an index, or anything OpenCV opens as a capture (tests feed a video file
    through this same path).
    """

    kind = "webcam"

    def __init__(self, device: int | str, cam: CameraConfig,
                 intrinsics: Intrinsics | None) -> None:
        # an index through V4L2 on Linux: with any backend OpenCV first probes for an Orbbec
        # camera and logs an error line of its own before ours when there is none
        api = cv2.CAP_V4L2 if isinstance(device, int) and sys.platform == "linux" else (
            cv2.CAP_ANY)
        self.cap = cv2.VideoCapture(device, api)
        if not self.cap.isOpened():
            raise DeviceError(f"webcam {device}: cannot open (is it connected and free?)")
        self.cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        if isinstance(device, int):
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, cam.width)
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cam.height)
        w = int(self.cap.get(cv2.CAP_PROP_FRAME_WIDTH)) or cam.width
        h = int(self.cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) or cam.height
        self.intrinsics = with_size(intrinsics, w, h, cam)

    def frames(self) -> Iterator[Frame]:
        i = 0
        while True:
            if not self.cap.grab():
                return
            t = time.monotonic()
            ok, img = self.cap.retrieve()
            if not ok:
                return
            yield Frame(i, t, img, "bgr", None, self.intrinsics)
            i += 1

    def close(self) -> None:
        self.cap.release()
