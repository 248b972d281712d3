"""The live path's latency in a real-time replay, with the sim in its own process (issue 12
goals: capture → target published p50 ≤ 40 ms, p99 ≤ 60 ms; capture → arm response p50 ≤
50 ms).

`run --mode both` on the demo recording paced at its own rate (real MediaPipe, keyword
spotting of its audio, Rerun file, learning), in this process; `lfd-daemon sim` paced to the
wall clock in a child process, over Zenoh on loopback. Figures come from the stamps the
messages carry (`daemon/live.py`): a target's `t_sent` minus its frame's receipt, and the
receipt of the state echoing the target's sequence number minus each. `capture_to_target`'s
reference is MediaPipe's own time on the same frames. `RUNS` sessions, samples pooled.
"""

from __future__ import annotations

import asyncio
import dataclasses
import tempfile
from pathlib import Path

from lfd_daemon.bench.common import DEMO, loopback_config
from lfd_daemon.bench.figures import Figure, with_p99
from lfd_daemon.config import load_config

RUNS = 3
STAGES = ("capture_to_target", "target_to_arm", "capture_to_arm", "frame_age")


def _session(endpoint: str, tmp: Path) -> tuple[dict[str, list[float]], int, int]:
    """One session's latency samples (ms) per stage, its frames and its drops."""
    from lfd_daemon.daemon.live import LiveRun, RunOptions
    from lfd_daemon.transport.keys import Keys

    cfg = load_config(loopback_config(tmp, endpoint))
    cfg = dataclasses.replace(  # sessions in `tmp` even when $LFD_RUNS_DIR names another
        cfg, paths=dataclasses.replace(cfg.paths, runs_dir=str(tmp / "runs")))
    lr = LiveRun(cfg, RunOptions(str(DEMO), mode="both"), Keys(cfg.zenoh.prefix,
                                                                 cfg.zenoh.robot))
    summary = asyncio.run(lr.main(None))
    if summary is None:
        raise RuntimeError("the benchmark session was stopped by a signal before it began")
    lat = lr.session.latency
    return ({k: lat.samples_ms(k) for k in (*STAGES, "hands")}, summary.frames,
            summary.drops)


def run_benchmarks(runs: int = RUNS) -> list[Figure]:
    from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint

    pooled: dict[str, list[float]] = {k: [] for k in (*STAGES, "hands")}
    frames = drops = 0
    endpoint = free_tcp_endpoint()
    with SimProcess(listen=endpoint), tempfile.TemporaryDirectory(prefix="lfd-bench-") as tmp:
        for k in range(runs):
            samples, n, d = _session(endpoint, Path(tmp) / f"s{k}")
            for stage, v in samples.items():
                pooled[stage] += v
            frames, drops = frames + n, drops + d
    hands = Figure.of("mediapipe_ms", "ms", pooled["hands"])
    out = []
    for stage in STAGES:
        out += with_p99(stage, pooled[stage], hands if stage == "capture_to_target" else None)
    return [*out, hands, Figure.of("live_drops_pct", "%", [100 * drops / (frames + drops)])]
