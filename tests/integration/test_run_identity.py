"""`process` and `run` are one session core: on the demo recording, when `run` dropped no
frame, both write the same trajectory.csv, segments.json and skills.json, byte for byte.

A paced run drops a frame when MediaPipe takes longer than a frame period, which a loaded
machine (the shared CI box) does now and then: up to two runs are made and the first one
without a drop is compared (the drops of each are recorded); when both dropped, the claim
does not apply and the test says so (skipped, with the counts). The second test replays
`process`'s own MediaPipe results into `run` (no detection cost, so no drop on a busy
machine either): the same comparison of the two shells around the one session core."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lfd_daemon import offline
from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT
from lfd_daemon.daemon import live
from lfd_daemon.perception.hands import HandDetector
from lfd_daemon.robot.process import free_tcp_endpoint

DEMO = REPO_ROOT / "recordings" / "synth_demo"
SESSION_PREFIX = "lfd-daemon run: session "
ATTEMPTS = 2


def _config(tmp_path, monkeypatch):
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    return cfg


def _run(cfg, capsys) -> tuple[str, dict]:
    assert main(["run", "--config", str(cfg), "--source", str(DEMO), "--mode", "learn"]) == 0
    out = capsys.readouterr().out
    live_dir = next(line[len(SESSION_PREFIX):].strip() for line in out.splitlines()
                    if line.startswith(SESSION_PREFIX))
    return live_dir, json.loads((cfg.parent / "runs" / live_dir / "summary.json").read_text())


def _run_without_drops(cfg, capsys, figures, name: str) -> tuple[str, dict, list[int]]:
    """`run` up to ATTEMPTS times until one drops no frame (a busy machine can stall the loop
    past a frame period once): the last session, its summary, every attempt's drops."""
    drops: list[int] = []
    for _ in range(ATTEMPTS):
        live_dir, summary = _run(cfg, capsys)
        drops.append(summary["drops"])
        if summary["drops"] == 0:
            break
    figures.record(f"{name}_attempts", len(drops), "runs", f"<= {ATTEMPTS}")
    figures.record(f"{name}_drops", drops[-1], "frames", "0")
    return live_dir, summary, drops


def _same_files(a, b) -> None:
    for name in ("trajectory.csv", "segments.json", "skills.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_process_and_run_write_the_same_files(tmp_path, monkeypatch, capsys, figures):
    cfg = _config(tmp_path, monkeypatch)
    offline_dir = tmp_path / "process"
    assert main(["process", "--config", str(cfg), "--source", str(DEMO),
                 "--out", str(offline_dir)]) == 0
    live_dir, summary, drops = _run_without_drops(cfg, capsys, figures, "run_identity")
    if drops[-1]:
        pytest.skip(f"every real-time run dropped frames ({drops}): too busy a machine")
    assert summary["frames"] == summary["frames_read"] == 97
    _same_files(offline_dir, tmp_path / "runs" / live_dir)


def test_run_on_process_s_own_hands_writes_the_same_files(tmp_path, monkeypatch, capsys,
                                                          figures):
    cfg = _config(tmp_path, monkeypatch)
    seen: list[list] = []

    class Recording(HandDetector):
        def detect(self, rgb: np.ndarray) -> list:
            hands = super().detect(rgb)
            seen.append(hands)
            return hands

    class Replay:
        def __init__(self, *_: object, **__: object) -> None:
            self.i = 0

        def detect(self, rgb: np.ndarray) -> list:
            if not rgb.any():  # `run`'s warm-up frame (perception.pose.warm_up) is black
                return []
            self.i += 1
            return seen[self.i - 1]

        def __enter__(self) -> Replay:
            return self

        def __exit__(self, *exc: object) -> None:
            pass

    monkeypatch.setattr(offline, "open_detector", Recording)
    offline_dir = tmp_path / "process"
    assert main(["process", "--config", str(cfg), "--source", str(DEMO),
                 "--out", str(offline_dir)]) == 0
    assert len(seen) == 97 and sum(map(len, seen)) > 80
    monkeypatch.setattr(live, "open_detector", Replay)
    live_dir, summary, _ = _run_without_drops(cfg, capsys, figures, "run_replay_identity")
    assert summary["drops"] == 0 and summary["frames"] == summary["frames_read"] == 97
    _same_files(offline_dir, tmp_path / "runs" / live_dir)
