"""The daemon's threaded parts alone: latest-wins slots, no backlog behind a slow detector,
errors handed over, session names, Rerun sink specs, landmarks spooled."""

from __future__ import annotations

import asyncio
import queue
import re
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from lfd_daemon.daemon.live import session_dir
from lfd_daemon.daemon.sinks import SinkSpec, parse_sink
from lfd_daemon.daemon.workers import (
    Detected,
    End,
    LatestSlot,
    LatestWorker,
    LoopSlot,
    OrderedWorker,
    Perception,
)
from lfd_daemon.errors import InputError
from lfd_daemon.messages import DEPTH_SOURCES, Frame, HandObservation, Intrinsics
from lfd_daemon.session.runfiles import LANDMARK_FIELDS, SpooledLandmarks

K = Intrinsics.from_fov(8, 6, 60.0)


def _frames(n: int, period_s: float, fail_at: int | None = None) -> Iterator[Frame]:
    for i in range(n):
        if i == fail_at:
            raise OSError("camera unplugged")
        time.sleep(period_s)
        yield Frame(i, i * period_s, np.zeros((6, 8, 3), np.uint8), "rgb", None, K)


class SlowDetector:
    def __init__(self, cost_s: float) -> None:
        self.cost_s = cost_s

    def detect(self, rgb: np.ndarray) -> list:
        time.sleep(self.cost_s)
        return []


class Started:
    """A Perception whose results and End go to a queue, as they would go to the loop."""

    def __init__(self, frames: Iterator[Frame], detector: SlowDetector) -> None:
        self.results: queue.Queue[Detected | End] = queue.Queue()
        self.p = Perception(frames, detector, self.results.put, self.results.put).start()

    def __getattr__(self, name: str):
        return getattr(self.p, name)


def _drain(p: Started, ages: list[float] | None = None) -> tuple[list[Detected], End]:
    """Everything up to the End; `ages` gets each frame's age when it was taken here."""
    out = []
    while True:
        item = p.results.get(timeout=10.0)
        if isinstance(item, End):
            return out, item
        if ages is not None:
            ages.append(time.monotonic() - item.t_recv)
        out.append(item)


def test_latest_slot_keeps_the_newest_and_counts_drops():
    s: LatestSlot[int] = LatestSlot()
    for i in range(5):
        s.put(i)
    assert s.get() == 4 and s.dropped == 4
    s.put(9)
    s.close()
    assert s.get() == 9 and s.get() is None


def test_a_deeper_slot_keeps_the_newest_in_order_and_drops_the_oldest():
    s: LatestSlot[int] = LatestSlot(depth=3)
    for i in range(5):
        s.put(i)
    s.close()
    assert [s.get(), s.get(), s.get(), s.get()] == [2, 3, 4, None] and s.dropped == 2


def test_latest_slot_get_waits_for_a_put():
    s: LatestSlot[int] = LatestSlot()
    threading.Timer(0.05, s.put, (7,)).start()
    assert s.get() == 7


def test_slow_detector_drops_frames_instead_of_lagging(figures):
    # a 100 fps camera and a 30 ms detector: most frames are dropped, none waits
    p = Started(_frames(100, 0.01), SlowDetector(0.03))
    ages: list[float] = []
    got, end = _drain(p, ages)
    p.stop()
    assert end.error is None
    assert p.frames_read == 100
    assert len(got) + p.dropped == 100
    assert 15 <= len(got) <= 45
    assert np.median(ages) < 0.06  # about one detection, not a growing queue
    # every frame handed over was the newest one read: indices strictly increase
    idx = [d.frame.index for d in got]
    assert idx == sorted(set(idx)) and idx[-1] >= 95
    figures.record("run_parts_frames_dropped", p.dropped, "of 100")
    figures.record("run_parts_frame_age_median", float(np.median(ages)) * 1e3, "ms", "< 60")


def test_fast_detector_drops_nothing():
    p = Started(_frames(30, 0.01), SlowDetector(0.0))
    got, end = _drain(p)
    p.stop()
    assert end.error is None and len(got) == 30 and p.dropped == 0


def test_reader_error_reaches_the_consumer():
    p = Started(_frames(10, 0.0, fail_at=4), SlowDetector(0.0))
    got, end = _drain(p)
    p.stop()
    assert isinstance(end.error, OSError) and "unplugged" in str(end.error)
    assert end.stage == "camera"
    assert len(got) <= 4


