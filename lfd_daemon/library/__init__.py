"""The task library: demonstrations kept across sessions, curated, gated and exported."""

from lfd_daemon.library.library import (
    Cycle,
    Entry,
    Frames,
    Source,
    TaskLibrary,
    cycle_of_segments,
    frames_of_states,
)
from lfd_daemon.library.quality import GateBounds, Quality

__all__ = ["Cycle", "Entry", "Frames", "GateBounds", "Quality", "Source", "TaskLibrary",
           "cycle_of_segments", "frames_of_states"]
