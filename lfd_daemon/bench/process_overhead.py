"""`process` wall time beside a bare MediaPipe loop over the same frames (issue 12: the goal
is a ratio ≤ 1.10, so decoding, tracking, Rerun and learning hide behind MediaPipe).

Bare loop: the recording's frames decoded into memory beforehand, then the detector opened,
every frame detected in order, the detector closed. `process`: `offline.process` on the
recording, everything included (opening the source, decoding, the model, tracking, Rerun,
learning, the run files), with the recording's transcript: spotting its audio is measured in
`bench --only voice`. The two alternate `RUNS` times so the machine's load falls on both.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from lfd_daemon.bench.common import DEMO
from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import Config, load_config

RUNS = 3


def _bare_s(cfg: Config, rgbs: list[np.ndarray]) -> float:
    from lfd_daemon.perception.pose import open_detector

    t0 = time.perf_counter()
    with open_detector(cfg.tracking) as det:
        for rgb in rgbs:
            det.detect(rgb)
    return time.perf_counter() - t0


def _process_s(cfg: Config, recording: Path, out: Path) -> float:
    from lfd_daemon.offline import process

    t0 = time.perf_counter()
    process(cfg, str(recording), out, voice=str(recording / "transcript.csv"))
    return time.perf_counter() - t0


def run_benchmarks(recording: Path = DEMO, runs: int = RUNS) -> list[Figure]:
    from lfd_daemon.sources import open_source

    cfg = load_config()
    with open_source(str(recording), cfg.camera) as src:
        rgbs = [f.rgb() for f in src]
    bare, proc = [], []
    with tempfile.TemporaryDirectory(prefix="lfd-bench-") as tmp:
        _bare_s(cfg, rgbs[:5])  # the model files into the page cache for both
        for k in range(runs):
            bare.append(_bare_s(cfg, rgbs))
            proc.append(_process_s(cfg, recording, Path(tmp) / f"run{k}"))
    n = len(rgbs)
    ref = Figure.of("bare_mediapipe_s", "s", bare)
    return [Figure.of("process_s", "s", proc, ref), ref,
            Figure.of("process_beyond_mediapipe_ms_per_frame", "ms",
                      [1e3 * (p - b) / n for p, b in zip(proc, bare, strict=True)])]
