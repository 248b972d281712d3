"""`skills.json` and the demonstrations beside it (`demos/NNN.npz`): write atomically, read
back strictly. Floats are written by `json` with repr, so they round-trip exactly.

Version 2 adds each skill's orientation part (its Phi^T F; Phi^T Phi is the position part's)
and each demonstration's start and goal orientation. A version 1 file still loads: its
demonstrations count as not turning the hand (identity orientation, no orientation forces),
so its skills keep the gripper pointing down at the yaws `execute` is given."""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.config import SkillsConfig, check_transform, field_range_error
from lfd_daemon.errors import ConfigError, InputError
from lfd_daemon.files import atomic_write, atomic_write_json
from lfd_daemon.skills._learn import DmpParams, Statistics, ridge_weights
from lfd_daemon.skills._resample import Demo
from lfd_daemon.skills.skill import DemoRecord
from lfd_daemon.skills.task import GRIPPER_SKILLS, Demonstration, TaskModel

VERSION = 2
READS = (1, 2)  # version 1: no orientation
SEGMENT_LIMITS = ("min_duration_s", "min_samples")  # DmpParams fields stored apart
CANONICAL_FRAME = (
    "per demonstration: origin at its start, x along start->goal, y = normalise(up x x), "
    "z = x × y, up = base z (base x when start->goal is within 10 deg of z), scaled by "
    "|goal-start|; when |goal-start| < 0.02 m: base axes, scale 0.02 m. Weights and "
    "statistics are in this frame; velocities in 'demos' are in the base frame (m/s)."
)
ORIENTATION_FRAME = (
    "quaternion DMP (Ude et al. 2014) on the same canonical system; quaternions wxyz in the "
    "base frame; forces in the start's yaw frame Rz(yaw(start)), yaw = twist about base z of "
    "q * conj([0, 1, 0, 0]) (gripper down; palm down, fingers along base x); "
    "'orientation.b' is Phi^T F, its Phi^T Phi is 'statistics.A'."
)


def _arr(x: np.ndarray) -> list[Any]:
    return np.asarray(x, dtype=float).tolist()


def task_to_dict(task: TaskModel) -> dict[str, Any]:
    skills: dict[str, Any] = {}
    for name in task.order:
        if name in GRIPPER_SKILLS:
            skills[name] = {"kind": "gripper", "action": GRIPPER_SKILLS[name],
                            "count": task.gripper_counts[name]}
            continue
        sk = task.skills[name]
        skills[name] = {
            "kind": "dmp",
            "variant": sk.variant,
            "count": sk.count,
            "weights": _arr(sk.weights) if sk.count else None,
            "statistics": {"A": _arr(sk.stats.A), "b": _arr(sk.stats.b)},
            "orientation": {"weights": _arr(sk.orientation.weights) if sk.count else None,
                            "b": _arr(sk.orientation.stats.b)},
            "demos": [
                {"demo": r.demo, "start": _arr(r.start), "goal": _arr(r.goal),
                 "start_velocity": _arr(r.start_velocity), "goal_velocity": _arr(r.goal_velocity),
                 "duration_s": r.duration_s, "start_quat": _arr(r.start_quat),
                 "goal_quat": _arr(r.goal_quat)}
                for r in sk.records
            ],
        }
    return {
        "version": VERSION,
        "frame": "base",
        "T_base_camera": _arr(task.T_base_cam),
        "canonical_frame": CANONICAL_FRAME,
        "orientation_frame": ORIENTATION_FRAME,
        "dmp": {k: v for k, v in dataclasses.asdict(task.params).items()
                if k not in SEGMENT_LIMITS},
        "segment_limits": {k: getattr(task.params, k) for k in SEGMENT_LIMITS},
        "order": list(task.order),
        "skills": skills,
        "demonstrations": [{"index": d.index, "cycle": d.cycle, "file": _demo_name(d.index),
                            "labels": sorted(d.segments)} for d in task.demos],
    }


def _demo_name(index: int) -> str:
    return f"demos/{index:03d}.npz"


def save_task(task: TaskModel, path: str | os.PathLike[str]) -> None:
    path = Path(path)
    (path.parent / "demos").mkdir(parents=True, exist_ok=True)
    for d in task.demos:
        arrays = {"cycle": np.array(d.cycle)}
        for label, demo in d.segments.items():
            arrays.update({f"{label}_t_s": demo.t_s, f"{label}_pos": demo.pos,
                           f"{label}_vel": demo.vel, f"{label}_acc": demo.acc})
            if demo.quat is not None and demo.angvel is not None:
                arrays.update({f"{label}_quat": demo.quat, f"{label}_angvel": demo.angvel})
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data, file = buf.getvalue(), path.parent / _demo_name(d.index)
        if file.is_file() and file.read_bytes() == data:
            continue  # written at an earlier release: each save syncs only what is new
        atomic_write(file, lambda f, b=data: f.write(b))
    atomic_write_json(path, task_to_dict(task), indent=1)


