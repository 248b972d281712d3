"""The status panel: what the session is doing, as one Markdown `TextDocument` at `status`.

`status_markdown` is pure (a frozen `SessionStatus` in, text out); `StatusLog` logs it when it
changes: at once when anything but the rates changed, else (fps, latency, gripper width,
tracking error) at most once per `rate_period_s`, so the document costs a few kB a minute.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable
from dataclasses import dataclass

import rerun as rr

from lfd_daemon.logging_rerun import paths
from lfd_daemon.skills import TaskModel


@dataclass(frozen=True)
class SkillStatus:
    name: str
    demos: int  # demonstrations absorbed
    verdict: str = ""  # the last quality verdict, if any


@dataclass(frozen=True)
class RobotStatus:
    """None: not known to the caller (shown as "—")."""

    armed: bool | None = None  # the sim answers and takes targets (not disarmed)
    holding: bool | None = None  # the sim holds its pose (no target stream)
    following: bool | None = None  # the arm follows the hand or a plan
    deadman: bool | None = None  # the deadman tripped: targets stopped arriving in time
    gripper_width_m: float | None = None
    tracking_error_m: float | None = None
    other_stream: bool = False  # the robot follows another daemon's targets, not ours
    disarmed: bool = False  # an operator stopped it: it drops every target until armed
    waiting_for_pause: bool = False  # armed again: it takes targets once they pause


@dataclass(frozen=True)
class SessionStatus:
    mode: str  # process / learn / teleop / both / execute
    segment_open: str | None = None  # label of the segment in progress
    last_segment: str | None = None  # label of the last segment emitted
    last_keyword: str | None = None
    keyword_source: str | None = None  # the engine that heard it (vosk, transcript, motion…)
    keyword_t: float | None = None  # s, run clock
    unheard_cycles: int = 0  # cycles the hand showed with neither word heard
    skills: tuple[SkillStatus, ...] = ()
    robot: RobotStatus | None = None
    phase: str | None = None  # execute: the plan's phase
    fps: float | None = None
    latency_p95_ms: float | None = None
    drops: int = 0


def _yes(b: bool | None) -> str:
    return "—" if b is None else "**yes**" if b else "no"


def skill_statuses(task: TaskModel) -> tuple[SkillStatus, ...]:
    """Each skill of a task in MTM order with how many demonstrations it absorbed."""
    out = []
    for name in task.order:
        if name in task.skills:
            out.append(SkillStatus(name, len(task.skills[name].records)))
        else:
            out.append(SkillStatus(name, task.gripper_counts.get(name, 0)))
    return tuple(out)


def status_markdown(s: SessionStatus) -> str:
    """The status as Markdown: a heading, then short sections that are present only when the
    run has them (an execute run has no keywords, a process run no robot)."""
    lines = [f"## {s.mode}"]
    if s.phase is not None:
        lines.append(f"**phase:** {s.phase}")
    if s.mode != "execute":
        lines.append(f"**segment open:** {s.segment_open or '—'} · "
                     f"**last segment:** {s.last_segment or '—'}")
        if s.last_keyword is None:
            lines.append("**last keyword:** —")
        else:
            at = "" if s.keyword_t is None else f" at {s.keyword_t:.2f} s"
            lines.append(f"**last keyword:** {s.last_keyword} ({s.keyword_source or '?'}){at}")
        if s.unheard_cycles:
            lines.append(f"**cycles not heard: {s.unheard_cycles}** (neither word; not "
                         f"learned: say grasp and release again)")
    if s.robot is not None:
        r = s.robot
        lines += ["", f"**robot:** armed {_yes(r.armed)} · holding pose {_yes(r.holding)} · "
                  f"following {_yes(r.following)} · deadman {_yes(r.deadman)}"]
        if r.disarmed:
            lines.append("**disarmed: it drops every target until `lfd-daemon robot arm`**")
        if r.waiting_for_pause:
            lines.append("**armed again: it takes our targets once they pause (take the hand "
                         "out of view and back)**")
        if r.other_stream:
            lines.append("**it follows another stream of targets; ours are dropped**")
        if r.gripper_width_m is not None:  # the sim's fingers may press a little past 0
            lines.append(f"gripper {max(r.gripper_width_m, 0.0) * 1e3:.0f} mm")
        if r.tracking_error_m is not None:
            lines.append(f"tracking error {r.tracking_error_m * 1e3:.0f} mm")
    rates = []
    if s.fps is not None:
        rates.append(f"{s.fps:.0f} fps")
    if s.latency_p95_ms is not None:
        rates.append(f"latency p95 {s.latency_p95_ms:.0f} ms")
    rates.append(f"drops {s.drops}")
    lines += ["", " · ".join(rates)]
    # last: the table grows with the task, and the panel cuts off what does not fit
    if s.skills:
        lines += ["", "| skill | demos | verdict |", "| --- | ---: | --- |"]
        lines += [f"| {k.name} | {k.demos} | {k.verdict or '—'} |" for k in s.skills]
    elif s.mode != "execute":
        lines += ["", "**skills:** none yet"]
    return "  \n".join(lines) + "\n"


class StatusLog:
    """The session's current `SessionStatus`, logged at `paths.STATUS` on the `time` timeline
    when its text changes (see module docstring). Thread-safe: `set` may come from any stage."""

    def __init__(self, rec: rr.RecordingStream, status: SessionStatus,
                 rate_period_s: float = 1.0,
                 frame_at: Callable[[float], int] | None = None) -> None:
        self.rec = rec
        # a session's frame at run time t: a document set from another thread carries that
        # thread's last `frame` (Rerun's timelines are per thread), which showed an older
        # state on the frame timeline after a newer one
        self.frame_at = frame_at
        self.status = status
        self.rate_period_s = rate_period_s
        self._lock = threading.Lock()
        self._key: SessionStatus | None = None
        self._text = ""
        # `_t_logged`: the run time the last document was set at, the rate limit counts from
        # it; `_t_newest`: the latest run time one was placed at. They differ after a late
        # document (a keyword found at a segment's start): the next rates are due a period
        # after its own time, not after where it was placed
        self._t_logged = -float("inf")
        self._t_newest = -float("inf")
        self.logged = 0

    def set(self, t: float, **changes: object) -> bool:
        """Change some fields at run time `t`; True if the document was logged."""
        with self._lock:
            s = self.status = dataclasses.replace(self.status, **changes)
            key = dataclasses.replace(
                s, fps=None, latency_p95_ms=None, robot=None if s.robot is None else
                dataclasses.replace(s.robot, gripper_width_m=None, tracking_error_m=None))
            text = status_markdown(s)
            if text == self._text or (key == self._key
                                      and t - self._t_logged < self.rate_period_s):
                return False
            self._key, self._text, self._t_logged = key, text, t
            # never placed before the newest document: the panel says what the session knows
            # when it learns it (a keyword heard late, a segment found at the release), and a
            # document in the past would show after later ones holding the old state, or
            # show a state before it happened (the text carries each event's own time)
            at = self._t_newest = max(t, self._t_newest)
            if self.frame_at is not None:
                self.rec.set_time("frame", sequence=self.frame_at(at))
            self.rec.set_time("time", duration=at)
            self.rec.log(paths.STATUS, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
            self.logged += 1
            return True
