"""The run files of DESIGN.md: trajectory.csv (streamed), landmarks.npz, summary.json, ..."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from lfd_daemon.files import atomic_write
from lfd_daemon.messages import DEPTH_SOURCES, HandObservation, HandState

TRAJECTORY_HEADER = "t,x,y,z,vx,vy,vz,valid"


class TrajectoryWriter:
    """One row per colour frame, flushed as it goes so a live session loses nothing."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "w", buffering=1)  # noqa: SIM115 (lives with the writer)
        self._f.write(TRAJECTORY_HEADER + "\n")

    def write(self, s: HandState) -> None:
        if s.valid:
            row = (float(s.t), *map(float, s.pos), *map(float, s.vel))  # repr: full precision
            self._f.write(",".join(map(repr, row)) + ",1\n")
        else:
            self._f.write(f"{float(s.t)!r},nan,nan,nan,nan,nan,nan,0\n")

    def close(self) -> None:
        self._f.close()


class LandmarkLog:
    """Accumulates per-frame landmarks; written once as landmarks.npz."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.px: list[np.ndarray] = []
        self.xyz: list[np.ndarray] = []
        self.world: list[np.ndarray] = []
        self.detected: list[bool] = []
        self.score: list[float] = []
        self.handedness: list[int] = []
        self.depth_source: list[str] = []

    def add(self, o: HandObservation) -> None:
        self.t.append(o.t)
        self.px.append(o.px)
        self.xyz.append(o.xyz)
        self.world.append(o.world)
        self.detected.append(o.detected)
        self.score.append(o.score if o.detected else np.nan)
        self.handedness.append(o.handedness)
        self.depth_source.append(o.depth_source)

    def source_counts(self) -> dict[str, int]:
        return {s: self.depth_source.count(s) for s in DEPTH_SOURCES}

    def save(self, path: Path) -> None:
        n = len(self.t)
        arrays = dict(
            t=np.asarray(self.t, dtype=np.float64),
            px=np.asarray(self.px, dtype=np.float64).reshape(n, 21, 2),
            xyz=np.asarray(self.xyz, dtype=np.float64).reshape(n, 21, 3),
            world=np.asarray(self.world, dtype=np.float64).reshape(n, 21, 3),
            detected=np.asarray(self.detected, dtype=bool),
            score=np.asarray(self.score, dtype=np.float64),
            handedness=np.asarray(self.handedness, dtype=np.int8),
            depth_source=np.asarray(self.depth_source, dtype="U16"),
        )
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomic_write(path, lambda f: f.write(buf.getvalue()))


def read_trajectory(path: Path) -> np.ndarray:
    """trajectory.csv → (N, 8) array (t, x, y, z, vx, vy, vz, valid)."""
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
