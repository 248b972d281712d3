"""`process` and `run` are one session core: on the demo recording, when `run` dropped no
frame, both write the same trajectory.csv, segments.json and skills.json, byte for byte.

A paced run drops a frame when MediaPipe takes longer than a frame period, which a loaded
machine (the shared CI box) does now and then: up to three runs are made, and the first one
without a drop is compared (the drops of each are recorded)."""

from __future__ import annotations

import json

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT
from lfd_daemon.transport.sim_process import free_tcp_endpoint

DEMO = REPO_ROOT / "recordings" / "synth_demo"
SESSION_PREFIX = "lfd-daemon run: session "
ATTEMPTS = 3


def test_process_and_run_write_the_same_files(tmp_path, monkeypatch, capsys, figures):
    ep = free_tcp_endpoint()
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    offline = tmp_path / "process"
    assert main(["process", "--config", str(cfg), "--source", str(DEMO),
                 "--out", str(offline)]) == 0
    drops = []
    for _ in range(ATTEMPTS):
        assert main(["run", "--config", str(cfg), "--source", str(DEMO), "--mode", "learn"]) == 0
        out = capsys.readouterr().out
        live = next(line[len(SESSION_PREFIX):].strip() for line in out.splitlines()
                    if line.startswith(SESSION_PREFIX))
        summary = json.loads((tmp_path / "runs" / live / "summary.json").read_text())
        drops.append(summary["drops"])
        if summary["drops"] == 0:
            break
    figures.record("run_identity_attempts", len(drops), "runs", f"<= {ATTEMPTS}")
    figures.record("run_identity_drops", drops[-1], "frames", "0")
    assert drops[-1] == 0 and summary["frames"] == summary["frames_read"] == 97
    for name in ("trajectory.csv", "segments.json", "skills.json"):
        a = (offline / name).read_bytes()
        b = (tmp_path / "runs" / live / name).read_bytes()
        assert a == b, name