def test_stop_returns_promptly_while_frames_keep_coming():
    p = Started(_frames(10_000, 0.005), SlowDetector(0.02))
    time.sleep(0.2)
    t0 = time.monotonic()
    assert p.stop()  # both threads ended
    assert time.monotonic() - t0 < 1.0


def test_loop_slot_keeps_the_newest_then_the_end():
    async def go() -> list:
        s: LoopSlot[int] = LoopSlot()
        for i in range(3):
            s.put(i)
        s.end(End())
        s.end(End(OSError("later")))  # the first end stays
        got = [await s.get(), await s.get()]
        s2: LoopSlot[int] = LoopSlot()
        asyncio.get_running_loop().call_later(0.01, s2.put, 7)  # a get waits for a put
        return [*got, s.dropped, await s2.get()]

    a, end, dropped, waited = asyncio.run(go())
    assert a == 2 and isinstance(end, End) and end.error is None
    assert dropped == 2 and waited == 7


def test_session_dir_is_utc_stamped_and_unique(tmp_path):
    now = datetime(2026, 12, 15, 16, 30, 5, tzinfo=UTC)
    a, b = session_dir(tmp_path, now), session_dir(tmp_path, now)
    assert a.parent == tmp_path and a != b
    assert re.fullmatch(r"20261215T163005Z-[0-9a-f]{6}", a.name)
    assert isinstance(a, Path)


@pytest.mark.parametrize("spec, want", [
    (None, SinkSpec("save")), ("save", SinkSpec("save")), ("spawn", SinkSpec("spawn")),
    ("connect", SinkSpec("connect")),
    ("connect:rerun+http://127.0.0.1:9876/proxy",
     SinkSpec("connect", "rerun+http://127.0.0.1:9876/proxy")),
    ("serve", SinkSpec("serve")), ("serve:9877", SinkSpec("serve", "9877")),
    ("serve:0.0.0.0:9877", SinkSpec("serve", "0.0.0.0:9877")),
    ("serve:::1:9877", SinkSpec("serve", "::1:9877")),
])
def test_sink_specs(spec, want):
    assert parse_sink(spec) == want


@pytest.mark.parametrize("spec", ["file", "serve:0", "serve:abc", "spawn:1", "",
                                  "serve:localhost:9877", "serve:127.0.0.1:99999",
                                  "connect:notaurl", "connect:http://127.0.0.1:9876"])
def test_bad_sink_specs(spec):
    with pytest.raises(InputError):
        parse_sink(spec)


def test_a_bad_viewer_url_is_one_line_and_leaves_no_session(tmp_path, capsys, monkeypatch):
    """It was a RuntimeError traceback from rerun, after the session directory was made."""
    from lfd_daemon.cli import main

    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    rc = main(["run", "--source", "recordings/synth_demo", "--rerun", "connect:notaurl"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0] == ("lfd-daemon: error: --rerun connect:URL wants "
                      "rerun+http://HOST:PORT/proxy, got 'notaurl'")
    assert not (tmp_path / "runs").exists()


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp{,6} has them) in LISTEN state on `port`."""
    out = []
    for name in ("tcp", "tcp6"):
        for line in Path(f"/proc/net/{name}").read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A" and int(local.rsplit(":", 1)[1], 16) == port:
                out.append(local.rsplit(":", 1)[0])
    return out


def test_serve_binds_loopback_by_default(tmp_path):
    """`--rerun serve[:HOST:PORT]`: the server listens on 127.0.0.1 only (the SDK's own
    serve_grpc binds every interface), the live stream connects to it, and the server goes
    when the session's recording does."""
    import gc
    import socket

    from lfd_daemon.daemon import sinks
    from lfd_daemon.robot.process import free_tcp_endpoint

    port = int(free_tcp_endpoint().rsplit(":", 1)[1])
    rec = sinks.open_sinks(tmp_path / "run.rrd", SinkSpec("serve", str(port)))
    try:
        deadline = time.monotonic() + 10.0
        while not _listening(port) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _listening(port) == ["0100007F"]  # 127.0.0.1, nowhere else
        rec.log("probe", rr.Points3D([[0.0, 0.0, 0.0]]))
        rec.flush()
        with socket.create_connection(("127.0.0.1", port), timeout=2.0):
            pass
    finally:
        del rec
        gc.collect()
    deadline = time.monotonic() + 5.0
    while _listening(port) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _listening(port)
    assert (tmp_path / "run.rrd").stat().st_size > 0


