"""The task model: the ordered skills of a demonstration, absorbing segments as they come.
(Saved and loaded by `skills.store`, which imports this module, never the other way.)

reach, move and position are DMPs (move with a goal velocity); grasp and release are gripper
events, counted. Each demonstration (one cycle of the segmenter) keeps its resampled segments,
so a later step can reject or replay it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from lfd_daemon.config import SkillsConfig
from lfd_daemon.messages import MTM_LABELS, Notice, NoticeKind, Segment
from lfd_daemon.skills._learn import DmpParams
from lfd_daemon.skills._resample import Demo, SegmentRejected, demo_from_segment
from lfd_daemon.skills._transform import Variant
from lfd_daemon.skills.skill import Skill

DMP_SKILLS: dict[str, Variant] = {"reach": "goal", "move": "goal_velocity", "position": "goal"}
GRIPPER_SKILLS = {"grasp": "close", "release": "open"}


@dataclass(eq=False)
class Demonstration:
    index: int
    cycle: int
    segments: dict[str, Demo] = field(default_factory=dict)


@dataclass(eq=False)
class TaskModel:
    params: DmpParams = field(default_factory=DmpParams)
    T_base_cam: np.ndarray = field(default_factory=lambda: np.eye(4))
    skills: dict[str, Skill] = field(init=False)
    gripper_counts: dict[str, int] = field(init=False)
    demos: list[Demonstration] = field(default_factory=list)
    _open: dict[int, Demonstration] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.skills = {n: Skill(n, v, self.params) for n, v in DMP_SKILLS.items()}
        self.gripper_counts = dict.fromkeys(GRIPPER_SKILLS, 0)

    @classmethod
    def from_config(cls, skills_cfg: SkillsConfig, T_base_cam: np.ndarray) -> TaskModel:
        """A fresh model from the configured skills section."""
        return cls(DmpParams.from_config(skills_cfg), np.asarray(T_base_cam, dtype=float))

    @property
    def order(self) -> tuple[str, ...]:
        return MTM_LABELS

    def absorb(self, segments: list[Segment], T_base_cam: np.ndarray) -> list[Notice]:
        """Learn from segments in W; rejected ones become notices, never errors."""
        self.T_base_cam = np.asarray(T_base_cam, dtype=float)
        notices: list[Notice] = []
        for seg in segments:
            if seg.discrete:
                self.gripper_counts[seg.label] += 1
                continue
            try:
                demo = demo_from_segment(
                    seg, self.T_base_cam, self.params.n_samples, self.params.min_duration_s,
                    self.params.min_samples,
                )
            except SegmentRejected as e:
                notices.append(Notice(NoticeKind.SKILL_REJECTED, seg.t_end, str(e)))
                continue
            record = self._demonstration(seg.cycle, seg.label)
            record.segments[seg.label] = demo
            skill = self.skills[seg.label]
            skill.absorb(demo, record.index)
            notices.append(Notice(NoticeKind.SKILL_UPDATED, seg.t_end,
                                  f"{seg.label}: absorbed demonstration {record.index}, "
                                  f"{skill.count} in total"))
        return notices

    def _demonstration(self, cycle: int, label: str) -> Demonstration:
        """The open demonstration of this cycle, or a new one (also when the label repeats)."""
        record = self._open.get(cycle)
        if record is None or label in record.segments:
            record = Demonstration(len(self.demos), cycle)
            self.demos.append(record)
            self._open[cycle] = record
        return record

    def reset(self, name: str) -> None:
        """Forget what a skill learned; the stored demonstrations stay for a replay."""
        if name in self.skills:
            self.skills[name].reset()
        elif name in self.gripper_counts:
            self.gripper_counts[name] = 0
        else:
            raise KeyError(name)

    def reproduction_rmse(self) -> dict[str, float]:
        """Per DMP skill that learned something, the RMS reproduction error (m)."""
        out = {}
        for name, skill in self.skills.items():
            if skill.count:
                demos = {d.index: d.segments[name] for d in self.demos if name in d.segments}
                out[name] = skill.reproduction_rmse(demos)
        return out


def learn_task(
    segments: Iterable[Segment], T_base_camera: np.ndarray, skills_cfg: object | None = None
) -> tuple[TaskModel, list[Notice]]:
    """A task model learned from a whole run's segments (C frame, as the segmenter emits
    them), with the notices of what was absorbed or rejected. `skills_cfg` is a
    `config.SkillsConfig`; None means the defaults. (`process` and `run` absorb segments
    one at a time through `TaskModel.absorb` instead, as they are emitted.)"""
    T = np.asarray(T_base_camera, dtype=float)
    task = TaskModel(T_base_cam=T) if skills_cfg is None else TaskModel.from_config(skills_cfg, T)
    return task, task.absorb(list(segments), T)
