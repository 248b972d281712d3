"""`process`'s thread pipeline: stages in order, errors raised in the consumer, closing
unwinds every stage's thread, and frame logging off the session's thread keeps the order of
every logger call (the real path: the process tests and the byte-identity of run files)."""

from __future__ import annotations

import os
import threading
import time

import pytest

from lfd_daemon.offline import READER_NICE, _detect, _FrameLogThread, _threaded


def _alive(prefix: str) -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith(prefix)]


def _endless(closed: threading.Event):
    """0, 1, 2, ... until closed, which it reports."""
    try:
        i = 0
        while True:
            yield i
            i += 1
    finally:
        closed.set()


def test_a_chain_of_stages_keeps_the_order_and_raises_the_source_error() -> None:
    def source():
        yield from range(50)
        raise OSError("corrupt frame")

    out = []
    with pytest.raises(OSError, match="corrupt frame"):
        for x in _threaded((2 * x for x in _threaded(source(), "t-read")), "t-detect"):
            out.append(x)
    assert out == [2 * x for x in range(50)]
    time.sleep(0.1)
    assert not _alive("t-")


def test_closing_the_chain_stops_every_thread_and_closes_the_source() -> None:
    closed = threading.Event()

    chain = _threaded((x + 1 for x in _threaded(_endless(closed), "c-read")), "c-detect")
    assert [next(chain) for _ in range(10)] == list(range(1, 11))
    chain.close()
    assert closed.wait(5.0)
    deadline = time.monotonic() + 5.0
    while _alive("c-") and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not _alive("c-")


def test_closing_process_chain_stops_the_reader_though_process_holds_its_frames() -> None:
    """A write error mid-run closes `detected`; the reader must stop before the source is
    released, or it decodes from a freed capture (a segfault on a full disk)."""
    closed = threading.Event()

    class Detector:
        def detect(self, rgb):
            return []

    class Frame:
        def rgb(self):
            return None

    frames = _threaded((Frame() for _ in _endless(closed)), "p-read")  # held, as `process` does
    detected = _threaded(_detect(frames, Detector()), "p-hands")
    assert len([next(detected) for _ in range(5)]) == 5
    detected.close()
    assert closed.is_set() and not _alive("p-")


def test_a_niced_stage_runs_at_its_own_lower_priority_and_the_consumer_keeps_its_own() -> None:
    def niceness():
        yield os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    base = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    assert list(_threaded(niceness(), "n-read", nice=READER_NICE)) == [min(base + READER_NICE,
                                                                        19)]
    assert list(_threaded(niceness(), "n-plain")) == [base]
    assert os.getpriority(os.PRIO_PROCESS, threading.get_native_id()) == base


class _Recorder:
    def __init__(self, fail_at: int | None = None) -> None:
        self.calls: list[tuple] = []
        self.fail_at = fail_at

    def log_frame(self, frame, *rest) -> None:
        time.sleep(0.002)  # slower than the caller: frames queue up
        if frame == self.fail_at:
            raise OSError(28, "No space left on device")
        self.calls.append(("frame", frame))

    def log_voice(self, ev) -> None:
        self.calls.append(("voice", ev))

    def log_segment(self, seg) -> None:
        self.calls.append(("segment", seg))

    def log_skills(self, t, task) -> None:
        self.calls.append(("skills", t))

    def log_notice(self, n) -> None:
        self.calls.append(("notice", n))


def test_frame_logging_in_its_thread_keeps_the_order_of_every_call() -> None:
    rec = _Recorder()
    log = _FrameLogThread(rec)  # type: ignore[arg-type]
    want = []
    for i in range(40):
        log.log_frame(i, None, None, None)
        want.append(("frame", i))
        if i % 10 == 9:
            log.log_voice(f"w{i}")
            want.append(("voice", f"w{i}"))
    log.log_skills(1.0, None)  # type: ignore[arg-type]
    want.append(("skills", 1.0))
    log.drain()
    log.close()
    assert rec.calls == want
    assert not log._thread.is_alive()


def test_a_frame_logging_error_is_raised_in_the_session_thread() -> None:
    log = _FrameLogThread(_Recorder(fail_at=3))  # type: ignore[arg-type]
    with pytest.raises(OSError, match="No space"):
        for i in range(20):
            log.log_frame(i, None, None, None)
        log.drain()
    log.close()
    assert not log._thread.is_alive()
