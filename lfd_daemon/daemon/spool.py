"""landmarks.npz for a session of any length, with flat memory.

`pipeline.runfiles.LandmarkLog` keeps every frame in lists, about 170 MB an hour at 30 fps: fine
for one recording, not for a daemon that runs all day. This spools each array's rows to a raw
file in the session directory as they come and, at the end, streams them into the same
`.npz` (compressed, same keys, dtypes and shapes), so memory holds one frame at a time.
"""

from __future__ import annotations

import shutil
import zipfile
from collections import Counter
from pathlib import Path
from typing import IO, BinaryIO

import numpy as np

from lfd_daemon.files import atomic_write
from lfd_daemon.messages import DEPTH_SOURCES, HandObservation

# key → (dtype, per-row shape), as LandmarkLog.save writes them
FIELDS: dict[str, tuple[np.dtype, tuple[int, ...]]] = {
    "t": (np.dtype(np.float64), ()),
    "px": (np.dtype(np.float64), (21, 2)),
    "xyz": (np.dtype(np.float64), (21, 3)),
    "world": (np.dtype(np.float64), (21, 3)),
    "detected": (np.dtype(bool), ()),
    "score": (np.dtype(np.float64), ()),
    "handedness": (np.dtype(np.int8), ()),
    "depth_source": (np.dtype("U16"), ()),
}
_COPY_CHUNK = 1 << 20


class SpooledLandmarks:
    """`add` per frame (rows go to disk), `save` once; the LandmarkLog interface."""

    def __init__(self, spool_dir: Path) -> None:
        self.dir = spool_dir
        spool_dir.mkdir()
        self.n = 0
        self._counts: Counter[str] = Counter()
        self._files: dict[str, BinaryIO] = {k: open(spool_dir / k, "wb")  # noqa: SIM115
                                            for k in FIELDS}

    def add(self, o: HandObservation) -> None:
        row = {"t": o.t, "px": o.px, "xyz": o.xyz, "world": o.world, "detected": o.detected,
               "score": o.score if o.detected else np.nan, "handedness": o.handedness,
               "depth_source": o.depth_source}
        for key, (dtype, shape) in FIELDS.items():
            a = np.asarray(row[key], dtype=dtype)
            if a.shape != shape:
                raise ValueError(f"landmarks {key}: shape {a.shape}, expected {shape}")
            self._files[key].write(a.tobytes())
        self.n += 1
        self._counts[o.depth_source] += 1

    def source_counts(self) -> dict[str, int]:
        return {s: self._counts[s] for s in DEPTH_SOURCES}

    def save(self, path: Path) -> None:
        """Write the `.npz` atomically and remove the spool."""
        for f in self._files.values():
            f.close()
        atomic_write(path, self._write_npz)
        shutil.rmtree(self.dir)

    def _write_npz(self, out: IO[bytes]) -> None:
        with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for key, (dtype, shape) in FIELDS.items():
                header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False,
                          "shape": (self.n, *shape)}
                with zf.open(f"{key}.npy", "w", force_zip64=True) as entry, \
                        open(self.dir / key, "rb") as src:
                    np.lib.format.write_array_header_1_0(entry, header)
                    shutil.copyfileobj(src, entry, _COPY_CHUNK)
