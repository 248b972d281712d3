"""Worker threads of the live daemon: camera reader → latest-wins slot → MediaPipe → the loop.

A live camera must never build a backlog: the reader overwrites the slot's frame when
MediaPipe is still busy (counted as a drop), so the detector always takes the newest frame,
and hands its result to the event loop (`deliver`, through `call_soon_threadsafe`) into a
latest-wins `LoopSlot`. Everything a thread raises is handed on, so no thread dies silently.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from lfd_daemon.messages import Frame
from lfd_daemon.perception.observe import RawHand
from lfd_daemon.perception.pose import Detector

T = TypeVar("T")
log = logging.getLogger(__name__)


class LatestSlot(Generic[T]):
    """A queue of the newest `depth` items: a put beyond them drops the oldest (`dropped`
    counts it), `get` takes the oldest kept. Depth 1 is a latest-wins slot."""

    def __init__(self, depth: int = 1) -> None:
        self._cond = threading.Condition()
        self._items: collections.deque[T] = collections.deque(maxlen=depth)
        self._closed = False
        self.dropped = 0

    def put(self, item: T) -> None:
        with self._cond:
            if len(self._items) == self._items.maxlen:
                self.dropped += 1
            self._items.append(item)
            self._cond.notify()

    def close(self) -> None:
        """No more items: `get` returns None once the slot is empty."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def get(self) -> T | None:
        """The oldest item kept, waiting for one; None after `close` with nothing left."""
        with self._cond:
            while not self._items and not self._closed:
                self._cond.wait()
            return self._items.popleft() if self._items else None


@dataclass(frozen=True)
class Detected:
    """One frame with MediaPipe's hands; `t_recv`/`t_done` are monotonic (frame age, cost)."""

    frame: Frame
    hands: list[RawHand]
    t_recv: float
    detect_s: float


@dataclass(frozen=True)
class End:
    """The end of the stream, or the error that ended it and the stage it came from."""

    error: BaseException | None = None
    stage: str = ""


class LoopSlot(Generic[T]):
    """The loop's latest-wins slot: `put` (on the loop; a thread goes through
    `call_soon_threadsafe`) replaces a waiting item (`dropped` counts it); `end` marks the
    stream's end, which `get` returns once the last item is taken."""

    def __init__(self) -> None:
        self._item: T | None = None
        self._full = False
        self._end: End | None = None
        self._ready = asyncio.Event()
        self.dropped = 0

    def put(self, item: T) -> None:
        if self._full:
            self.dropped += 1
        self._item, self._full = item, True
        self._ready.set()

    def end(self, end: End) -> None:
        if self._end is None:
            self._end = end
        self._ready.set()

    async def get(self) -> T | End:
        while not self._full and self._end is None:
            self._ready.clear()
            await self._ready.wait()
        if not self._full:
            assert self._end is not None
            return self._end
        item, self._item, self._full = self._item, None, False
        return item  # type: ignore[return-value]


def to_loop(loop: asyncio.AbstractEventLoop, fn: Callable[..., None]) -> Callable[..., None]:
    """`fn` called on `loop` from any thread; dropped once the loop is closed (shut down)."""

    def call(*args: object) -> None:
        with contextlib.suppress(RuntimeError):  # the loop is closed: the session is over
            loop.call_soon_threadsafe(fn, *args)

    return call


class Perception:
    """Reader and detector threads; each result goes to `deliver`, then one `End` to `end`
    (both called in the detector thread)."""

    def __init__(self, frames: Iterable[Frame], detector: Detector,
                 deliver: Callable[[Detected], None], end: Callable[[End], None]) -> None:
        self.slot: LatestSlot[tuple[Frame, float]] = LatestSlot()
        self._deliver, self._end = deliver, end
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

    def stop(self, timeout_s: float = 5.0) -> bool:
        """Stop reading and detecting; wait for both threads (a frame in MediaPipe finishes).
        Whether both ended (a camera stuck in its driver may not: logged)."""
        self._stop.set()
        self.slot.close()
        deadline = time.monotonic() + timeout_s
        for t in (self._worker, self._reader):
            t.join(max(deadline - time.monotonic(), 0.0))
        alive = [t.name for t in (self._worker, self._reader) if t.is_alive()]
        if alive:
            log.warning("perception: %s still running %g s after stop", ", ".join(alive),
                        timeout_s)
        return not alive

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
                if not self._stop.is_set():
                    self._deliver(Detected(frame, hands, t_recv, time.monotonic() - t0))
        except BaseException as e:
            end = End(e, "hands")
            self._stop.set()  # the reader stops at its next frame
        self._reader.join()
        if end.error is None and self._error is not None:
            end = End(self._error, "camera")
        self._end(end)


class LatestWorker(Generic[T]):
    """Calls `fn` on the newest items (up to `depth` waiting) in a thread of its own: the
    caller never waits for it, and what it has no time for is dropped and counted (Rerun
    logging, image encoding). A depth above 1 takes in a burst without dropping.

    An exception stops the worker and goes to `on_error` (in the worker's thread).
    """

    def __init__(self, fn: Callable[[T], None], name: str,
                 on_error: Callable[[BaseException], None], depth: int = 1) -> None:
        self.slot: LatestSlot[T] = LatestSlot(depth)
        self.done = 0
        self._fn = fn
        self._on_error = on_error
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
            self._on_error(e)


class OrderedWorker:
    """Runs the calls it is given in order in a thread of its own, none dropped: the
    session's recording (Rerun, run files, learning) behind the loop that sends targets.
    `backlog` counts the calls not yet finished, so the caller can stop feeding it.

    An exception stops the worker (what is queued is not run) and goes to `on_error` (in
    the worker's thread)."""

    def __init__(self, name: str, on_error: Callable[[BaseException], None]) -> None:
        self._cond = threading.Condition()
        self._calls: collections.deque[Callable[[], None] | None] = collections.deque()
        self._backlog = 0
        self._failed = False
        self._on_error = on_error
        self._thread = threading.Thread(target=self._work, name=name, daemon=True)
        self._thread.start()

    @property
    def backlog(self) -> int:
        return self._backlog

    def put(self, call: Callable[[], None]) -> None:
        with self._cond:
            self._calls.append(call)
            self._backlog += 1
            self._cond.notify_all()

    def wait_below(self, n: int, timeout_s: float | None = None) -> bool:
        """Wait until fewer than `n` calls are unfinished (or the worker failed); whether so."""
        with self._cond:
            return self._cond.wait_for(lambda: self._backlog < n or self._failed, timeout_s)

    def close(self, timeout_s: float = 30.0) -> None:
        """Run what is queued, then stop; logged when that takes longer than `timeout_s`."""
        with self._cond:
            self._calls.append(None)
            self._cond.notify_all()
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            log.warning("%s: %d calls still queued %g s after close", self._thread.name,
                        self._backlog, timeout_s)

    def _work(self) -> None:
        while True:
            with self._cond:
                while not self._calls:
                    self._cond.wait()
                call = self._calls.popleft()
            if call is None:
                return
            try:
                if not self._failed:
                    call()
            except BaseException as e:  # handed to the caller
                self._failed = True
                self._on_error(e)
            finally:
                with self._cond:
                    self._backlog -= 1
                    self._cond.notify_all()
