"""Export a task library's learned demonstrations: a LeRobot v2.1 dataset, or one .rrd each.

One episode per learned entry (held-back ones are left out), one row per camera frame of its
cycle. The layout follows lerobot v0.3.3 (`CODEBASE_VERSION = "v2.1"`,
src/lerobot/datasets/utils.py and lerobot_dataset.py): meta/info.json, meta/episodes.jsonl,
meta/tasks.jsonl, meta/episodes_stats.jsonl, data/chunk-000/episode_NNNNNN.parquet (shape (1,)
features as plain columns, (n,) ones as fixed-size lists, as `datasets.Sequence(length=n)`
stores them), videos/chunk-000/<key>/episode_NNNNNN.mp4; timestamps are frame_index / fps.
Rerun 0.23.1's LeRobot loader (crates/store/re_data_loader/src/lerobot.rs) reads the same
files and needs an integer fps, a robot_type string, an int64 frame_index and Float32 or
fixed-size-list columns for scalars. Video: H.264 in MP4 (see `write_video`; DECISIONS.md).

Columns: observation.state = the filtered hand point and velocity in W (the last valid value
held through frames without a track, whose observation.valid is 0); action = the teleoperation
target (`teleop.TeleopMapper`: the hand point in W) and the gripper width the keywords
command (`teleop.Gripper`), held likewise, as the arm would; segment_index and keyword_index
annotate each frame (-1: none; names in the feature's "categories").
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.files import naming, staged_dir
from lfd_daemon.library.library import Entry, TaskLibrary
from lfd_daemon.teleop import Gripper

CODEBASE_VERSION = "v2.1"
VIDEO_KEY = "observation.images.camera"
SEGMENTS = ("reach", "move", "position")
KEYWORDS = ("grasp", "release")
CHUNK = "chunk-000"
CHUNKS_SIZE = 1000


@dataclass(frozen=True, eq=False)
class Episode:
    """The table of one episode (pure): row i is camera frame i of the entry's cycle."""

    entry: Entry
    state: np.ndarray  # (n, 6) float32
    action: np.ndarray  # (n, 4) float32
    valid: np.ndarray  # (n,) float32, 1 = tracked
    segment: np.ndarray  # (n,) int64 index into SEGMENTS, -1 outside them
    keyword: np.ndarray  # (n,) int64 index into KEYWORDS on the keyword's frame, else -1

    @property
    def length(self) -> int:
        return len(self.valid)


