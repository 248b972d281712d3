"""The task library: one directory per task that grows with every demonstration, across sessions.

    <root>/<task>/skills.json      the TaskModel file of `skills.store` (so `rollout`, `execute`
                                   and `report` read it as they read a run's) plus a "library"
                                   object: version, the entries, their status and quality
    <root>/<task>/demos/NNN.npz    one entry per demonstration (id NNN, never reused): its
                                   resampled segments in W (the TaskModel's demo file keys), each
                                   segment's sufficient statistics (`<label>_A`, `<label>_b`),
                                   and the cycle's camera frames (times, hand point in W, valid)
    <root>/<task>/lock             while a writer has it open: the writer's pid

skills.json is the commit point: new entry files are written first, then skills.json
atomically, and only then are removed entries' files deleted, so a crash leaves the old library
or the new one (plus at most an unlisted file that the next save overwrites).

Learning stays exact: each skill's statistics are the sum of its absorbed entries' stored
statistics, in entry order, recomputed from them at every change; adding an entry adds its
terms, removing one re-sums the others (not A - A_i, which cancels digits), so the library
equals one fit on the demonstrations it holds, whatever came and went before.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import shutil
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write, atomic_write_json
from lfd_daemon.library.quality import GateBounds, Quality, largest_jump_m, score, verdict
from lfd_daemon.messages import HandState, Notice, NoticeKind, Segment
from lfd_daemon.skills import (
    DMP_SKILLS,
    Demo,
    Demonstration,
    DemoRecord,
    DmpParams,
    SegmentRejected,
    Statistics,
    TaskModel,
    demo_from_segment,
)
from lfd_daemon.skills._learn import demo_statistics
from lfd_daemon.skills._resample import to_base
from lfd_daemon.skills.skill import orientation_statistics
from lfd_daemon.skills.store import params_from_dict, task_to_dict

VERSION = 1
Status = Literal["absorbed", "held", "accepted"]
LEARNED: tuple[Status, ...] = ("absorbed", "accepted")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


@dataclass(frozen=True)
class Source:
    """Where the cycle's colour frames are: a source spec `open_source` takes, the cycle's
    span in its time, and the frame indices [first_frame, last_frame] of `Frames`' rows."""

    spec: str
    t_start: float
    t_end: float
    first_frame: int
    last_frame: int


@dataclass(frozen=True, eq=False)
class Frames:
    """The cycle's camera frames: times (s, session clock), filtered hand point and velocity in
    W (NaN where the track is not valid), valid flags."""

    t: np.ndarray  # (n,)
    pos: np.ndarray  # (n, 3) m
    vel: np.ndarray  # (n, 3) m/s
    valid: np.ndarray  # (n,) bool

    def fraction_valid(self, t_start: float, t_end: float) -> float:
        inside = (self.t >= t_start) & (self.t <= t_end)
        return float(self.valid[inside].mean()) if inside.any() else 0.0

    def largest_jump_m(self, t_start: float, t_end: float) -> float:
        inside = (self.t >= t_start) & (self.t <= t_end)
        return largest_jump_m(self.t[inside], self.pos[inside], self.vel[inside])


@dataclass(frozen=True, eq=False)
class Cycle:
    """One finished demonstration cycle as the session hands it over.

    `segments`: the continuous ones, resampled, in W (`skills.demo_from_segment`); `spans`:
    every MTM segment of the cycle, grasp and release included (t, t), in the session's time.
    """

    session: str
    cycle: int
    segments: dict[str, Demo]
    spans: dict[str, tuple[float, float]]
    frames: Frames
    source: Source | None = None


def frames_in_base(t: np.ndarray, pos_c: np.ndarray, vel_c: np.ndarray, valid: np.ndarray,
                   T_base_cam: np.ndarray) -> Frames:
    """Frames from the tracked point in C (as trajectory.csv and HandState hold it) into W."""
    valid = np.asarray(valid, dtype=bool)
    pos, vel = to_base(T_base_cam, np.asarray(pos_c, dtype=float).reshape(-1, 3),
                       np.asarray(vel_c, dtype=float).reshape(-1, 3))
    pos[~valid] = np.nan
    vel[~valid] = np.nan
    return Frames(np.asarray(t, dtype=float), pos, vel, valid)


