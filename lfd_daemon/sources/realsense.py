"""RealSense through pyrealsense2: recordings (`.db3`, `.bag`) and live cameras.

Recordings are checked before librealsense sees them (it can crash in native code on a broken
file, or spin in it forever), then played through `context.load_device` with a blocking
callback per sensor, which holds playback back while the consumer is busy (DECISIONS.md: a
syncer dropped frames).
Colour frames are keyed on their frame number (repeats dropped, none lost); depth is paired
by nearest timestamp within half a frame period.
"""

from __future__ import annotations

import logging
import queue
import sqlite3
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from lfd_daemon.config import CameraConfig
from lfd_daemon.errors import DeviceError, InputError
from lfd_daemon.messages import Frame, Intrinsics
from lfd_daemon.queues import put_unless_stopped
from lfd_daemon.sources.align import align_depth_to_color, needs_alignment
from lfd_daemon.sources.base import FrameSource, clip_depth

RECORDING_SUFFIXES = (".db3", ".bag")
_BAG_MAGIC = b"#ROSBAG V2.0"
_STALL_S = 10.0  # no frame for this long while playback claims to run: give up
_OPEN_S = 10.0  # librealsense opens a 377 MB recording in 0.05 s
_OPEN_CODE = "import sys, pyrealsense2 as rs; rs.context().load_device(sys.argv[1])"

log = logging.getLogger(__name__)


def check_recording(path: Path) -> int | None:
    """Refuse a file librealsense should not be handed; return its colour frame count if known."""
    if path.suffix.lower() == ".bag":
        with open(path, "rb") as f:
            if f.read(len(_BAG_MAGIC)) != _BAG_MAGIC:
                raise InputError(f"{path}: not a ROS bag (bad header)")
        return None
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            if con.execute("PRAGMA quick_check").fetchone() != ("ok",):
                raise sqlite3.DatabaseError("integrity check failed")
            topics = dict(con.execute("SELECT id, name FROM topics").fetchall())
            color = [i for i, name in topics.items()
                     if "/Color_" in name and "/image/data" in name]
            if not color:
                raise InputError(f"{path}: recording has no colour stream")
            (n,) = con.execute("SELECT COUNT(*) FROM messages WHERE topic_id = ?",
                               (color[0],)).fetchone()
        finally:
            con.close()
    except sqlite3.DatabaseError as e:
        raise InputError(f"{path}: corrupt or truncated RealSense recording ({e})") from None
    if n == 0:
        raise InputError(f"{path}: recording holds no colour frames")
    return int(n)


def check_opens(path: Path) -> None:
    """Open the recording in a child process first: librealsense's `load_device` never
    returns on a topic name it does not expect (41 of 98 one-letter changes to the topics of
    a recording of ours), mostly spinning with the GIL held, so no thread of ours could time
    it out. The child costs about 0.2 s."""
    try:
        r = subprocess.run([sys.executable, "-c", _OPEN_CODE, str(path)], capture_output=True,
                           timeout=_OPEN_S, check=False)
    except subprocess.TimeoutExpired:
        raise InputError(f"{path}: librealsense did not open it in {_OPEN_S:.0f} s (a damaged "
                         f"recording: its topics are not what librealsense writes)") from None
    if r.returncode < 0:
        raise InputError(f"{path}: librealsense crashed opening it (signal {-r.returncode})")
    # a RuntimeError in the child comes again, with its message, from our own load_device


def _intrinsics(profile) -> Intrinsics:  # noqa: ANN001 - pyrealsense2 type
    i = profile.as_video_stream_profile().get_intrinsics()
    return Intrinsics(i.fx, i.fy, i.ppx, i.ppy, i.width, i.height,
                      tuple(float(c) for c in i.coeffs))


def _color_image(rs, frame) -> tuple[np.ndarray, str]:  # noqa: ANN001
    fmt = frame.get_profile().format()
    img = np.asanyarray(frame.get_data())
    if fmt == rs.format.bgr8:
        return img.copy(), "bgr"
    if fmt == rs.format.rgb8:
        return img.copy(), "rgb"
    if fmt == rs.format.yuyv:
        return cv2.cvtColor(img, cv2.COLOR_YUV2BGR_YUYV), "bgr"
    raise InputError(f"unsupported RealSense colour format {fmt}")


