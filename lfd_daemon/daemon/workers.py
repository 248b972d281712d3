"""Worker threads of the live daemon: camera reader → latest-wins slot → MediaPipe → results.

A live camera must never build a backlog: the reader overwrites the slot's frame when
MediaPipe is still busy (counted as a drop), so the detector always takes the newest frame.
Everything a thread raises is handed to the consumer, so no thread dies silently.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from lfd_daemon.messages import Frame
from lfd_daemon.perception.hands import HandDetector
from lfd_daemon.perception.observe import RawHand
from lfd_daemon.queues import put_unless_stopped

T = TypeVar("T")


class LatestSlot(Generic[T]):
    """A size-1 queue where a put replaces what is waiting (`dropped` counts replacements)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: T | None = None
        self._full = False
        self._closed = False
        self.dropped = 0

    def put(self, item: T) -> None:
        with self._cond:
            if self._full:
                self.dropped += 1
            self._item, self._full = item, True
            self._cond.notify()

    def close(self) -> None:
        """No more items: `get` returns None once the slot is empty."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def get(self) -> T | None:
        """The newest item, waiting for one; None after `close` with nothing left."""
        with self._cond:
            while not self._full and not self._closed:
                self._cond.wait()
            if not self._full:
                return None
            item, self._item, self._full = self._item, None, False
            return item


@dataclass(frozen=True)
class Detected:
    """One frame with MediaPipe's hands; `t_recv`/`t_done` are monotonic (frame age, cost)."""

    frame: Frame
    hands: list[RawHand]
    t_recv: float
    detect_s: float


class End:
    """The end of the stream, or the error that ended it."""

    def __init__(self, error: BaseException | None = None) -> None:
        self.error = error


class Perception:
    """Reader and detector threads; results (and one final `End`) arrive on `results`."""

    def __init__(self, frames: Iterable[Frame], detector: HandDetector) -> None:
        self.slot: LatestSlot[tuple[Frame, float]] = LatestSlot()
        self.results: queue.Queue[Detected | End] = queue.Queue(maxsize=2)
        self._frames = frames
        self._detector = detector
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self.frames_read = 0
        self._reader = threading.Thread(target=self._read, name="frame-reader", daemon=True)
        self._worker = threading.Thread(target=self._detect, name="hands", daemon=True)

    @property
    def dropped(self) -> int:
        return self.slot.dropped

    def start(self) -> Perception:
        self._worker.start()
        self._reader.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop reading and detecting; wait for both threads (a frame in MediaPipe finishes)."""
        self._stop.set()
        self.slot.close()
        while True:  # unblock a detector waiting to hand over its last result
            try:
                self.results.get_nowait()
            except queue.Empty:
                break
        self._worker.join(timeout_s)
        self._reader.join(timeout_s)

    def _read(self) -> None:
        try:
            for frame in self._frames:
                if self._stop.is_set():
                    break
                self.frames_read += 1
                self.slot.put((frame, time.monotonic()))
        except BaseException as e:  # handed to the consumer through the detector
            self._error = e
        finally:
            self.slot.close()

    def _detect(self) -> None:
        end = End()
        try:
            while not self._stop.is_set():
                item = self.slot.get()
                if item is None:
                    break
                frame, t_recv = item
                t0 = time.monotonic()
                hands = self._detector.detect(frame.rgb())
                self._put(Detected(frame, hands, t_recv, time.monotonic() - t0))
        except BaseException as e:
            end = End(e)
        self._reader.join()
        if end.error is None and self._error is not None:
            end = End(self._error)
        self._put(end)

    def _put(self, item: Detected | End) -> None:
        put_unless_stopped(self.results, item, self._stop)


class LatestWorker(Generic[T]):
    """Calls `fn` on the newest item in a thread of its own: the caller never waits for it,
    and what it has no time for is dropped and counted (Rerun logging, image encoding).

    An exception stops the worker and is kept in `error` for the caller to raise.
    """

    def __init__(self, fn: Callable[[T], None], name: str) -> None:
        self.slot: LatestSlot[T] = LatestSlot()
        self.error: BaseException | None = None
        self.done = 0
        self._fn = fn
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    @property
    def dropped(self) -> int:
        return self.slot.dropped

    def put(self, item: T) -> None:
        self.slot.put(item)

    def close(self, timeout_s: float = 5.0) -> None:
        """Finish the item waiting, then stop."""
        self.slot.close()
        self._thread.join(timeout_s)

    def _work(self) -> None:
        try:
            while (item := self.slot.get()) is not None:
                self._fn(item)
                self.done += 1
        except BaseException as e:  # handed to the caller
            self.error = e
