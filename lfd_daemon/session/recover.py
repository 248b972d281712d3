"""`lfd-daemon recover SESSION_DIR`: a `run` killed before `finish` (kill -9, power loss)
leaves its streamed files (trajectory.csv, voice.jsonl, segments.json, skills.json, run.rrd)
and the landmark spool; this packs landmarks.npz from the rows every spool file holds and
writes a summary.json from what the files say, and ends run.rrd where Rerun's writer was
cut off (the partial message dropped, the end message Rerun writes at a close added).
Figures only the dead process knew (latency, drops, teleop, accuracy) are left empty;
`ended_by` says "killed" so nobody mistakes it."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.contracts import EndedBy, SkillFigures, Summary, TipDepth, to_json
from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json
from lfd_daemon.logging_rerun.rrdfile import seal
from lfd_daemon.messages import DEPTH_SOURCES
from lfd_daemon.session.runfiles import (
    LANDMARK_SPOOL,
    pack_spool,
    read_trajectory,
    spooled_rows,
)


def recover(cfg: Config, session: Path) -> Summary:
    spool = session / LANDMARK_SPOOL
    if not (session / "trajectory.csv").is_file():
        raise InputError(f"{session}: not a session directory (no trajectory.csv)")
    if (session / "summary.json").exists() and not spool.exists():
        raise InputError(f"{session}: already finished (summary.json, no landmark spool)")
    if spool.is_dir():
        pack_spool(spool, spooled_rows(spool), session / "landmarks.npz")
        shutil.rmtree(spool)
    try:
        lm = np.load(session / "landmarks.npz")
        traj = read_trajectory(session / "trajectory.csv")
    except (OSError, ValueError) as e:
        raise InputError(f"{session}: cannot read its run files ({e})") from None
    n = min(len(lm["t"]), len(traj))  # a row one file flushed and the other did not: dropped
    traj = traj[:n]
    valid = traj[:, 7] == 1
    depth = traj[valid, 3]
    counts = Counter(str(s) for s in lm["depth_source"][:n])
    segments = _read_json(session / "segments.json", [])
    skills = _read_json(session / "skills.json", {"skills": {}})["skills"]
    voice = (session / "voice.jsonl")
    summary = Summary(
        session=str(session), source="unknown (recovered)", mode="unknown (recovered)",
        ended_by=EndedBy.KILLED, frames=n, frames_read=n,
        detection_rate=float(lm["detected"][:n].mean()) if n else 0.0,
        valid_rate=float(valid.mean()) if n else 0.0,
        depth_sources={s: counts[s] for s in DEPTH_SOURCES},
        tracked_point=cfg.tracking.point,
        tip_depth_m=(TipDepth(float(depth.min()), float(depth.max()), float(np.median(depth)))
                     if depth.size else None),
        voice_events=len(voice.read_text().splitlines()) if voice.is_file() else 0,
        segments=dict(Counter(s["label"] for s in segments)),
        skills={k: SkillFigures(int(v["count"]), None) for k, v in skills.items()
                if v.get("count")},
        notices={}, latency={}, drops=0, rerun_frames_dropped=0,
        wall_s=float(traj[-1, 0] - traj[0, 0]) if n else 0.0)
    rrd = session / "run.rrd"
    if rrd.is_file():
        try:
            seal(rrd)
        except ValueError as e:
            raise InputError(str(e)) from None
    atomic_write_json(session / "summary.json", to_json(summary))
    return summary


def _read_json(path: Path, default: object) -> object:
    if not path.is_file():
        return default
    try:
        return json.loads(path.read_text())
    except ValueError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None
