"""The run files of DESIGN.md written as a session goes: trajectory.csv and voice.jsonl a line
at a time, landmarks.npz spooled to disk and packed at the end.

Landmarks: a daemon runs all day (about 170 MB of landmarks an hour at 30 fps), so each array's
rows go to a raw file in the session directory as they come and, at the end, are streamed into
one compressed `.npz` (keys, dtypes and shapes of `LANDMARK_FIELDS`); memory holds one frame.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from collections import Counter
from pathlib import Path
from typing import IO, BinaryIO

import numpy as np

from lfd_daemon.contracts import to_json
from lfd_daemon.files import atomic_write, naming
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import DEPTH_SOURCES, HandObservation, HandState, VoiceEvent

TRAJECTORY_HEADER = "t,x,y,z,vx,vy,vz,valid,qw,qx,qy,qz,wx,wy,wz"
LANDMARK_SPOOL = ".landmarks.spool"  # landmarks streamed during a run; landmarks.npz at its end
TRAJECTORY_COLUMNS = len(TRAJECTORY_HEADER.split(","))
RUN_FILES = ("trajectory.csv", "voice.jsonl", "segments.json", "skills.json", "landmarks.npz",
             "summary.json")

# key → (dtype, per-row shape) of landmarks.npz
LANDMARK_FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "t": (np.dtype(np.float64), ()),
    "px": (np.dtype(np.float64), (21, 2)),
    "xyz": (np.dtype(np.float64), (21, 3)),
    "world": (np.dtype(np.float64), (21, 3)),
    "detected": (np.dtype(bool), ()),
    "score": (np.dtype(np.float64), ()),
    "handedness": (np.dtype(np.int8), ()),
    "depth_source": (np.dtype("U16"), ()),
    "hand_quat_raw": (np.dtype(np.float64), (4,)),  # the unfiltered hand frame → C (wxyz)
}
_COPY_CHUNK = 1 << 20


class TrajectoryWriter:
    """One row per colour frame, flushed as it goes so a live session loses nothing: the
    tracked point, then the filtered hand orientation (NaN while it has no track: it starts,
    coasts and ends on its own, apart from the point's `valid`)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        with naming(path):
            self._f = open(path, "w", buffering=1)  # noqa: SIM115 (lives with the writer)
            self._f.write(TRAJECTORY_HEADER + "\n")

    def write(self, s: HandState, rot: RotationOutput) -> None:
        turn = ",".join(map(repr, (*map(float, rot.quat_wxyz), *map(float, rot.angvel_radps))))
        if s.valid:
            row = (float(s.t), *map(float, s.pos), *map(float, s.vel))  # repr: full precision
            line = ",".join(map(repr, row)) + f",1,{turn}\n"
        else:
            line = f"{float(s.t)!r},nan,nan,nan,nan,nan,nan,0,{turn}\n"
        with naming(self.path):
            self._f.write(line)

    def close(self) -> None:
        with naming(self.path):
            self._f.close()


def voice_record(ev: VoiceEvent) -> dict:
    """A voice.jsonl line (and the `events/voice` payload): the event without `spoken`."""
    rec = to_json(ev)
    del rec["spoken"]
    return rec


class VoiceLog:
    """voice.jsonl, a line per keyword event as it reaches the session."""

    def __init__(self, path: Path) -> None:
        self.path = path
        with naming(path):
            self._f = open(path, "w", buffering=1)  # noqa: SIM115 (lives with the writer)

    def write(self, ev: VoiceEvent) -> None:
        with naming(self.path):
            self._f.write(json.dumps(voice_record(ev)) + "\n")

    def close(self) -> None:
        with naming(self.path):
            self._f.close()


class SpooledLandmarks:
    """`add` per frame (rows go to disk), `save` once."""

    def __init__(self, spool_dir: Path) -> None:
        self.dir = spool_dir
        spool_dir.mkdir()
        self.n = 0
        self._counts: Counter[str] = Counter()
        # unbuffered: a row is on disk (in the page cache) once added, so a kill -9 loses none
        self._files: dict[str, BinaryIO] = {
            k: open(spool_dir / k, "wb", buffering=0)  # noqa: SIM115
            for k in LANDMARK_FIELDS}

    def add(self, o: HandObservation, quat_raw_wxyz: np.ndarray) -> None:
        row = {"t": o.t, "px": o.px, "xyz": o.xyz, "world": o.world, "detected": o.detected,
               "score": o.score if o.detected else np.nan, "handedness": o.handedness,
               "depth_source": o.depth_source, "hand_quat_raw": quat_raw_wxyz}
        for key, (dtype, shape) in LANDMARK_FIELDS.items():
            a = np.asarray(row[key], dtype=dtype)
            if a.shape != shape:
                raise ValueError(f"landmarks {key}: shape {a.shape}, expected {shape}")
            with naming(self.dir / key):
                self._files[key].write(a.tobytes())
        self.n += 1
        self._counts[o.depth_source] += 1

    def source_counts(self) -> dict[str, int]:
        return {s: self._counts[s] for s in DEPTH_SOURCES}

    def save(self, path: Path) -> None:
        """Write the `.npz` atomically and remove the spool."""
        for key, f in self._files.items():
            with naming(self.dir / key):
                f.close()
        pack_spool(self.dir, self.n, path)
        shutil.rmtree(self.dir)


def _row_bytes(key: str) -> int:
    dtype, shape = LANDMARK_FIELDS[key]
    return dtype.itemsize * int(np.prod(shape, dtype=np.int64))


def spooled_rows(spool_dir: Path) -> int:
    """The frames every spool file holds in full (after a kill: the shortest one's)."""
    return min((spool_dir / k).stat().st_size // _row_bytes(k) for k in LANDMARK_FIELDS)


def pack_spool(spool_dir: Path, n: int, path: Path) -> None:
    """The first `n` rows of each spool file → one compressed `.npz` at `path`, atomically."""
    def write(out: IO[bytes]) -> None:
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for key, (dtype, shape) in LANDMARK_FIELDS.items():
                header = {"descr": np.lib.format.dtype_to_descr(dtype),
                          "fortran_order": False, "shape": (n, *shape)}
                left = n * _row_bytes(key)
                with zf.open(f"{key}.npy", "w", force_zip64=True) as entry, \
                        open(spool_dir / key, "rb") as src:
                    np.lib.format.write_array_header_1_0(entry, header)
                    while left:
                        chunk = src.read(min(left, _COPY_CHUNK))
                        entry.write(chunk)
                        left -= len(chunk)

    atomic_write(path, write)


def read_trajectory(path: Path) -> np.ndarray:
    """trajectory.csv → (N, 15) array in `TRAJECTORY_HEADER`'s columns; (0, 15) for no frame."""
    with open(path) as f:
        return parse_trajectory(f.read())


def parse_trajectory(text: str) -> np.ndarray:
    """`read_trajectory` of the file's text (header line first)."""
    lines = text.splitlines()[1:]
    if not lines:
        return np.empty((0, TRAJECTORY_COLUMNS))
    return np.loadtxt(lines, delimiter=",", ndmin=2)