def frames_of_states(states: Sequence[HandState], T_base_cam: np.ndarray) -> Frames:
    """The camera frames of a cycle from the session's filtered hand states."""
    return frames_in_base(np.array([s.t for s in states]), np.array([s.pos for s in states]),
                          np.array([s.vel for s in states]),
                          np.array([s.valid for s in states]), T_base_cam)


def cycle_of_segments(session: str, segments: Sequence[Segment], frames: Frames,
                      T_base_cam: np.ndarray, task: TaskModel,
                      source: Source | None = None) -> tuple[Cycle, list[Notice]]:
    """One cycle's segments as the segmenter emits them (C frame) → a `Cycle`, resampled in W
    by the task's own rules; segments that cannot be learned from become notices, as in
    `TaskModel.absorb`."""
    demos: dict[str, Demo] = {}
    spans: dict[str, tuple[float, float]] = {}
    notices: list[Notice] = []
    cycles = {s.cycle for s in segments}
    if len(cycles) != 1:
        raise ValueError(f"one cycle's segments expected, got cycles {sorted(cycles)}")
    for seg in segments:
        spans[seg.label] = (seg.t_start, seg.t_end)
        if seg.discrete:
            continue
        try:
            demos[seg.label] = demo_from_segment(seg, T_base_cam, task.params.n_samples,
                                                 task.params.min_duration_s,
                                                 task.params.min_samples)
        except SegmentRejected as e:
            notices.append(Notice(NoticeKind.SKILL_REJECTED, seg.t_end, str(e)))
    return Cycle(session, cycles.pop(), demos, spans, frames, source), notices


@dataclass(frozen=True, eq=False)
class Entry:
    id: int
    cycle: Cycle
    stats: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # A, b, orientation b
    quality: dict[str, Quality]
    status: Status
    reason: str = ""

    @property
    def learned(self) -> bool:
        return self.status in LEARNED


def check_name(name: str) -> str:
    if not NAME.fullmatch(name):
        raise InputError(f"task name {name!r}: use letters, digits, '_', '-', '.' "
                         "(up to 64, not starting with '.', '_' or '-')")
    return name