def _observations(n: int) -> Iterator[HandObservation]:
    rng = np.random.default_rng(1)
    for i in range(n):
        seen = bool(i % 7)
        nan = np.full((21, 3), np.nan)
        yield HandObservation(
            i, i / 30.0, seen, rng.normal(size=(21, 2)) if seen else nan[:, :2],
            rng.normal(size=(21, 3)) if seen else nan, rng.normal(size=(21, 3)) if seen else nan,
            float(rng.random()), int(rng.integers(-1, 2)),
            DEPTH_SOURCES[i % 4] if seen else "none", np.ones(21))


@pytest.mark.parametrize("n", [0, 1, 250])
def test_spooled_landmarks_hold_every_frame(tmp_path, n):
    obs = list(_observations(n))
    quats = np.random.default_rng(n).normal(size=(n, 4))
    spool = SpooledLandmarks(tmp_path / ".spool")
    for o, q in zip(obs, quats, strict=True):
        spool.add(o, q)
    spool.save(tmp_path / "b.npz")
    assert not (tmp_path / ".spool").exists()
    want = {"t": [o.t for o in obs], "px": [o.px for o in obs], "xyz": [o.xyz for o in obs],
            "world": [o.world for o in obs], "detected": [o.detected for o in obs],
            "score": [o.score if o.detected else np.nan for o in obs],
            "handedness": [o.handedness for o in obs],
            "depth_source": [o.depth_source for o in obs], "hand_quat_raw": quats}
    b = np.load(tmp_path / "b.npz")
    assert sorted(b.files) == sorted(LANDMARK_FIELDS)
    for key, (dtype, shape) in LANDMARK_FIELDS.items():
        assert b[key].dtype == dtype and b[key].shape == (n, *shape), key
        np.testing.assert_array_equal(b[key], np.asarray(want[key], dtype).reshape(n, *shape))
    assert spool.source_counts() == {s: sum(o.depth_source == s for o in obs)
                                     for s in DEPTH_SOURCES}


def test_latest_worker_never_blocks_the_caller_and_counts_drops():
    seen: list[int] = []
    errors: list[BaseException] = []
    w: LatestWorker[int] = LatestWorker(lambda i: (time.sleep(0.02), seen.append(i)), "t",
                                        errors.append)
    t0 = time.monotonic()
    for i in range(200):
        w.put(i)
    put_s = time.monotonic() - t0
    w.close()
    assert put_s < 0.05  # 200 puts against a 20 ms consumer
    assert seen[-1] == 199 and len(seen) + w.dropped == 200 and w.dropped > 150
    assert not errors


def test_latest_worker_hands_on_its_error():
    errors: list[BaseException] = []
    w: LatestWorker[int] = LatestWorker(lambda i: 1 / i, "t", errors.append)
    w.put(0)
    w.close()
    assert len(errors) == 1 and isinstance(errors[0], ZeroDivisionError)


def test_ordered_worker_runs_every_call_in_order_without_blocking_the_caller():
    seen: list[int] = []
    errors: list[BaseException] = []
    w = OrderedWorker("t", errors.append)
    t0 = time.monotonic()
    for i in range(50):
        w.put(lambda i=i: (time.sleep(0.002), seen.append(i)))
    put_s = time.monotonic() - t0
    assert w.backlog > 0
    assert not w.wait_below(1, timeout_s=0.0)  # 50 calls of 2 ms are not done at once
    assert w.wait_below(1, timeout_s=5.0) and w.backlog == 0
    w.close()
    assert put_s < 0.05 and seen == list(range(50)) and not errors


def test_ordered_worker_stops_at_its_error_and_frees_a_waiting_caller():
    seen: list[int] = []
    errors: list[BaseException] = []
    w = OrderedWorker("t", errors.append)
    w.put(lambda: seen.append(1))
    w.put(lambda: 1 / 0)
    for i in range(10):
        w.put(lambda i=i: seen.append(i))  # not run: the worker has failed
    assert w.wait_below(1, timeout_s=5.0)
    w.close()
    assert seen == [1] and len(errors) == 1 and isinstance(errors[0], ZeroDivisionError)