class _Pairer:
    """Colour frames in order, each with the depth frame nearest in time (or None)."""

    def __init__(self, half_period_ms: float, has_depth: bool) -> None:
        self.half = half_period_ms
        self.has_depth = has_depth
        self.colors: deque[tuple[int, float, np.ndarray, str]] = deque()
        self.depths: deque[tuple[float, object]] = deque(maxlen=8)
        self.last_number = -1

    def add_color(self, number: int, ts: float, img: np.ndarray, order: str) -> None:
        if number <= self.last_number:  # playback repeated a frameset
            return
        self.last_number = number
        self.colors.append((number, ts, img, order))

    def add_depth(self, ts: float, depth: object) -> None:
        if not self.depths or ts > self.depths[-1][0]:
            self.depths.append((ts, depth))

    def ready(self, flush: bool = False) -> Iterator[tuple[float, np.ndarray, str, object]]:
        while self.colors:
            _, ts, img, order = self.colors[0]
            later = bool(self.depths) and self.depths[-1][0] >= ts
            if not (flush or not self.has_depth or later or len(self.colors) > 3):
                return
            self.colors.popleft()
            best = min(self.depths, key=lambda d: abs(d[0] - ts), default=None)
            depth = best[1] if best is not None and abs(best[0] - ts) <= self.half else None
            yield ts, img, order, depth


class RealSenseRecording(FrameSource):
    """Play a `.db3` or `.bag` as fast as the consumer takes it (`open_source` paces it)."""

    kind = "realsense-recording"

    def __init__(self, path: Path, max_depth_m: float | None) -> None:
        import pyrealsense2 as rs

        self.rs, self.path, self.max_depth_m = rs, path, max_depth_m
        self.n_frames = check_recording(path)
        check_opens(path)
        self.ctx = rs.context()
        try:
            self.dev = self.ctx.load_device(str(path))
        except RuntimeError as e:
            raise InputError(f"{path}: librealsense cannot play it ({e})") from None
        self.playback = self.dev.as_playback()
        self.playback.set_real_time(False)
        self.color_sensor = self.depth_sensor = None
        self.color_profile = self.depth_profile = None
        for s in self.dev.query_sensors():
            for p in s.get_stream_profiles():
                if p.stream_type() == rs.stream.color and self.color_profile is None:
                    self.color_sensor, self.color_profile = s, p
                elif p.stream_type() == rs.stream.depth and self.depth_profile is None:
                    self.depth_sensor, self.depth_profile = s, p
        if self.color_profile is None:
            raise InputError(f"{path}: recording has no colour stream")
        self.intrinsics = _intrinsics(self.color_profile)
        self.has_depth = self.depth_profile is not None
        self.fps = float(self.color_profile.fps()) or 30.0
        self.depth_scale = 0.001
        self._align = None
        if self.has_depth:
            self.depth_scale = self.depth_sensor.as_depth_sensor().get_depth_scale()
            kd = _intrinsics(self.depth_profile)
            ext = self.depth_profile.get_extrinsics_to(self.color_profile)
            R = np.array(ext.rotation, np.float64).reshape(3, 3).T  # column-major in librealsense
            t = np.array(ext.translation, np.float64)
            if needs_alignment(kd, self.intrinsics, R, t):
                self._align = (kd, R, t)
        self._started: list = []
        self._queue: queue.Queue = queue.Queue(maxsize=8)
        self._stop = threading.Event()

    def _depth_m(self, raw: np.ndarray) -> np.ndarray:
        depth = raw.astype(np.float32) * np.float32(self.depth_scale)
        if self._align is not None:
            kd, R, t = self._align
            depth = align_depth_to_color(depth, kd, self.intrinsics, R, t)
        return clip_depth(depth, self.max_depth_m)

    def _on_frame(self, f) -> None:  # noqa: ANN001 - librealsense's callback thread
        """Copy out and hand over; blocking here is what keeps playback from dropping frames."""
        rs = self.rs
        kind = f.get_profile().stream_type()
        if kind == rs.stream.color:
            img, order = _color_image(rs, f)
            item = ("color", f.get_frame_number(), f.get_timestamp(), img, order)
        elif kind == rs.stream.depth:
            item = ("depth", f.get_frame_number(), f.get_timestamp(),
                    np.asanyarray(f.get_data()).copy(), "")
        else:
            return
        put_unless_stopped(self._queue, item, self._stop)

    def _start(self) -> None:
        wanted: list[tuple[object, list]] = []
        for sensor, profile in ((self.depth_sensor, self.depth_profile),
                                (self.color_sensor, self.color_profile)):
            if profile is None:
                continue
            for s, profiles in wanted:
                if s is sensor:
                    profiles.append(profile)
                    break
            else:
                wanted.append((sensor, [profile]))
        for sensor, profiles in wanted:
            sensor.open(profiles if len(profiles) > 1 else profiles[0])
        # Playback runs from the first start(): hold it until every stream listens.
        self.playback.pause()
        for sensor, _ in wanted:
            sensor.start(self._on_frame)
            self._started.append(sensor)
        self.playback.resume()

    def frames(self) -> Iterator[Frame]:
        self._start()
        pair = _Pairer(500.0 / self.fps, self.has_depth)
        t0: float | None = None
        i = idle = 0
        done = False
        while not done:
            try:
                kind, number, ts, data, order = self._queue.get(timeout=0.1)
                idle = 0
                if kind == "color":
                    pair.add_color(number, ts, data, order)
                else:
                    pair.add_depth(ts, data)
            except queue.Empty:
                idle += 1
                stopped = self.playback.current_status() == self.rs.playback_status.stopped
                if stopped and idle >= 5:
                    done = True
                elif idle * 0.1 > _STALL_S:
                    raise InputError(f"{self.path}: playback stalled "
                                     f"(no frame for {_STALL_S:.0f} s)") from None
            for ts_c, img, order_c, raw in pair.ready(flush=done):
                t0 = ts_c if t0 is None else t0
                depth = None if raw is None else self._depth_m(raw)
                yield Frame(i, (ts_c - t0) / 1000.0, img, order_c, depth, self.intrinsics)
                i += 1
            if self.n_frames is not None and i >= self.n_frames:
                done = True
        if self.n_frames is not None and i < self.n_frames:
            log.warning("%s: librealsense played %d of its %d colour frames (the others are "
                        "damaged?)", self.path, i, self.n_frames)

    def close(self) -> None:
        self._stop.set()
        for s in self._started:
            s.stop()
            s.close()
        self._started.clear()
        if getattr(self, "ctx", None) is not None:
            self.ctx.unload_device(str(self.path))
            self.ctx = None


