"""A task library fed from a session's stream (what `process --task` / `run --task` call).

The session hands over every filtered hand state and every segment as the segmenter emits it;
at each release the finished cycle goes through the gate into the library, which is saved at
once. States are kept only since the last release (a reach starts there at the earliest).
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config, expand
from lfd_daemon.errors import InputError
from lfd_daemon.library.library import (
    Entry,
    Source,
    TaskLibrary,
    cycle_of_segments,
    frames_of_states,
)
from lfd_daemon.library.quality import GateBounds
from lfd_daemon.messages import HandState, Notice, NoticeKind, Segment
from lfd_daemon.skills import TaskModel

UNDO = "undo"  # the keyword event (voice.keywords) that drops the cycle just taught


def open_library(cfg: Config, name: str, root: Path | None) -> TaskLibrary:
    """Task `name`'s library under `root` (default <paths.data_dir>/tasks) for a session to
    teach, created with the configured DMP constants and calibration when it is new."""
    root = expand(cfg.paths.data_dir) / "tasks" if root is None else root
    create = TaskModel.from_config(cfg.skills, np.asarray(cfg.calibration.T_base_camera, float))
    return TaskLibrary.open(root, name, create=create, bounds=GateBounds.from_config(cfg.skills))


class LibraryFeed:
    """`source_spec`: the recording the session reads (or writes), so that export finds the
    colour frames by their indices; None for a live camera that nothing records. A cycle
    whose frames are not consecutive (the daemon dropped some) is kept without its source."""

    def __init__(self, lib: TaskLibrary, session: str, T_base_cam: np.ndarray,
                 source_spec: str | None = None) -> None:
        self.lib, self.session, self.source_spec = lib, session, source_spec
        self.T = np.asarray(T_base_cam, dtype=float)
        self._states: deque[HandState] = deque()
        self._segments: list[Segment] = []
        self._t_release = -np.inf

    def on_state(self, s: HandState) -> None:
        self._states.append(s)

    def on_segment(self, seg: Segment) -> list[Notice]:
        """Collect; at a release, add the cycle and save. Notices say what happened."""
        self._segments.append(seg)
        if seg.label != "release":
            return []
        segments, self._segments = self._segments, []
        lo = min(s.t_start for s in segments)
        # the cycle's frames: from its first segment to the first frame at or after release
        states = [s for s in self._states if s.t >= lo]
        after = next((i for i, s in enumerate(states) if s.t >= seg.t_end), len(states) - 1)
        states = states[: after + 1]
        self._t_release = seg.t_end
        while self._states and self._states[0].t < self._t_release:
            self._states.popleft()
        if not states:
            return [Notice(NoticeKind.LIBRARY_SKIPPED, seg.t_end, "cycle without hand states")]
        first, last = states[0].index, states[-1].index
        # a live run that dropped frames has no row per source frame: export cannot pair them
        source = None if self.source_spec is None or last - first + 1 != len(states) else \
            Source(self.source_spec, lo, seg.t_end, first, last)
        cycle, notices = cycle_of_segments(self.session, segments,
                                           frames_of_states(states, self.T), self.T,
                                           self.lib.task(), source)
        if not cycle.segments:
            return [*notices, Notice(NoticeKind.LIBRARY_SKIPPED, seg.t_end,
                                     f"cycle {cycle.cycle}: nothing to learn from")]
        entry = self.lib.add_cycle(cycle)
        self.lib.save()
        return [*notices, _notice(entry, seg.t_end, self.lib.name)]

    def undo(self, t: float) -> Notice:
        """The spoken "undo": drop the demonstration added last, and save (an empty library
        is a notice: a word heard by mistake must not end the session)."""
        try:
            entry = self.lib.undo()
        except InputError as e:
            return Notice(NoticeKind.LIBRARY_SKIPPED, t, f"undo: {e}")
        self.lib.save()
        return Notice(NoticeKind.LIBRARY_UNDONE, t,
                      f"{self.lib.name}: removed demonstration {entry.id}")


def _notice(e: Entry, t: float, name: str) -> Notice:
    if e.status == "held":
        return Notice(NoticeKind.LIBRARY_HELD, t,
                      f"{name}: demonstration {e.id} held back: {e.reason}")
    return Notice(NoticeKind.LIBRARY_ABSORBED, t, f"{name}: absorbed demonstration {e.id}")