@dataclass(eq=False)
class TaskLibrary:
    """Open with `open` (a writer, holds the lock) or `read` (a reader); see the module doc."""

    path: Path
    name: str
    params: DmpParams
    T_base_cam: np.ndarray
    bounds: GateBounds
    entries: list[Entry] = field(default_factory=list)
    next_id: int = 0
    writable: bool = False
    _written: set[int] = field(default_factory=set, repr=False)
    _made: list[Path] = field(default_factory=list, repr=False)  # directories open() created

    # ----- opening and closing ------------------------------------------------------------------

    @classmethod
    def open(cls, root: Path, name: str, *, create: TaskModel | None = None,
             bounds: GateBounds | None = None) -> TaskLibrary:
        """The library of task `name` under `root`, locked for writing. When it does not exist
        and `create` is given, a new empty one with that model's DMP constants and
        calibration (written by the first `save`); otherwise a missing library is an error."""
        path = Path(root).expanduser() / check_name(name)
        created = not (path / "skills.json").exists()
        if created and create is None:
            raise InputError(f"no task library {name!r} in {path.parent}")
        made = [p for p in (path, path / "demos") if not p.exists()]
        if created:
            try:
                (path / "demos").mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise InputError(f"cannot create task library {path}: {e.strerror}") from None
        _lock(path)
        try:
            if created:
                lib = cls(path, name, create.params, np.asarray(create.T_base_cam, dtype=float),
                          bounds or GateBounds())
                lib._made = made
            else:
                lib = _load(path, name)
                if bounds is not None:
                    lib.bounds = bounds
        except BaseException:
            _unlock(path)
            raise
        lib.writable = True
        return lib

    @classmethod
    def read(cls, root: Path, name: str) -> TaskLibrary:
        """A read-only view (no lock: saves are atomic, so a reader sees one whole state)."""
        path = Path(root).expanduser() / check_name(name)
        if not (path / "skills.json").exists():
            raise InputError(f"no task library {name!r} in {path.parent}")
        return _load(path, name)

    def close(self, *, discard: bool = False) -> None:
        """Release the lock; `discard` also removes a library this writer created but never
        saved (a failed first command leaves nothing behind)."""
        if not self.writable:
            return
        self.writable = False
        _unlock(self.path)
        if discard and self._made and not (self.path / "skills.json").exists():
            shutil.rmtree(self._made[0], ignore_errors=True)

    def __enter__(self) -> TaskLibrary:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        self.close(discard=exc_type is not None)

    # ----- changing it --------------------------------------------------------------------------

    def add_cycle(self, cycle: Cycle) -> Entry:
        """Score the cycle against the skills it would join; absorb it, or keep it held back
        with the reason. Returns the new entry (not yet saved)."""
        self._writer()
        for e in self.entries:
            if (e.cycle.session, e.cycle.cycle) == (cycle.session, cycle.cycle):
                raise InputError(f"cycle {cycle.cycle} of {cycle.session} is already "
                                 f"demonstration {e.id} of {self.name!r}")
        for label in cycle.segments:
            if label not in DMP_SKILLS:
                raise InputError(f"cycle {cycle.cycle} of {cycle.session}: unknown skill {label!r}")
        quality = {}
        for label, demo in cycle.segments.items():
            lo, hi = cycle.spans.get(label, (np.nan, np.nan))
            absorbed = [e.cycle.segments[label] for e in self.entries
                        if e.learned and label in e.cycle.segments]
            quality[label] = score(demo, absorbed, cycle.frames.fraction_valid(lo, hi),
                                   cycle.frames.largest_jump_m(lo, hi))
        reason = verdict(quality, self.bounds)
        stats = {label: (*demo_statistics(d, DMP_SKILLS[label], self.params),
                         orientation_statistics(d, self.params))
                 for label, d in cycle.segments.items()}
        entry = Entry(self.next_id, cycle, stats, quality, "held" if reason else "absorbed",
                      reason)
        self.entries.append(entry)
        self.next_id += 1
        return entry

    def accept(self, entry_id: int) -> Entry:
        """Absorb a held-back entry after all (its reason stays on record)."""
        self._writer()
        i, e = self._find(entry_id)
        if e.status != "held":
            raise InputError(f"demonstration {entry_id} of {self.name!r} is not held back "
                             f"(it is {e.status})")
        self.entries[i] = dataclasses.replace(e, status="accepted")
        return self.entries[i]

    def remove(self, entry_id: int) -> Entry:
        self._writer()
        i, e = self._find(entry_id)
        del self.entries[i]
        return e

    def undo(self) -> Entry:
        """Drop the demonstration added last, whatever its status."""
        self._writer()
        if not self.entries:
            raise InputError(f"task library {self.name!r} has no demonstration to undo")
        return self.remove(max(e.id for e in self.entries))

    def reset(self) -> int:
        """Forget every demonstration (ids go on counting); how many there were."""
        self._writer()
        n = len(self.entries)
        self.entries.clear()
        return n

    def _find(self, entry_id: int) -> tuple[int, Entry]:
        for i, e in enumerate(self.entries):
            if e.id == entry_id:
                return i, e
        ids = ", ".join(str(e.id) for e in self.entries) or "none"
        raise InputError(f"task library {self.name!r} has no demonstration {entry_id} "
                         f"(it has {ids})")

    def _writer(self) -> None:
        if not self.writable:
            raise InputError(f"task library {self.name!r} is open read-only")

    # ----- what it learned ----------------------------------------------------------------------

    def task(self) -> TaskModel:
        """The skills of the learned entries: statistics summed in entry order."""
        task = TaskModel(self.params, self.T_base_cam)
        learned = [e for e in self.entries if e.learned]
        for name, skill in task.skills.items():
            A = np.zeros((self.params.n_weights, self.params.n_weights))
            b = np.zeros((self.params.n_weights, 3))
            bq = np.zeros((self.params.n_weights, 3))
            records = []
            for e in learned:
                if name in e.stats:
                    A = A + e.stats[name][0]
                    b = b + e.stats[name][1]
                    bq = bq + e.stats[name][2]
                    records.append(DemoRecord.of(e.cycle.segments[name], e.id))
            skill.set_state(Statistics(A, b, len(records)), records, bq)
        for name in task.gripper_counts:
            task.gripper_counts[name] = sum(name in e.cycle.spans for e in learned)
        task.demos = [Demonstration(e.id, e.cycle.cycle, dict(e.cycle.segments))
                      for e in self.entries]
        return task

    # ----- files --------------------------------------------------------------------------------

    def save(self) -> None:
        """New entry files, then skills.json (the commit), then removed entries' files."""
        self._writer()
        for e in self.entries:
            if e.id not in self._written:
                data = _entry_arrays(e)
                atomic_write(self.path / _file(e.id), lambda f, d=data: np.savez(f, **d))
                self._written.add(e.id)
        doc = task_to_dict(self.task())
        doc["library"] = self._library_dict()
        atomic_write_json(self.path / "skills.json", doc, indent=1)
        keep = {e.id for e in self.entries}
        for gone in self._written - keep:
            (self.path / _file(gone)).unlink(missing_ok=True)
        self._written &= keep

    def _library_dict(self) -> dict[str, Any]:
        return {
            "version": VERSION,
            "task": self.name,
            "next_id": self.next_id,
            "gate": dataclasses.asdict(self.bounds),
            "entries": [_entry_dict(e) for e in self.entries],
        }