def load_task(path: str | os.PathLike[str]) -> TaskModel:
    """Read `skills.json` and its demonstrations; anything missing or malformed is an
    `InputError` naming the file, so the CLI reports it in one line."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"skills file not found: {path}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"cannot read skills file {path}: {e}") from None
    if not isinstance(data, dict):
        raise InputError(f"skills file {path} is malformed: not a JSON object")
    if data.get("version") not in READS or data.get("frame") != "base":
        raise InputError(f"unsupported skills file {path}: version {data.get('version')!r}, "
                         f"frame {data.get('frame')!r} (expected one of {READS}, 'base')")
    try:
        return _task_from_dict(data, path.parent)
    except InputError:
        raise
    except ConfigError as e:  # a number outside its physical range
        raise InputError(f"skills file {path}: {e}") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise InputError(f"skills file {path} is malformed: {type(e).__name__}: {e}") from None


# physical ranges of what a skills file holds beyond the [skills] settings
MAX_POSITION_M = 10.0  # |start|, |goal| in the base frame
MAX_SPEED_MPS = 10.0  # |start_velocity|, |goal_velocity|
MAX_DEMO_DURATION_S = 120.0  # one segment; a rollout of it at dt_s ≥ 1e-4 is ≤ 1.2 M steps
MAX_COUNT = 100_000  # demonstrations absorbed by one skill
MAX_FORCE = 1e6  # |target forcing term| per sample in the canonical frame, bounds |b|
MAX_QUAT_NORM_ERROR = 1e-6  # a stored orientation is a unit quaternion to this


def params_from_dict(d: dict[str, Any], limits: dict[str, Any]) -> DmpParams:
    """`DmpParams` from a skills file's "dmp" and "segment_limits" objects, every constant
    checked."""
    if set(limits) != set(SEGMENT_LIMITS) or set(d) & set(SEGMENT_LIMITS):
        raise ValueError(f"segment_limits: expected exactly {', '.join(SEGMENT_LIMITS)}")
    params = DmpParams(**d, **limits)
    for f in dataclasses.fields(params):
        v = getattr(params, f.name)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"dmp.{f.name} = {v!r} is not a finite number")
        if f.type in (int, "int") and not isinstance(v, int):
            raise ValueError(f"dmp.{f.name} = {v!r} is not an integer")
        key = f"segment_limits.{f.name}" if f.name in SEGMENT_LIMITS else f"dmp.{f.name}"
        err = field_range_error(SkillsConfig, f.name, v, key)
        if err is not None:  # the same ranges as the [skills] settings they came from
            raise err
    if not (0.0 < params.final_phase < 1.0 and 0.0 < params.overlap < 1.0):
        raise ValueError("dmp: final_phase and overlap must be in (0, 1)")
    return params


def _bounded(x: Any, shape: tuple[int, ...], what: str, limit: float, unit: str) -> np.ndarray:
    a = _finite(x, shape, what)
    if np.any(np.abs(a) > limit):
        raise ConfigError(f"{what} = {float(np.abs(a).max()):.4g} {unit}: must be in "
                          f"[-{limit:g}, {limit:g}] {unit}".replace("  ", " "))
    return a


def _count(x: Any, what: str) -> int:
    if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= MAX_COUNT:
        raise ConfigError(f"{what} = {x!r}: must be an integer in [0, {MAX_COUNT}]")
    return x


def _statistics(A: np.ndarray, b: np.ndarray, count: int, params: DmpParams,
                name: str) -> Statistics:
    """Sums of Phi^T Phi and Phi^T F: Phi's entries are in [0, 1], so |A| ≤ n_samples · count;
    A is symmetric; and the ridge solve must give finite weights."""
    n = params.n_samples * max(count, 1)
    if np.any(np.abs(A) > n) or not np.allclose(A, A.T, rtol=1e-9, atol=1e-9 * n):
        raise ConfigError(f"{name}.statistics.A: not a sum of {count} demonstrations' "
                          f"Phi^T Phi (symmetric, entries in [0, {n}])")
    if np.any(np.abs(b) > MAX_FORCE * n):
        raise ConfigError(f"{name}.statistics.b: entries must be in "
                          f"[-{MAX_FORCE * n:g}, {MAX_FORCE * n:g}]")
    stats = Statistics(A, b, count)
    if count:
        try:
            w = ridge_weights(stats, params.ridge)
        except np.linalg.LinAlgError:
            w = np.full(1, np.nan)
        if not np.all(np.isfinite(w)):
            raise ConfigError(f"{name}.statistics: singular, no finite weights with ridge "
                              f"{params.ridge:g}")
    return stats


def _finite(x: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.array(x, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{what}: expected {shape} finite numbers, got shape {a.shape}")
    return a


def _task_from_dict(data: dict[str, Any], folder: Path) -> TaskModel:
    params = params_from_dict(data["dmp"], data["segment_limits"])
    turned = data["version"] >= 2  # version 1 has no orientation
    T = check_transform(data["T_base_camera"], "T_base_camera")
    task = TaskModel(params, T)
    nw = params.n_weights
    for name, entry in data["skills"].items():
        if name in GRIPPER_SKILLS:
            task.gripper_counts[name] = _count(entry["count"], f"{name}.count")
            continue
        if name not in task.skills:
            raise ValueError(f"unknown skill {name!r}")
        A = _finite(entry["statistics"]["A"], (nw, nw), f"{name}.statistics.A")
        b = _finite(entry["statistics"]["b"], (nw, 3), f"{name}.statistics.b")
        records = [
            DemoRecord(int(r["demo"]),
                       _bounded(r["start"], (3,), f"{name}.start", MAX_POSITION_M, "m"),
                       _bounded(r["goal"], (3,), f"{name}.goal", MAX_POSITION_M, "m"),
                       _bounded(r["start_velocity"], (3,), f"{name}.start_velocity",
                                MAX_SPEED_MPS, "m/s"),
                       _bounded(r["goal_velocity"], (3,), f"{name}.goal_velocity",
                                MAX_SPEED_MPS, "m/s"),
                       _duration(r["duration_s"], f"{name}.duration_s"),
                       *((_unit(r["start_quat"], f"{name}.start_quat"),
                          _unit(r["goal_quat"], f"{name}.goal_quat")) if turned else ()))
            for r in entry["demos"]
        ]
        if _count(entry["count"], f"{name}.count") != len(records):
            raise ValueError(f"{name}: count {entry['count']!r} does not match its "
                             f"{len(records)} demonstrations")
        stats = _statistics(A, b, len(records), params, name)
        bq = None
        if turned:
            bq = _finite(entry["orientation"]["b"], (nw, 3), f"{name}.orientation.b")
            _statistics(A, bq, len(records), params, f"{name}.orientation")
        task.skills[name].set_state(stats, records, bq)
    for d in data["demonstrations"]:
        index = int(d["index"])
        if d["file"] != _demo_name(index):
            raise ValueError(f"demonstration {index}: file {d['file']!r}, "
                             f"expected {_demo_name(index)!r}")
        task.demos.append(_load_demo(folder / d["file"], index, int(d["cycle"])))
    return task


def _unit(x: Any, what: str) -> np.ndarray:
    q = _finite(x, (4,), what)
    if abs(float(np.linalg.norm(q)) - 1.0) > MAX_QUAT_NORM_ERROR:
        raise ConfigError(f"{what} = {q.tolist()}: not a unit quaternion (w, x, y, z)")
    return q  # as written: a round trip is exact


def _duration(x: Any, what: str) -> float:
    d = float(x)
    if not 0.0 < d <= MAX_DEMO_DURATION_S:  # also NaN
        raise ConfigError(f"{what} = {x!r}: must be in (0, {MAX_DEMO_DURATION_S:g}] s")
    return d


def _load_demo(path: Path, index: int, cycle: int) -> Demonstration:
    try:
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(f"cannot read demonstration {path}: {e}") from None
    demo = Demonstration(index, cycle)
    for key in arrays:
        if key.endswith("_t_s"):
            label = key[: -len("_t_s")]
            t = _finite(arrays[key], arrays[key].shape[:1], f"{path.name}: {key}")
            n = (len(t), 3)
            turned = {k: _finite(arrays[f"{label}_{k}"], (len(t), d), f"{path.name}: {label}_{k}")
                      for k, d in (("quat", 4), ("angvel", 3)) if f"{label}_{k}" in arrays}
            demo.segments[label] = Demo(
                label, t, *(_finite(arrays[f"{label}_{k}"], n, f"{path.name}: {label}_{k}")
                            for k in ("pos", "vel", "acc")), **turned)
    return demo