def _hold(x: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Rows where `ok` is False take the last good row (the first good one before it)."""
    idx = np.where(ok, np.arange(len(ok)), -1)
    idx = np.maximum.accumulate(idx)
    first = int(np.argmax(ok))
    return x[np.where(idx < 0, first, idx)]


def episode(entry: Entry, gripper: Gripper) -> Episode:
    f = entry.cycle.frames
    ok = f.valid & np.isfinite(f.pos).all(axis=1) & np.isfinite(f.vel).all(axis=1)
    if not ok.any():
        raise InputError(f"demonstration {entry.id} has no tracked frame")
    pos, vel = _hold(f.pos, ok), _hold(f.vel, ok)
    spans = entry.cycle.spans
    segment = np.full(len(f.t), -1, dtype=np.int64)
    for i, label in enumerate(SEGMENTS):
        if label in spans:
            lo, hi = spans[label]
            segment[(f.t >= lo) & (f.t < hi)] = i
    # each keyword on the frame nearest its onset (the last frame for a release just after it);
    # the gripper width it commands holds from that frame on
    keyword = np.full(len(f.t), -1, dtype=np.int64)
    width = np.full(len(f.t), gripper.open_m)
    half = float(np.median(np.diff(f.t))) / 2 if len(f.t) > 1 else 0.0
    current = gripper.open_m
    for t, word in sorted((spans[w][0], w) for w in KEYWORDS if w in spans):
        k = min(int(np.searchsorted(f.t, t - half)), len(f.t) - 1)
        keyword[k] = KEYWORDS.index(word)
        current = gripper.after(word, current)
        width[k:] = current
    return Episode(entry, np.hstack([pos, vel]).astype(np.float32),
                   np.column_stack([pos, width]).astype(np.float32), ok.astype(np.float32),
                   segment, keyword)


def frame_rate(entries: list[Entry]) -> int:
    """The camera rate all episodes share, as the integer LeRobot and Rerun require."""
    rates = set()
    for e in entries:
        dt = np.diff(e.cycle.frames.t)
        if len(dt) == 0 or not np.all(dt > 0):
            raise InputError(f"demonstration {e.id}: frame times are not increasing")
        rates.add(round(1.0 / float(np.median(dt))))
    if len(rates) != 1:
        raise InputError(f"the demonstrations were recorded at different rates {sorted(rates)} "
                         "fps; one dataset has one")
    return rates.pop()


def _learned(lib: TaskLibrary) -> list[Entry]:
    entries = [e for e in lib.entries if e.learned]
    if not entries:
        raise InputError(f"task library {lib.name!r} has no learned demonstration to export")
    return entries


# ----- frames from the source recording -----------------------------------------------------


def source_frames(entry: Entry, camera_cfg: object) -> Iterator[np.ndarray]:
    """The cycle's colour frames (RGB) from the recording it was taught from."""
    from lfd_daemon.sources import open_source

    src = entry.cycle.source
    if src is None:
        raise InputError(f"demonstration {entry.id} has no source recording to take frames from")
    n = len(entry.cycle.frames.t)
    got = 0
    with open_source(src.spec, camera_cfg) as s:
        for frame in s:
            if frame.index < src.first_frame:
                continue
            if frame.index > src.last_frame:
                break
            got += 1
            yield frame.rgb()
    if got != n:
        raise InputError(f"demonstration {entry.id}: {src.spec} gave {got} frames of "
                         f"{src.first_frame}-{src.last_frame}, the library holds {n}")


def write_video(path: Path, frames: Iterator[np.ndarray], fps: int) -> tuple[int, int, int]:
    """H.264 (yuv420p, a keyframe every 2 frames as lerobot encodes) in MP4 at `fps`, by the
    ffmpeg that imageio-ffmpeg ships; frame i at i / fps. Returns (frames, height, width)."""
    import subprocess

    import imageio_ffmpeg

    proc, n, shape = None, 0, (0, 0)
    try:
        for rgb in frames:
            if proc is None:
                shape = rgb.shape[:2]
                if shape[0] % 2 or shape[1] % 2:
                    raise InputError(f"frames of {shape[1]}x{shape[0]}: H.264 in yuv420p "
                                     "needs an even width and height")
                proc = subprocess.Popen(
                    [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error",
                     "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{shape[1]}x{shape[0]}",
                     "-r", str(fps), "-i", "-", "-c:v", "libx264", "-preset", "veryfast",
                     "-crf", "23", "-g", "2", "-pix_fmt", "yuv420p", "-f", "mp4", str(path)],
                    stdin=subprocess.PIPE, stderr=subprocess.PIPE)
            proc.stdin.write(np.ascontiguousarray(rgb, dtype=np.uint8).tobytes())
            n += 1
    finally:
        if proc is not None:
            proc.stdin.close()
            err = proc.stderr.read().decode(errors="replace").strip()
            if (rc := proc.wait()) != 0:  # our frames are valid: its output failed
                last = err.splitlines()[-1] if err else f"exit status {rc}"
                code = errno.ENOSPC if os.strerror(errno.ENOSPC) in err else errno.EIO
                raise OSError(code, f"ffmpeg: {last}", str(path)) from None
    return n, *shape


def _frame_stats(frames: list[np.ndarray]) -> dict[str, Any]:
    """Per-channel stats of up to 100 evenly sampled frames, in [0, 1], shaped (3, 1, 1), as
    lerobot's compute_episode_stats does for video features."""
    pick = np.linspace(0, len(frames) - 1, min(100, len(frames))).round().astype(int)
    x = np.stack([frames[i] for i in pick]).astype(np.float64) / 255.0  # (k, h, w, 3)
    axes = (0, 1, 2)
    return {"min": x.min(axis=axes), "max": x.max(axis=axes), "mean": x.mean(axis=axes),
            "std": x.std(axis=axes), "count": np.array([len(pick)])}


def _stats(a: np.ndarray) -> dict[str, Any]:
    a = np.asarray(a, dtype=np.float64)
    a2 = a.reshape(len(a), -1)
    return {"min": a2.min(axis=0), "max": a2.max(axis=0), "mean": a2.mean(axis=0),
            "std": a2.std(axis=0), "count": np.array([len(a)])}


def _jsonable(stats: dict[str, Any], image: bool = False) -> dict[str, Any]:
    out = {}
    for k, v in stats.items():
        v = np.asarray(v, dtype=float if k != "count" else int)
        out[k] = v.reshape(3, 1, 1).tolist() if image and k != "count" else v.tolist()
    return out


# ----- LeRobot v2.1 --------------------------------------------------------------------------


def _features(h: int, w: int, fps: int) -> dict[str, Any]:
    scalar = {"shape": [1], "names": None}
    return {
        VIDEO_KEY: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channels"],
                    "info": {"video.height": h, "video.width": w, "video.codec": "h264",
                             "video.pix_fmt": "yuv420p", "video.is_depth_map": False,
                             "video.fps": fps, "video.channels": 3, "has_audio": False}},
        "observation.state": {"dtype": "float32", "shape": [6],
                              "names": ["x", "y", "z", "vx", "vy", "vz"]},
        "action": {"dtype": "float32", "shape": [4], "names": ["x", "y", "z", "gripper_width"]},
        "observation.valid": {"dtype": "float32", **scalar},
        "segment_index": {"dtype": "int64", **scalar, "categories": list(SEGMENTS)},
        "keyword_index": {"dtype": "int64", **scalar, "categories": list(KEYWORDS)},
        "timestamp": {"dtype": "float32", **scalar},
        "frame_index": {"dtype": "int64", **scalar},
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
    }


