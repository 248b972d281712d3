"""The learning half of a run: hand states and keyword events → segments → skills.

The segmenter is pure; this shell streams what it emits into the run files (`voice.jsonl` a
line per event, `segments.json` rewritten atomically per segment, `skills.json` saved after
every release, as the live daemon does), logs it to Rerun, and feeds each finished
continuous segment to its skill.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.files import atomic_write_json
from lfd_daemon.logging_rerun.logger import RunLogger
from lfd_daemon.messages import HandState, Notice, Segment, VoiceEvent
from lfd_daemon.segmentation import OnlineSegmenter
from lfd_daemon.segmentation.records import segment_record
from lfd_daemon.skills import TaskModel
from lfd_daemon.skills.rerun_log import log_rollout

log = logging.getLogger(__name__)


def _finite_or_none(x: float | None) -> float | None:
    return x if x is not None and np.isfinite(x) else None


class TaskLearner:
    def __init__(self, cfg: Config, out: Path, logger: RunLogger, T_base_cam: np.ndarray) -> None:
        self.out, self.logger = out, logger
        self.T = np.asarray(T_base_cam, dtype=float)
        self.segmenter = OnlineSegmenter(cfg.segmentation)
        self.task = TaskModel.from_config(cfg.skills, self.T)
        self.segments: list[Segment] = []
        self.notices: list[Notice] = []
        self.events: list[VoiceEvent] = []
        self._voice = open(out / "voice.jsonl", "w", buffering=1)  # noqa: SIM115 - closed in finish
        self._saved = False

    def on_state(self, state: HandState) -> None:
        self._handle(self.segmenter.on_state(state))

    def on_voice(self, ev: VoiceEvent) -> None:
        self.events.append(ev)
        self._voice.write(json.dumps({"word": ev.word, "t_start": ev.t_start, "t_end": ev.t_end,
                                      "t": ev.t, "conf": ev.conf, "engine": ev.engine}) + "\n")
        self.logger.log_voice(ev)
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
                self.task.save(self.out / "skills.json")
                self._saved = True

    def _notice(self, n: Notice) -> None:
        self.notices.append(n)
        level = logging.INFO if n.kind == "skill-updated" else logging.WARNING
        log.log(level, "%s at t=%.3f s: %s", n.kind, n.t, n.message)

    def finish(self) -> dict[str, Any]:
        """End of the run: the last segments, the skills file, rollouts in Rerun; a summary."""
        self._handle(self.segmenter.finish())
        self.close()
        if not self.segments:
            atomic_write_json(self.out / "segments.json", [])
        rmse = self.task.reproduction_rmse()
        if rmse and not self._saved:
            self.task.save(self.out / "skills.json")
        self._log_rollouts()
        kinds = Counter(n.kind for n in self.notices if n.kind != "skill-updated")
        return {
            "voice_events": len(self.events),
            "segments": dict(Counter(s.label for s in self.segments)),
            "skills": {name: {"demonstrations": s.count,
                              "reproduction_rmse_m": _finite_or_none(rmse.get(name))}
                       for name, s in self.task.skills.items() if s.count},
            "notices": dict(kinds),
        }

    def close(self) -> None:
        """Close voice.jsonl (also when the run ends in an error); safe to call twice."""
        self._voice.close()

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
            self.logger.at(t0)
            log_rollout(self.logger.rec, name, ro.t_s + t0, ro.pos,
                        None if demo is None else demo.pos)
