"""The learning half of a session: hand states and keyword events → segments → skills.

The segmenter is pure; this streams what it emits into the run files (`segments.json`
rewritten atomically per segment, `skills.json` saved after every release), logs it, and feeds
each finished continuous segment to its skill.
"""

from __future__ import annotations

import logging
from collections import Counter
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.contracts import SkillFigures
from lfd_daemon.files import atomic_write_json
from lfd_daemon.messages import HandState, Notice, NoticeKind, Segment, VoiceEvent
from lfd_daemon.segmentation import OnlineSegmenter
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.session.ports import Logger
from lfd_daemon.skills import TaskModel
from lfd_daemon.skills.store import save_task

log = logging.getLogger(__name__)


def _finite_or_none(x: float | None) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


class TaskLearner:
    def __init__(self, cfg: Config, out: Path, logger: Logger, T_base_cam: np.ndarray) -> None:
        self.out, self.logger = out, logger
        self.T = np.asarray(T_base_cam, dtype=float)
        self.segmenter = OnlineSegmenter(cfg.segmentation, fusion=cfg.voice.fusion == "motion")
        self.task = TaskModel.from_config(cfg.skills, self.T)
        self.segments: list[Segment] = []
        self.notices: list[Notice] = []
        self._saved = False

    def on_state(self, state: HandState) -> None:
        self._handle(self.segmenter.on_state(state))

    def on_voice(self, ev: VoiceEvent) -> None:
        self._handle(self.segmenter.on_voice(ev))

    def _handle(self, outputs: list[Segment | Notice]) -> None:
        for o in outputs:
            if isinstance(o, Notice):
                self._notice(o)
                continue
            self.segments.append(o)
            self.logger.log_segment(o)
            atomic_write_json(self.out / "segments.json",
                              [segment_record(s) for s in self.segments])
            for n in self.task.absorb([o], self.T):
                self._notice(n)
            if o.label == "release" and any(s.count for s in self.task.skills.values()):
                save_task(self.task, self.out / "skills.json")
                self._saved = True

    def _notice(self, n: Notice) -> None:
        self.notices.append(n)
        level = logging.INFO if n.kind == NoticeKind.SKILL_UPDATED else logging.WARNING
        log.log(level, "%s at t=%.3f s: %s", n.kind, n.t, n.message)

    def finish(self) -> None:
        """End of the run: the last segments, the skills file, rollouts logged."""
        self._handle(self.segmenter.finish())
        if not self.segments:
            atomic_write_json(self.out / "segments.json", [])
        if self.task.reproduction_rmse() and not self._saved:
            save_task(self.task, self.out / "skills.json")
        self._log_rollouts()

    def segment_counts(self) -> dict[str, int]:
        return dict(Counter(s.label for s in self.segments))

    def skill_figures(self) -> dict[str, SkillFigures]:
        rmse = self.task.reproduction_rmse()
        return {name: SkillFigures(s.count, _finite_or_none(rmse.get(name)))
                for name, s in self.task.skills.items() if s.count}

    def notice_counts(self) -> dict[str, int]:
        return dict(Counter(str(n.kind) for n in self.notices
                            if n.kind != NoticeKind.SKILL_UPDATED))

    def _log_rollouts(self) -> None:
        """Each skill reproduced at its latest demonstration, beside that demonstration."""
        for name, skill in self.task.skills.items():
            if not skill.count:
                continue
            r = skill.records[-1]
            demo = next((d.segments[name] for d in self.task.demos
                         if d.index == r.demo and name in d.segments), None)
            gv = r.goal_velocity if skill.variant == "goal_velocity" else None
            ro = skill.rollout(r.start, r.goal, r.duration_s, r.start_velocity, gv)
            seg = next((s for s in reversed(self.segments) if s.label == name), None)
            t0 = seg.t_start if seg is not None else 0.0
            self.logger.log_rollout(name, t0, ro.t_s + t0, ro.pos,
                                    None if demo is None else demo.pos)
