"""30 minutes of `run --mode both` in real time with the sim in its own process (issue 12, a
`soak` test, out of the default run): RSS growth ≤ 20 MB, no trend in the frame age, drops
≤ 1 %. The demo recording is looped at its 15 fps through real MediaPipe, the arm follows over
Zenoh. `LFD_SOAK_S` shortens it (a correctness run; the goal is about the full length)."""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT, load_config
from lfd_daemon.daemon import live
from lfd_daemon.messages import Frame
from lfd_daemon.robot.process import SimProcess, free_tcp_endpoint
from lfd_daemon.session import latency
from lfd_daemon.sources.base import FrameSource

SOAK_S = float(os.environ.get("LFD_SOAK_S", 1800))
WARMUP_S = min(60.0, SOAK_S / 5)  # memory and caches settle first
WINDOWS = 10  # the frame age's median per window, for its trend
SESSION_PREFIX = "lfd-daemon run: session "


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:")) / 1024


def _drift_ms(t: np.ndarray, age_ms: np.ndarray) -> tuple[float, list[float]]:
    """The least-squares trend of the per-window medians across the run, and the medians."""
    edges = np.linspace(t[0], t[-1], WINDOWS + 1)
    idx = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, WINDOWS - 1)
    med = [float(np.median(age_ms[idx == k])) for k in range(WINDOWS) if np.any(idx == k)]
    centres = (edges[:-1] + edges[1:]) / 2
    slope = np.polyfit(centres[:len(med)], med, 1)[0]
    return float(slope * (t[-1] - t[0])), med


@pytest.mark.soak
@pytest.mark.timeout(SOAK_S + 600)
def test_half_an_hour_with_the_sim_keeps_memory_age_and_drops_flat(tmp_path, monkeypatch,
                                                                    capsys, figures):
    from lfd_daemon.sources import open_source

    with open_source(str(REPO_ROOT / "recordings" / "synth_demo"),
                     load_config(None).camera) as src:
        recorded = list(src)
    period = recorded[1].t - recorded[0].t
    ages: list[tuple[float, float]] = []  # (monotonic, frame age ms), from the loop thread
    rss: list[tuple[float, float]] = []
    add = latency.Latencies.add

    def recording_add(self, stage: str, dt_s: float) -> None:
        add(self, stage, dt_s)
        if stage == "frame_age":
            ages.append((time.monotonic(), dt_s * 1e3))

    class Looped(FrameSource):
        kind = "images"
        intrinsics = recorded[0].intrinsics

        def frames(self) -> Iterator[Frame]:
            t0 = time.monotonic()
            for i in range(int(SOAK_S / period)):
                f = recorded[i % len(recorded)]
                t = i * period
                time.sleep(max(t0 + t - time.monotonic(), 0.0))
                yield Frame(i, t, f.color, f.color_order, f.depth, f.intrinsics)

    stop = threading.Event()

    def sample_rss() -> None:
        while not stop.wait(5.0):
            rss.append((time.monotonic(), _rss_mb()))

    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    monkeypatch.setattr(live, "open_source", lambda *a, **k: Looped())
    monkeypatch.setattr(latency.Latencies, "add", recording_add)
    sampler = threading.Thread(target=sample_rss, daemon=True)
    with SimProcess(listen=ep) as sim:
        t_start = time.monotonic()
        sampler.start()
        try:
            rc = main(["run", "--config", str(cfg), "--source", "looped", "--mode", "both",
                       "--voice", "none"])
        finally:
            stop.set()
            sampler.join()
        assert sim.proc.poll() is None  # the sim lived through it
    out, err = capsys.readouterr()
    assert rc == 0, err[-2000:]
    session = next(line[len(SESSION_PREFIX):].strip() for line in out.splitlines()
                   if line.startswith(SESSION_PREFIX))
    summary = json.loads((tmp_path / "runs" / session / "summary.json").read_text())
    after = [(t, m) for t, m in rss if t >= t_start + WARMUP_S]
    growth = after[-1][1] - after[0][1]
    a = np.array([(t, ms) for t, ms in ages if t >= t_start + WARMUP_S])
    drift, medians = _drift_ms(a[:, 0], a[:, 1])
    drops_pct = 100 * summary["drops"] / max(summary["frames_read"], 1)
    figures.record("soak_s", time.monotonic() - t_start, "s", f"{SOAK_S:g} asked")
    figures.record("loadavg_1min", os.getloadavg()[0], "", f"cores {os.cpu_count()}")
    figures.record("soak_rss_growth", growth, "MB", "<= 20")
    figures.record("soak_frame_age_drift", drift, "ms", "|.| <= 10 over the run")
    figures.record("soak_frame_age_p50_first_last", medians[0], "ms", f"last {medians[-1]:.1f}")
    figures.record("soak_drops", drops_pct, "%", "<= 1")
    assert summary["teleop"]["targets_sent"] > 0 and summary["teleop"]["robot_rejected"] == 0
    assert growth <= 20.0
    assert abs(drift) <= 10.0
    assert drops_pct <= 1.0
