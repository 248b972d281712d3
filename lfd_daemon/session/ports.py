"""What a session needs from its shell, as protocols: the Rerun logger and the Zenoh node are
handed in, so the core stays pure (and a test can give it a recorder)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from lfd_daemon.contracts import EventKind
from lfd_daemon.messages import Frame, HandObservation, HandState, Notice, Segment, VoiceEvent
from lfd_daemon.skills import TaskModel


class Logger(Protocol):
    """`logging_rerun.logger.RunLogger`."""

    def log_frame(self, frame: Frame, obs: HandObservation, state: HandState,
                  raw_tip: np.ndarray, hand_quat_wxyz: np.ndarray | None = None) -> None: ...

    def log_voice(self, ev: VoiceEvent) -> None: ...

    def log_segment(self, seg: Segment) -> None: ...

    def log_notice(self, n: Notice) -> None: ...

    def log_skills(self, t: float, task: TaskModel) -> None: ...


class Publisher(Protocol):
    """`daemon.node.DaemonNode`: events and the skills queryable."""

    def event(self, kind: EventKind, record: dict[str, Any]) -> None: ...

    def set_skills(self, skills: dict[str, Any]) -> None: ...
