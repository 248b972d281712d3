"""`segments.json` rows (DESIGN.md, Run files): continuous motions with start and end, discrete
ones with their time; a grasp or release completed from the motion carries `"source": "motion"`,
one heard far from any slow-down `"flagged": true` (absent otherwise, so older files read the
same)."""

from __future__ import annotations

from typing import Any

from lfd_daemon.messages import Segment


def segment_record(seg: Segment) -> dict[str, Any]:
    if seg.discrete:
        rec: dict[str, Any] = {"label": seg.label, "t": seg.t_start, "cycle": seg.cycle}
        if seg.source != "voice":
            rec["source"] = seg.source
        if seg.flagged:
            rec["flagged"] = True
        return rec
    return {"label": seg.label, "t_start": seg.t_start, "t_end": seg.t_end, "cycle": seg.cycle}
