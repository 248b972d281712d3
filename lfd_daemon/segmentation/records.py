"""`segments.json` rows (DESIGN.md, Run files): continuous motions with start and end, discrete
ones with their time."""

from __future__ import annotations

from typing import Any

from lfd_daemon.messages import Segment


def segment_record(seg: Segment) -> dict[str, Any]:
    if seg.discrete:
        return {"label": seg.label, "t": seg.t_start, "cycle": seg.cycle}
    return {"label": seg.label, "t_start": seg.t_start, "t_end": seg.t_end, "cycle": seg.cycle}