def _table(ep: Episode, episode_index: int, first_index: int, fps: int) -> Any:
    import pyarrow as pa

    n = ep.length
    frame = np.arange(n, dtype=np.int64)

    def fixed(a: np.ndarray) -> Any:
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), pa.float32()),
                                                 a.shape[1])

    return pa.table({
        "observation.state": fixed(ep.state),
        "action": fixed(ep.action),
        "observation.valid": pa.array(ep.valid, pa.float32()),
        "segment_index": pa.array(ep.segment, pa.int64()),
        "keyword_index": pa.array(ep.keyword, pa.int64()),
        "timestamp": pa.array((frame / fps).astype(np.float32), pa.float32()),
        "frame_index": pa.array(frame, pa.int64()),
        "episode_index": pa.array(np.full(n, episode_index, dtype=np.int64), pa.int64()),
        "index": pa.array(first_index + frame, pa.int64()),
        "task_index": pa.array(np.zeros(n, dtype=np.int64), pa.int64()),
    })


def export_lerobot(lib: TaskLibrary, out: Path, task_text: str, gripper: Gripper,
                   frames_of: Callable[[Entry], Iterator[np.ndarray]]) -> dict[str, Any]:
    """Write the dataset into `out` (a new directory, renamed into place when complete)."""
    import pyarrow.parquet as pq

    entries = _learned(lib)
    fps = frame_rate(entries)
    episodes = [episode(e, gripper) for e in entries]
    with _new_dir(out) as tmp:
        (tmp / "data" / CHUNK).mkdir(parents=True)
        (tmp / "videos" / CHUNK / VIDEO_KEY).mkdir(parents=True)
        (tmp / "meta").mkdir()
        ep_lines, stat_lines, total, size = [], [], 0, (0, 0)
        for i, ep in enumerate(episodes):
            name = f"episode_{i:06d}"
            frames = list(frames_of(ep.entry))
            n, h, w = write_video(tmp / "videos" / CHUNK / VIDEO_KEY / f"{name}.mp4",
                                  iter(frames), fps)
            if n != ep.length:
                raise InputError(f"demonstration {ep.entry.id}: {n} frames for {ep.length} rows")
            if i and (h, w) != size:
                raise InputError(f"demonstration {ep.entry.id}: frames of {w}x{h}, the others "
                                 f"{size[1]}x{size[0]}; one dataset has one size")
            size = (h, w)
            table = _table(ep, i, total, fps)
            parquet = tmp / "data" / CHUNK / f"{name}.parquet"
            with naming(parquet):  # pyarrow's OSError names no file
                pq.write_table(table, parquet)
            ep_lines.append({"episode_index": i, "tasks": [task_text], "length": n,
                             "lfd_demo": ep.entry.id, "session": ep.entry.cycle.session})
            stats = {k: _jsonable(_stats(table.column(k).to_numpy(zero_copy_only=False)
                                         if k not in ("observation.state", "action") else
                                         np.stack(table.column(k).to_numpy(
                                             zero_copy_only=False))))
                     for k in table.column_names}
            stats[VIDEO_KEY] = _jsonable(_frame_stats(frames), image=True)
            stat_lines.append({"episode_index": i, "stats": stats})
            total += n
        info = {
            "codebase_version": CODEBASE_VERSION, "robot_type": "panda", "total_episodes":
            len(episodes), "total_frames": total, "total_tasks": 1, "total_videos":
            len(episodes), "total_chunks": 1, "chunks_size": CHUNKS_SIZE, "fps": fps,
            "splits": {"train": f"0:{len(episodes)}"},
            "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
            "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/"
                          "episode_{episode_index:06d}.mp4",
            "features": _features(*size, fps),
        }
        meta = {"info.json": json.dumps(info, indent=4) + "\n",
                "tasks.jsonl": json.dumps({"task_index": 0, "task": task_text}) + "\n",
                "episodes.jsonl": "".join(json.dumps(x) + "\n" for x in ep_lines),
                "episodes_stats.jsonl": "".join(json.dumps(x) + "\n" for x in stat_lines)}
        for fname, text in meta.items():
            with naming(tmp / "meta" / fname):  # a buffered write's error names no file
                (tmp / "meta" / fname).write_text(text)
    return {"episodes": len(episodes), "frames": total, "fps": fps}


