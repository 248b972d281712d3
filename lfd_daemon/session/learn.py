"""The learning half of a session: hand states and keyword events → segments → skills.

The segmenter is pure; this streams what it emits into the run files (`segments.json`
rewritten atomically per segment, `skills.json` saved after every release), logs it, and feeds
each finished continuous segment to its skill, with the filtered hand orientation at its
samples' times attached (the segmenter cuts on positions only).
"""

from __future__ import annotations

import dataclasses
import logging
from collections import Counter
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.contracts import SkillFigures
from lfd_daemon.files import atomic_write_json
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import HandState, Notice, NoticeKind, Segment, VoiceEvent
from lfd_daemon.segmentation import OnlineSegmenter
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.session.ports import Logger
from lfd_daemon.skills import TaskModel
from lfd_daemon.skills.store import save_task

log = logging.getLogger(__name__)


def _finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


_INFO = (NoticeKind.SKILL_UPDATED, NoticeKind.LIBRARY_ABSORBED)
HISTORY_MAX = 12_000  # orientation samples kept: 2 min at 100 fps, the longest segment


class OrientationHistory:
    """The hand orientation per frame since the last segment ended, looked up by frame time."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.rows: list[np.ndarray] = []  # (7,) quat, angvel in C; NaN: no track

    def add(self, t: float, rot: RotationOutput) -> None:
        if len(self.t) >= HISTORY_MAX:
            del self.t[: HISTORY_MAX // 2], self.rows[: HISTORY_MAX // 2]
        self.t.append(t)
        self.rows.append(np.concatenate([rot.quat_wxyz, rot.angvel_radps]))

    def attach(self, seg: Segment) -> Segment:
        """`seg` with the orientation at its sample times (NaN rows where none was kept)."""
        if seg.t_s is None or not self.t:
            return seg
        t, ts = np.asarray(self.t), np.asarray(seg.t_s)
        j = np.searchsorted(t, ts)
        lo, hi = np.clip(j - 1, 0, len(t) - 1), np.clip(j, 0, len(t) - 1)
        i = np.where(np.abs(t[lo] - ts) <= np.abs(t[hi] - ts), lo, hi)
        rows = np.asarray(self.rows)[i]
        rows[np.abs(t[i] - ts) > 1e-6] = np.nan  # not a frame time
        return dataclasses.replace(seg, quat=rows[:, :4], angvel=rows[:, 4:])

    def drop_before(self, t_end: float) -> None:
        k = int(np.searchsorted(np.asarray(self.t), t_end))
        del self.t[:k], self.rows[:k]


class TaskLearner:
    def __init__(self, cfg: Config, out: Path, logger: Logger, T_base_cam: np.ndarray) -> None:
        self.out, self.logger = out, logger
        self.T = np.asarray(T_base_cam, dtype=float)
        self.segmenter = OnlineSegmenter(cfg.segmentation, fusion=cfg.voice.fusion == "motion")
        self.task = TaskModel.from_config(cfg.skills, self.T)
        self.segments: list[Segment] = []
        self.notices: list[Notice] = []
        self._saved = False
        self._skills_changed = False  # since the skills view was last logged
        self.history = OrientationHistory()

    def on_state(self, state: HandState, rot: RotationOutput | None = None) -> None:
        """`rot`: the hand orientation of the same frame (None: not tracked)."""
        if rot is not None:
            self.history.add(state.t, rot)
        self._handle(self.segmenter.on_state(state))

    def on_voice(self, ev: VoiceEvent) -> None:
        self._handle(self.segmenter.on_voice(ev))

    def _handle(self, outputs: list[Segment | Notice]) -> None:
        new = [o for o in outputs if isinstance(o, Segment)]
        if new:  # once for all (a release brings three)
            atomic_write_json(self.out / "segments.json",
                              [segment_record(s) for s in self.segments + new])
        for o in outputs:
            if isinstance(o, Notice):
                self.notice(o)
                continue
            o = self.history.attach(o)
            self.segments.append(o)
            self.logger.log_segment(o)
            notices = self.task.absorb([o], self.T)
            for n in notices:
                self.notice(n)
            self._skills_changed |= o.discrete or any(
                n.kind == NoticeKind.SKILL_UPDATED for n in notices)
            if not o.discrete:
                self.history.drop_before(o.t_end)
            if o.label == "release":
                self._log_skills(o.t_end)
            if o.label == "release" and any(s.count for s in self.task.skills.values()):
                save_task(self.task, self.out / "skills.json")
                self._saved = True

    def notice(self, n: Notice) -> None:
        """Kept for the summary's counts and logged (also the task library's notices)."""
        self.notices.append(n)
        level = logging.INFO if n.kind in _INFO else logging.WARNING
        log.log(level, "%s at t=%.3f s: %s", n.kind, n.t, n.message)
        self.logger.log_notice(n)

    def finish(self) -> None:
        """End of the run: the last segments and the skills file."""
        self._handle(self.segmenter.finish())
        if not self.segments:
            atomic_write_json(self.out / "segments.json", [])
        if self.task.reproduction_rmse() and not self._saved:
            save_task(self.task, self.out / "skills.json")
        if self.segments:
            self._log_skills(self.segments[-1].t_end)

    def _log_skills(self, t: float) -> None:
        """The skills view and counts after each demonstration (its release) and at the end;
        not per segment: every skill's rollouts are recomputed, ~10 ms on the loop."""
        if self._skills_changed:
            self.logger.log_skills(t, self.task)
            self._skills_changed = False

    def segment_counts(self) -> dict[str, int]:
        return dict(Counter(s.label for s in self.segments))

    def skill_figures(self) -> dict[str, SkillFigures]:
        rmse = self.task.reproduction_rmse()
        return {name: SkillFigures(s.count, _finite_or_none(rmse.get(name)))
                for name, s in self.task.skills.items() if s.count}

    def notice_counts(self) -> dict[str, int]:
        return dict(Counter(str(n.kind) for n in self.notices
                            if n.kind != NoticeKind.SKILL_UPDATED))