# ----- the lock ---------------------------------------------------------------------------------


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock(path: Path) -> None:
    """Create `lock` holding our pid; a lock of a dead process (or an unreadable one) is stale
    and taken over, a live holder's is refused."""
    lock = path / "lock"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip())
            except (OSError, ValueError):
                pid = 0
            if pid > 0 and _alive(pid):
                raise InputError(f"task library {path} is locked by process {pid} "
                                 f"(remove {lock} if that process is not lfd-daemon)") from None
            lock.unlink(missing_ok=True)
            continue
        except OSError as e:
            raise InputError(f"cannot lock task library {path}: {e.strerror}") from None
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        return
    raise InputError(f"cannot lock task library {path}: another writer took it just now")


def _unlock(path: Path) -> None:
    lock = path / "lock"
    with contextlib.suppress(OSError, ValueError):
        if int(lock.read_text().strip()) == os.getpid():
            lock.unlink()


# ----- serialising ------------------------------------------------------------------------------


def _file(entry_id: int) -> str:
    return f"demos/{entry_id:03d}.npz"


def _entry_arrays(e: Entry) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {"cycle": np.array(e.cycle.cycle)}
    for label, d in e.cycle.segments.items():
        out.update({f"{label}_t_s": d.t_s, f"{label}_pos": d.pos, f"{label}_vel": d.vel,
                    f"{label}_acc": d.acc, f"{label}_A": e.stats[label][0],
                    f"{label}_b": e.stats[label][1], f"{label}_bq": e.stats[label][2]})
        if d.quat is not None and d.angvel is not None:
            out.update({f"{label}_quat": d.quat, f"{label}_angvel": d.angvel})
    f = e.cycle.frames
    out.update({"frame_t": f.t, "frame_pos": f.pos, "frame_vel": f.vel, "frame_valid": f.valid})
    return out


def _quality_dict(q: Quality) -> dict[str, float | None]:
    return dataclasses.asdict(q)


def _entry_dict(e: Entry) -> dict[str, Any]:
    c = e.cycle
    return {
        "id": e.id,
        "file": _file(e.id),
        "session": c.session,
        "cycle": c.cycle,
        "status": e.status,
        "reason": e.reason,
        "labels": sorted(c.segments),
        "spans": {k: list(v) for k, v in c.spans.items()},
        "quality": {k: _quality_dict(q) for k, q in e.quality.items()},
        "source": None if c.source is None else dataclasses.asdict(c.source),
        "frames": len(c.frames.t),
    }


def _load(path: Path, name: str) -> TaskLibrary:
    file = path / "skills.json"
    try:
        doc = json.loads(file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"cannot read task library {file}: {e}") from None
    lib = doc.get("library") if isinstance(doc, dict) else None
    if not isinstance(lib, dict):
        raise InputError(f"{file} is not a task library (no 'library' object)")
    v = lib.get("version")
    if not isinstance(v, int) or isinstance(v, bool):
        raise InputError(f"task library {file}: version {v!r} is not a number")
    if v > VERSION:
        raise InputError(f"task library {file} was written by a newer lfd-daemon (version {v}; "
                         f"this one reads {VERSION})")
    if v < VERSION:
        raise InputError(f"task library {file} has version {v}, older than any this "
                         f"lfd-daemon reads ({VERSION}); teach it again")
    try:
        return _from_dict(doc, lib, path, name)
    except InputError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as e:
        raise InputError(f"task library {file} is malformed: {type(e).__name__}: {e}") from None