# ----- one .rrd per episode ------------------------------------------------------------------


def export_rerun(lib: TaskLibrary, out: Path, gripper: Gripper,
                 frames_of: Callable[[Entry], Iterator[np.ndarray]]) -> dict[str, Any]:
    import rerun as rr

    from lfd_daemon.logging_rerun.logger import finish_recording

    entries = _learned(lib)
    fps = frame_rate(entries)
    total = 0
    with _new_dir(out) as tmp:
        for i, e in enumerate(entries):
            ep = episode(e, gripper)
            video = tmp / f"episode_{i:06d}.mp4"
            n, _, _ = write_video(video, frames_of(e), fps)
            if n != ep.length:
                raise InputError(f"demonstration {e.id}: {n} frames for {ep.length} rows")
            rec = rr.RecordingStream(f"lfd-daemon/{lib.name}", recording_id=f"episode_{i}")
            rec.save(str(tmp / f"episode_{i:06d}.rrd"))
            asset = rr.AssetVideo(path=str(video))
            rec.log("camera", asset, static=True)
            frame = np.arange(n)
            idx = [rr.TimeColumn("frame_index", sequence=frame),
                   rr.TimeColumn("time", duration=frame / fps)]
            rec.send_columns("camera", indexes=idx, columns=rr.VideoFrameReference.columns_nanos(
                asset.read_frame_timestamps_nanos()[:n]))
            for key, arr, names in (("state", ep.state, "x y z vx vy vz"),
                                    ("action", ep.action, "x y z gripper_width")):
                for j, nm in enumerate(names.split()):
                    rec.send_columns(f"{key}/{nm}", indexes=idx,
                                     columns=rr.Scalars.columns(scalars=arr[:, j]))
            labels = np.array(["", *SEGMENTS])[ep.segment + 1]
            rec.send_columns("segment", indexes=idx,
                             columns=rr.TextLog.columns(text=labels))
            rec.log("task", rr.TextDocument(f"demonstration {e.id} of {lib.name}"), static=True)
            finish_recording(rec, tmp / f"episode_{i:06d}.rrd")
            video.unlink()
            total += n
    return {"episodes": len(entries), "frames": total, "fps": fps}


def _new_dir(out: Path) -> contextlib.AbstractContextManager[Path]:
    """`out`, written whole through a staging directory; it must not exist (an export never
    mixes with or overwrites older files)."""
    if out.exists():
        raise InputError(f"{out} exists; export into a new directory")
    return staged_dir(out, ())
