"""A run directory of `process` or `run` as library cycles (`tasks add NAME RUN_DIR`).

The segments come from the run's own demonstrations (`skills.json` + `demos/`: exactly what the
run learned, RTS-smoothed and resampled in W), their spans and cycles from `segments.json`, the
camera frames and tracking validity from `trajectory.csv`, the source from `summary.json`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.library.library import Cycle, Frames, Source, frames_in_base
from lfd_daemon.session.runfiles import TRAJECTORY_COLUMNS, TRAJECTORY_HEADER
from lfd_daemon.skills import TaskModel, load_task


def read_run(run_dir: Path) -> tuple[TaskModel, list[Cycle]]:
    """The run's task model (for its DMP constants and calibration) and its cycles that hold
    at least one learned segment, in cycle order."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise InputError(f"run directory not found: {run_dir}")
    task = load_task(run_dir / "skills.json")
    segments = _json(run_dir / "segments.json")
    if not isinstance(segments, list) or not all(_row_ok(s) for s in segments):
        raise InputError(f"{run_dir / 'segments.json'}: expected rows with label, cycle and "
                         "t_start/t_end or t")
    frames = _trajectory(run_dir / "trajectory.csv", task.T_base_cam)
    summary = _json(run_dir / "summary.json")
    spec = summary.get("source") if isinstance(summary, dict) else None
    if not isinstance(spec, str):
        raise InputError(f"{run_dir / 'summary.json'}: no source")
    session = str(run_dir.resolve())
    cycles = []
    for d in task.demos:
        rows = [s for s in segments if s["cycle"] == d.cycle]
        spans = {s["label"]: (float(s.get("t_start", s.get("t"))),
                              float(s.get("t_end", s.get("t")))) for s in rows}
        missing = sorted(set(d.segments) - set(spans))
        if missing:
            raise InputError(f"{run_dir}: cycle {d.cycle} has demonstrations of {missing} "
                             "that segments.json does not list")
        lo = min(v[0] for v in spans.values())
        hi = max(v[1] for v in spans.values())
        # frame index = row; up to the first frame at or after the release, so its keyword
        # falls on the frame nearest it
        end = min(int(np.searchsorted(frames.t, hi)), len(frames.t) - 1)
        idx = np.flatnonzero(frames.t >= lo)
        idx = idx[idx <= end]
        if len(idx) == 0:
            raise InputError(f"{run_dir}: trajectory.csv has no frame in cycle {d.cycle}")
        cut = Frames(*(a[idx] for a in (frames.t, frames.pos, frames.vel, frames.valid)))
        cycles.append(Cycle(session, d.cycle, dict(d.segments), spans, cut,
                            Source(absolute_spec(spec), lo, hi, int(idx[0]), int(idx[-1]))))
    if not cycles:
        raise InputError(f"{run_dir}: the run learned no demonstration")
    return task, cycles


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"run file missing: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"cannot read {path}: {e}") from None


def _row_ok(s: Any) -> bool:
    def num(k: str) -> bool:
        return isinstance(s.get(k), int | float) and math.isfinite(s[k])

    return (isinstance(s, dict) and isinstance(s.get("label"), str)
            and isinstance(s.get("cycle"), int) and (num("t") or (num("t_start") and num("t_end"))))


def _trajectory(path: Path, T_base_cam: np.ndarray) -> Frames:
    try:
        with open(path) as f:
            header = f.readline().strip()
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except FileNotFoundError:
        raise InputError(f"run file missing: {path}") from None
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read {path}: {e}") from None
    if header != TRAJECTORY_HEADER or data.shape[1] != TRAJECTORY_COLUMNS or len(data) == 0:
        raise InputError(f"{path}: expected a header {TRAJECTORY_HEADER} and rows of "
                         f"{TRAJECTORY_COLUMNS} numbers")
    return frames_in_base(data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7] == 1, T_base_cam)


def absolute_spec(spec: str) -> str:
    """The source spec with its path made absolute, so the library finds it from anywhere."""
    scheme, sep, rest = spec.partition(":")
    if sep and scheme == "images":
        return f"images:{Path(rest).resolve()}"
    p = Path(spec)
    return str(p.resolve()) if p.exists() else spec
