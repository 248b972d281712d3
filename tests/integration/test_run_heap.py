"""`run` freezes what its startup allocated (lfd_daemon/heap.py), so a full garbage collection
during the session walks only the session's own objects: a pause with the GIL held that
every thread waits out. The real daemon shell on the demo recording, paced in real time,
with one full collection forced at a frame."""

from __future__ import annotations

import asyncio
import dataclasses
import gc
import time

from lfd_daemon.config import load_config
from lfd_daemon.daemon.live import LiveRun, RunOptions
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.session import Session, Tracked
from lfd_daemon.transport.keys import Keys

from .daemon_run import DEMO, write_config

FORCED_AT_FRAME = 40


def _full_collection_s() -> float:
    t0 = time.perf_counter()
    gc.collect()
    return time.perf_counter() - t0


def test_a_full_collection_during_run_walks_only_the_session(tmp_path, monkeypatch, figures):
    during: list[float] = []
    track = Session.track_frame

    def collecting_track(self: Session, *args: object) -> Tracked:
        if args[0].index == FORCED_AT_FRAME:  # type: ignore[attr-defined]
            during.append(_full_collection_s())
        return track(self, *args)

    monkeypatch.setattr(Session, "track_frame", collecting_track)
    cfg = load_config(write_config(tmp_path, free_tcp_endpoint()))
    cfg = dataclasses.replace(cfg, paths=dataclasses.replace(cfg.paths,
                                                             runs_dir=str(tmp_path / "runs")))
    lr = LiveRun(cfg, RunOptions(str(DEMO), mode="learn"), Keys(cfg.zenoh.prefix,
                                                               cfg.zenoh.robot))
    gc.unfreeze()  # what earlier tests froze walks again, as in a fresh process
    try:
        summary = asyncio.run(lr.main(None))
        assert summary is not None and summary.frames > FORCED_AT_FRAME
        assert gc.isenabled()
        frozen = gc.get_freeze_count()
    finally:
        gc.unfreeze()
    whole = min(_full_collection_s() for _ in range(3))  # the same heap, nothing frozen
    figures.record("run: a full garbage collection during the session", 1e3 * during[0], "ms",
                   f"< 1/4 of the whole heap's {1e3 * whole:.1f} ms")
    figures.record("run: objects frozen at the end of startup", frozen, "objects")
    assert frozen > 10_000
    assert during[0] < whole / 4