def _array(z: Mapping[str, np.ndarray], key: str, shape: tuple[int | None, ...],
           what: str) -> np.ndarray:
    a = np.asarray(z[key])
    if a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape,
                                                                          strict=True)):
        raise ValueError(f"{what}: {key} has shape {a.shape}, expected {shape}")
    return a


def _from_dict(doc: dict[str, Any], lib: dict[str, Any], path: Path, name: str) -> TaskLibrary:
    params = params_from_dict(doc["dmp"], doc["segment_limits"])
    T = np.array(doc["T_base_camera"], dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("T_base_camera is not a finite 4x4 matrix")
    out = TaskLibrary(path, name, params, T, GateBounds(**lib["gate"]),
                      next_id=int(lib["next_id"]))
    nw = params.n_weights
    for d in lib["entries"]:
        eid = int(d["id"])
        if d["file"] != _file(eid) or not 0 <= eid < out.next_id:
            raise ValueError(f"entry {eid}: file {d['file']!r} or id out of range")
        status = d["status"]
        if status not in ("absorbed", "held", "accepted"):
            raise ValueError(f"entry {eid}: status {status!r}")
        try:
            with np.load(path / d["file"]) as z:
                arrays = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as e:
            raise InputError(f"cannot read demonstration {path / d['file']}: {e}") from None
        what = f"{path / d['file']}"
        segments, stats = {}, {}
        for label in d["labels"]:
            if label not in DMP_SKILLS:
                raise ValueError(f"entry {eid}: unknown skill {label!r}")
            t = _array(arrays, f"{label}_t_s", (None,), what).astype(float)
            m = len(t)
            turned = {k: _array(arrays, f"{label}_{k}", (m, d), what).astype(float)
                      for k, d in (("quat", 4), ("angvel", 3)) if f"{label}_{k}" in arrays}
            segments[label] = Demo(label, t, *(
                _array(arrays, f"{label}_{k}", (m, 3), what).astype(float)
                for k in ("pos", "vel", "acc")), **turned)
            # an entry written before the orientation: the hand turned by nothing
            bq = (_array(arrays, f"{label}_bq", (nw, 3), what).astype(float)
                  if f"{label}_bq" in arrays else np.zeros((nw, 3)))
            stats[label] = (_array(arrays, f"{label}_A", (nw, nw), what).astype(float),
                            _array(arrays, f"{label}_b", (nw, 3), what).astype(float), bq)
            if not all(np.all(np.isfinite(a)) for a in (t, *stats[label], *turned.values())):
                raise ValueError(f"{what}: {label} holds non-finite numbers")
        ft = _array(arrays, "frame_t", (None,), what).astype(float)
        n = len(ft)
        frames = Frames(ft, _array(arrays, "frame_pos", (n, 3), what).astype(float),
                        _array(arrays, "frame_vel", (n, 3), what).astype(float),
                        _array(arrays, "frame_valid", (n,), what).astype(bool))
        src = d["source"]
        source = None if src is None else Source(
            str(src["spec"]), float(src["t_start"]), float(src["t_end"]),
            int(src["first_frame"]), int(src["last_frame"]))
        if source is not None and source.last_frame - source.first_frame + 1 != len(ft):
            raise ValueError(f"entry {eid}: frames {source.first_frame}-{source.last_frame} "
                             f"for {len(ft)} rows")
        spans = {str(k): (float(v[0]), float(v[1])) for k, v in d["spans"].items()}
        cycle = Cycle(str(d["session"]), int(d["cycle"]), segments, spans, frames, source)
        quality = {str(k): Quality(**q) for k, q in d["quality"].items()}
        out.entries.append(Entry(eid, cycle, stats, quality, status, str(d["reason"])))
        out._written.add(eid)
    if len({e.id for e in out.entries}) != len(out.entries):
        raise ValueError("two entries share an id")
    return out
