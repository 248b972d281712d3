"""The recording bundle of DESIGN.md: a directory with `meta.json`, `color.mp4`, lossless 16-bit
`depth.mkv`, `timestamps.csv` and optional `depth_crc32.csv`, `audio.wav`, `transcript.csv`,
`truth.json`.

The schema is documented in docs/bundle.md. Readers stream frame by frame; the writer writes
`meta.json` last and atomically, so a bundle cut off mid-write is recognisably incomplete.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import os
import shutil
import zlib
from collections.abc import Iterator
from datetime import UTC, datetime
from itertools import repeat
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json, naming
from lfd_daemon.messages import Frame, Intrinsics
from lfd_daemon.sources.base import FrameSource, clip_depth
from lfd_daemon.sources.imagesize import MAX_SIDE_PX

FORMAT = "lfd-bundle"
VERSION = 1
COLOR, DEPTH, TIMESTAMPS = "color.mp4", "depth.mkv", "timestamps.csv"
# FFV1 as OpenCV writes it (version 1) has no checksums: a damaged file decodes to other
# depths without an error, so the writer keeps each frame's CRC-32 beside it
DEPTH_CRC = "depth_crc32.csv"
AUDIO, TRANSCRIPT, TRUTH, META = "audio.wav", "transcript.csv", "truth.json", "meta.json"
FILES = (COLOR, DEPTH, DEPTH_CRC, TIMESTAMPS, AUDIO, TRANSCRIPT, TRUTH, META)  # every name
MAX_FRAMES = 10_000_000  # ~93 hours at 30 fps
MAX_FOCAL_PX = 100_000.0
MAX_SPAN_S = 1e7  # ~116 days of recording; Rerun's time is int64 ns (~292 years)
_DEPTH_PARAMS = [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0]


class BundleWriter:
    """Write frames `(t, bgr, depth_m | None)` into a bundle directory."""

    def __init__(self, out: Path, fps: float, intrinsics: Intrinsics, *,
                 depth_scale: float = 0.001, generator: str = "lfd-daemon",
                 extra_meta: dict[str, Any] | None = None) -> None:
        out.mkdir(parents=True, exist_ok=True)
        self.out, self.fps, self.k = out, float(fps), intrinsics
        self.depth_scale = depth_scale
        self.generator, self.extra = generator, dict(extra_meta or {})
        size = (intrinsics.width, intrinsics.height)
        self.color = cv2.VideoWriter(str(out / COLOR), cv2.CAP_FFMPEG,
                                     cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
        self.depth: cv2.VideoWriter | None = None
        self.crcs: Any = None  # depth_crc32.csv, opened with the first depth frame
        self.stamps = open(out / TIMESTAMPS, "w", newline="")  # noqa: SIM115 - closed in close()
        self.stamps.write("index,t\n")
        self.n = 0
        self.has_depth: bool | None = None
        if not self.color.isOpened():
            raise InputError(f"{out / COLOR}: OpenCV cannot write mp4v video")

    def write(self, t: float, bgr: np.ndarray, depth_m: np.ndarray | None = None) -> None:
        if self.has_depth is None:
            self.has_depth = depth_m is not None
            if self.has_depth:
                self.depth = cv2.VideoWriter(str(self.out / DEPTH), cv2.CAP_FFMPEG,
                                             cv2.VideoWriter_fourcc(*"FFV1"), self.fps,
                                             (self.k.width, self.k.height), _DEPTH_PARAMS)
                self.crcs = open(self.out / DEPTH_CRC, "w", newline="")  # noqa: SIM115
                self.crcs.write("index,crc32\n")
        if (depth_m is not None) != self.has_depth:
            raise ValueError("every frame of a bundle has depth, or none does")
        self.color.write(np.ascontiguousarray(bgr))
        if self.depth is not None and depth_m is not None:
            raw = np.clip(np.rint(np.nan_to_num(depth_m) / self.depth_scale), 0, 65535
                          ).astype(np.uint16)
            self.depth.write(raw)
            with naming(self.out / DEPTH_CRC):
                self.crcs.write(f"{self.n},{zlib.crc32(raw):08x}\n")
        with naming(self.out / TIMESTAMPS):
            self.stamps.write(f"{self.n},{t!r}\n")
        self.n += 1

    def close(self, audio_offset_s: float = 0.0) -> None:
        self.color.release()
        if self.depth is not None:
            self.depth.release()
        with naming(self.out / TIMESTAMPS):
            self.stamps.close()
        if self.crcs is not None:
            with naming(self.out / DEPTH_CRC):
                self.crcs.close()
        for name in (COLOR, DEPTH) if self.depth is not None else (COLOR,):
            _check_video(self.out / name, self.n)
        k = self.k
        meta = {
            "format": FORMAT, "version": VERSION, "fps": self.fps,
            "width": k.width, "height": k.height, "frames": self.n,
            "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "dist": list(k.dist)},
            "depth": bool(self.has_depth), "depth_scale": self.depth_scale,
            "audio_offset_s": audio_offset_s, "generator": self.generator,
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
            **self.extra,
        }
        atomic_write_json(self.out / META, meta)

    def __enter__(self) -> BundleWriter:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is None:
            self.close()


def _check_video(path: Path, n: int) -> None:
    """OpenCV's writer drops what it cannot write (a full disk) without a word: the file must
    open and hold every frame, else OSError."""
    cap = cv2.VideoCapture(str(path))
    kept = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if cap.isOpened() else 0
    cap.release()
    if kept != n:
        full = shutil.disk_usage(path.parent).free < 1 << 20
        raise OSError(errno.ENOSPC if full else errno.EIO,
                      f"{os.strerror(errno.ENOSPC) if full else 'the video writer'} "
                      f"(kept {kept} of {n} frames)", str(path))


def read_meta(root: Path) -> dict[str, Any]:
    """`meta.json`, checked: every problem is one line naming the file and the field."""
    path = root / META
    try:
        meta = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{root}: not a recording bundle (no {META})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{path}: 'format' must be {FORMAT!r}")
    if isinstance(meta.get("version"), bool) or meta.get("version") != VERSION:
        raise InputError(f"{path}: unsupported version {meta.get('version')!r} "
                         f"(this build reads {VERSION})")

    def number(d: dict, key: str, lo: float, hi: float, where: str = "",
               open_lo: bool = True) -> float:
        v = d.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{path}: '{where}{key}' must be a number, got {v!r}")
        if not ((lo < v if open_lo else lo <= v) and v <= hi):
            low = "(" if open_lo else "["
            raise InputError(f"{path}: '{where}{key}' = {v!r} must be in {low}{lo:g}, {hi:g}]")
        return float(v)

    # no camera records below 1 fps; fps = 1e-320 was taken and made `record` write a .db3
    # stream of 0 fps
    number(meta, "fps", 1, 1000, open_lo=False)
    width = number(meta, "width", 0, MAX_SIDE_PX)
    height = number(meta, "height", 0, MAX_SIDE_PX)
    number(meta, "depth_scale", 0, 1)
    if "frames" in meta:
        number(meta, "frames", 0, MAX_FRAMES, open_lo=False)
        if not isinstance(meta["frames"], int):  # 0.5 frames was taken, and then ignored
            raise InputError(f"{path}: 'frames' must be a whole number, got {meta['frames']!r}")
    # "depth": null (or 0, "no") read a bundle that has a depth video as one without depth
    if "depth" in meta and not isinstance(meta["depth"], bool):
        raise InputError(f"{path}: 'depth' must be true or false, got {meta['depth']!r}")
    intr = meta.get("intrinsics")
    if not isinstance(intr, dict):
        raise InputError(f"{path}: 'intrinsics' must be an object with fx, fy, cx, cy")
    # a focal length ≤ 0 mirrors or collapses every back-projection (147 mm median tip error
    # at fx = -300, silently); the principal point within an image's size of the image
    for key in ("fx", "fy"):
        number(intr, key, 0, MAX_FOCAL_PX, "intrinsics.")
    number(intr, "cx", -width, 2 * width, "intrinsics.", open_lo=False)
    number(intr, "cy", -height, 2 * height, "intrinsics.", open_lo=False)
    dist = intr.get("dist", [0.0] * 5)
    if (not isinstance(dist, list) or len(dist) not in (4, 5, 8, 12, 14)
            or not all(isinstance(d, int | float) and not isinstance(d, bool)
                       and math.isfinite(d) for d in dist)):
        raise InputError(f"{path}: 'intrinsics.dist' must be a list of 4, 5, 8, 12 or 14 "
                         f"finite numbers (OpenCV's order), got {dist!r}")
    if "audio_offset_s" in meta:
        number(meta, "audio_offset_s", -3600, 3600, open_lo=False)
    return meta


SIDECAR_FORMAT = "lfd-db3-sidecar"


def sidecar_meta(audio_offset_s: float, generator: str) -> dict[str, Any]:
    """`X.meta.json` beside `X.db3`: the audio clock a `.db3` cannot hold itself."""
    return {"format": SIDECAR_FORMAT, "version": VERSION, "audio_offset_s": audio_offset_s,
            "generator": generator}


def read_sidecar_meta(path: Path) -> dict[str, Any]:
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != SIDECAR_FORMAT:
        raise InputError(f"{path}: 'format' must be {SIDECAR_FORMAT!r}")
    v = meta.get("audio_offset_s", 0.0)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{path}: 'audio_offset_s' must be a number, got {v!r}")
    return {**meta, "audio_offset_s": float(v)}


def _count_rows(path: Path) -> int:
    """Data rows of a CSV file with a header (lines, less the header and blank ones)."""
    try:
        with open(path, "rb") as f:
            return max(0, sum(1 for line in f if line.strip()) - 1)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None


class BundleSource(FrameSource):
    """Stream a bundle: colour and depth videos in step, timestamps from `timestamps.csv`."""

    kind = "bundle"

    def __init__(self, root: Path, max_depth_m: float | None) -> None:
        self.root = root
        meta = self.meta = read_meta(root)
        i = meta["intrinsics"]
        dist = tuple(float(d) for d in i.get("dist", (0.0,) * 5))
        self.intrinsics = Intrinsics(float(i["fx"]), float(i["fy"]), float(i["cx"]),
                                     float(i["cy"]), int(meta["width"]), int(meta["height"]),
                                     dist)
        self.fps = float(meta["fps"])
        self.depth_scale = float(meta["depth_scale"])
        self.max_depth_m = max_depth_m
        self.has_depth = bool(meta.get("depth", (root / DEPTH).exists()))
        self.n_frames = int(meta["frames"]) if isinstance(meta.get("frames"), int) else None
        self.audio_offset_s = float(meta.get("audio_offset_s", 0.0))
        self.audio_path = root / AUDIO if (root / AUDIO).exists() else None
        self.transcript_path = root / TRANSCRIPT if (root / TRANSCRIPT).exists() else None
        self.truth_path = root / TRUTH if (root / TRUTH).exists() else None
        for name in (COLOR, TIMESTAMPS) + ((DEPTH,) if self.has_depth else ()):
            if not (root / name).is_file():
                raise InputError(f"{root}: bundle is missing {name}")
        # one decoder thread each: FFmpeg's frame threads cost more CPU than they save at
        # these sizes (FFV1 depth: 5.1 ms a frame on one thread, 6.0 ms of CPU on two), and
        # the cores are MediaPipe's
        self.color = cv2.VideoCapture(str(root / COLOR), cv2.CAP_FFMPEG,
                                      [cv2.CAP_PROP_N_THREADS, 1])
        if not self.color.isOpened():
            raise InputError(f"{root / COLOR}: not a readable video")
        self.depth = None
        if self.has_depth:
            self.depth = cv2.VideoCapture(str(root / DEPTH), cv2.CAP_FFMPEG,
                                          [cv2.CAP_PROP_CONVERT_RGB, 0,
                                           cv2.CAP_PROP_N_THREADS, 1])
            if not self.depth.isOpened():
                raise InputError(f"{root / DEPTH}: not a readable 16-bit video")
        # bundles written before the checksums have none: their depth is read unchecked
        self.crc_path = root / DEPTH_CRC if self.has_depth and (root / DEPTH_CRC).is_file() \
            else None
        # fewer stamps than frames would end the stream early, silently (30 rows, 97 frames)
        rows = _count_rows(root / TIMESTAMPS)
        in_video = int(self.color.get(cv2.CAP_PROP_FRAME_COUNT))
        expected = self.expected = max(self.n_frames or 0, in_video)
        if rows < expected:
            self.close()
            raise InputError(f"{root / TIMESTAMPS}: {rows} rows for {expected} frames")
        if self.crc_path is not None and (crcs := _count_rows(self.crc_path)) < expected:
            self.close()
            raise InputError(f"{self.crc_path}: {crcs} rows for {expected} frames")

    def _crcs(self, path: Path) -> Iterator[int]:
        """Each depth frame's CRC-32 from `depth_crc32.csv`."""
        with open(path, newline="") as f:
            rows = csv.reader(f)
            if next(rows, None) != ["index", "crc32"]:
                raise InputError(f"{path}: header must be 'index,crc32'")
            for n, row in enumerate(rows, start=2):
                try:
                    if len(row) != 2 or int(row[0]) != n - 2 or len(row[1]) != 8:
                        raise ValueError
                    yield int(row[1], 16)
                except ValueError:
                    raise InputError(f"{path}:{n}: not an 'index,crc32' row for frame {n - 2} "
                                     "(8 hex digits)") from None

    def _stamps(self) -> Iterator[float]:
        path = self.root / TIMESTAMPS
        with open(path, newline="") as f:
            rows = csv.reader(f)
            if next(rows, None) != ["index", "t"]:
                raise InputError(f"{path}: header must be 'index,t'")
            first = last = -math.inf
            for n, row in enumerate(rows, start=2):
                try:
                    t = float(row[1])
                except (IndexError, ValueError):
                    raise InputError(f"{path}:{n}: not an 'index,t' row") from None
                if not (math.isfinite(t) and t > last):
                    raise InputError(f"{path}:{n}: t = {row[1]} is not a finite time after "
                                     "the previous row's")
                if first == -math.inf:
                    first = t
                if t - first > MAX_SPAN_S:
                    raise InputError(f"{path}:{n}: t = {row[1]} is more than {MAX_SPAN_S:g} s "
                                     "after the first row's")
                last = t
                yield t

    def frames(self) -> Iterator[Frame]:
        shape = (self.intrinsics.height, self.intrinsics.width)
        t0 = None
        i = -1
        crcs = repeat(None) if self.crc_path is None else self._crcs(self.crc_path)
        for i, (t, crc) in enumerate(zip(self._stamps(), crcs, strict=False)):
            ok, img = self.color.read()
            if not ok:
                if i < self.expected:  # a frame the decoder lost would pair every later one
                    # with another frame's time and depth
                    raise InputError(f"{self.root / COLOR}: only {i} of its {self.expected} "
                                     "frames decode (the file is damaged)")
                return
            if img.shape[:2] != shape:
                raise InputError(f"{self.root / COLOR}: frame size {img.shape[1]}x"
                                 f"{img.shape[0]} differs from meta.json")
            depth = None
            if self.depth is not None:
                ok, raw = self.depth.read()
                if not (ok and raw.dtype == np.uint16 and raw.shape == shape):
                    raise InputError(f"{self.root / DEPTH}: frame {i} is missing or not "
                                     f"16-bit {shape[1]}x{shape[0]} (truncated?)")
                if crc is not None and zlib.crc32(raw) != crc:
                    raise InputError(f"{self.root / DEPTH}: frame {i} does not match its "
                                     f"checksum in {DEPTH_CRC} (the file is damaged)")
                depth = clip_depth(raw.astype(np.float32) * self.depth_scale, self.max_depth_m)
            t0 = t if t0 is None else t0
            yield Frame(i, t - t0, img, "bgr", depth, self.intrinsics)
        if self.color.grab():  # a frame count the container did not state
            raise InputError(f"{self.root / TIMESTAMPS}: {i + 1} rows, but {COLOR} has more "
                             "frames")

    def close(self) -> None:
        self.color.release()
        if self.depth is not None:
            self.depth.release()
