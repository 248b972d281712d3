"""`lfd-daemon recover SESSION_DIR`: a `run` killed before `finish` (kill -9, power loss)
leaves its streamed files (trajectory.csv, voice.jsonl, segments.json, skills.json, run.rrd)
and the landmark spool; this packs landmarks.npz from the rows every spool file holds and
writes a summary.json from what the files say, and ends run.rrd where Rerun's writer was
cut off (the partial message dropped, the end message Rerun writes at a close added).
Figures only the dead process knew (latency, drops, teleop, accuracy) are left empty;
`ended_by` says "killed" so nobody mistakes it."""

from __future__ import annotations

import json
import os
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
    TRAJECTORY_COLUMNS,
    pack_spool,
    parse_trajectory,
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
    streamed = {name: _whole_lines(session / name) for name in ("trajectory.csv", "voice.jsonl")}
    try:
        lm = np.load(session / "landmarks.npz")
        lm_t, lm_detected, lm_source = lm["t"], lm["detected"], lm["depth_source"]
        traj = parse_trajectory(streamed["trajectory.csv"].decode())
    except (OSError, ValueError, KeyError) as e:
        raise InputError(f"{session}: cannot read its run files ({e})") from None
    if traj.shape[1] != TRAJECTORY_COLUMNS or not np.isfinite(traj[:, 0]).all():
        raise InputError(f"{session / 'trajectory.csv'}: expected {TRAJECTORY_COLUMNS} "
                         f"columns and a finite time in every row")
    n = min(len(lm_t), len(traj))  # a row one file flushed and the other did not: dropped
    traj = traj[:n]
    valid = traj[:, 7] == 1
    depth = traj[valid, 3]
    depth = depth[np.isfinite(depth)]
    counts = Counter(str(s) for s in lm_source[:n])
    segments = _read_json(session / "segments.json", [])
    if not isinstance(segments, list) or not all(
            isinstance(s, dict) and isinstance(s.get("label"), str) for s in segments):
        raise InputError(f"{session / 'segments.json'}: expected a list of segments with "
                         f"a label each")
    skills = _read_json(session / "skills.json", {"skills": {}})
    skills = skills.get("skills") if isinstance(skills, dict) else None
    if not isinstance(skills, dict) or not all(
            isinstance(v, dict) and _count(v) is not None for v in skills.values()):
        raise InputError(f"{session / 'skills.json'}: expected 'skills' with a whole-number "
                         f"'count' each")
    summary = Summary(
        session=str(session), source="unknown (recovered)", mode="unknown (recovered)",
        ended_by=EndedBy.KILLED, frames=n, frames_read=n,
        detection_rate=float(lm_detected[:n].mean()) if n else 0.0,
        valid_rate=float(valid.mean()) if n else 0.0,
        depth_sources={s: counts[s] for s in DEPTH_SOURCES},
        tracked_point=cfg.tracking.point,
        tip_depth_m=(TipDepth(float(depth.min()), float(depth.max()), float(np.median(depth)))
                     if depth.size else None),
        voice_events=len(streamed["voice.jsonl"].splitlines()),
        segments=dict(Counter(s["label"] for s in segments)),
        skills={k: SkillFigures(_count(v), None) for k, v in skills.items() if _count(v)},
        notices={}, latency={}, drops=0, rerun_frames_dropped=0,
        wall_s=float(traj[-1, 0] - traj[0, 0]) if n else 0.0)
    rrd = session / "run.rrd"
    if rrd.is_file():
        try:
            seal(rrd)
        except ValueError as e:
            raise InputError(str(e)) from None
    for name, whole in streamed.items():  # the checks passed: the session is repaired
        if (session / name).is_file() and (session / name).stat().st_size > len(whole):
            os.truncate(session / name, len(whole))
    atomic_write_json(session / "summary.json", to_json(summary))
    return summary


def _read_json(path: Path, default: object) -> object:
    if not path.is_file():
        return default
    try:
        return json.loads(path.read_text())
    except ValueError as e:
        raise InputError(f"{path}: not valid JSON ({e})") from None


def _count(skill: dict) -> int | None:
    c = skill.get("count", 0)
    return c if isinstance(c, int) and not isinstance(c, bool) and c >= 0 else None


def _whole_lines(path: Path) -> bytes:
    """A streamed file's whole lines: a last line cut off (a power loss, a full disk; a line
    is one write, which kill -9 does not split) is dropped, as run.rrd's unfinished message
    is. Empty when the file is missing."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return b""
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror})") from None
    return data if data.endswith(b"\n") else data[: data.rfind(b"\n") + 1]