class RealSenseLive(FrameSource):
    """A live RealSense: depth aligned to colour on the device's pipeline, times on monotonic.

    Frame timestamps in GLOBAL_TIME are host wall-clock milliseconds; they are mapped onto
    `time.monotonic()` with the offset measured at start (DESIGN.md, Frames and time).
    """

    kind = "realsense"

    def __init__(self, serial: str | None, cam: CameraConfig, max_depth_m: float | None) -> None:
        import pyrealsense2 as rs

        self.rs, self.max_depth_m = rs, max_depth_m
        name = f"realsense:{serial}" if serial else "realsense"
        if len(rs.context().query_devices()) == 0:
            raise DeviceError(f"{name}: no RealSense camera connected")
        cfg = rs.config()
        if serial:
            cfg.enable_device(serial)
        fps = int(round(cam.fps))
        cfg.enable_stream(rs.stream.depth, cam.width, cam.height, rs.format.z16, fps)
        cfg.enable_stream(rs.stream.color, cam.width, cam.height, rs.format.bgr8, fps)
        self.pipe = rs.pipeline()
        try:
            profile = self.pipe.start(cfg)
        except RuntimeError as e:
            raise DeviceError(f"{name}: cannot start ({e})") from None
        self.align = rs.align(rs.stream.color)
        self.depth_scale = profile.get_device().first_depth_sensor().get_depth_scale()
        self.intrinsics = _intrinsics(profile.get_stream(rs.stream.color))
        self.has_depth = True
        self.wall_to_mono = time.monotonic() - time.time()

    def frames(self) -> Iterator[Frame]:
        rs = self.rs
        i, last = 0, -1
        while True:
            fs = self.align.process(self.pipe.wait_for_frames(5000))
            color, depth = fs.get_color_frame(), fs.get_depth_frame()
            if not color or color.get_frame_number() == last:
                continue
            last = color.get_frame_number()
            if color.get_frame_timestamp_domain() == rs.timestamp_domain.global_time:
                t = color.get_timestamp() / 1000.0 + self.wall_to_mono
            else:
                t = time.monotonic()
            img, order = _color_image(rs, color)
            d = None
            if depth:
                d = np.asanyarray(depth.get_data()).astype(np.float32) * self.depth_scale
                d = clip_depth(d, self.max_depth_m)
            yield Frame(i, t, img, order, d, self.intrinsics)
            i += 1

    def close(self) -> None:
        self.pipe.stop()
