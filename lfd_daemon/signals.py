"""SIGTERM/SIGINT for the long-running commands (`run`, `sim`, `demo`): one behaviour.

The first signal asks to stop: the command finishes what it has (files flushed, exit 0).
The second means something is stuck: one stderr line and `os._exit(130)` at once. Every file
that matters is line-buffered or written atomically, so what is on disk stays consistent.
Every other command (`term_interrupts`) takes SIGTERM as it takes Ctrl-C.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # asyncio takes 50 ms to import, before a command's own handlers
    import asyncio

log = logging.getLogger(__name__)

SIGNALS = (signal.SIGTERM, signal.SIGINT)


class StopSignals:
    """A context manager; `stop` is set by the first signal, which also calls `on_stop`.

    Given a running event loop, the handlers are the loop's (`loop.add_signal_handler`, so
    they run as loop callbacks); else Python's (`signal.signal`). The previous handlers come
    back on exit either way.
    """

    def __init__(self, on_stop: Callable[[], None] | None = None,
                 loop: asyncio.AbstractEventLoop | None = None) -> None:
        self.stop = threading.Event()
        self._on_stop = on_stop
        self._loop = loop
        self._old: dict[int, object] = {}

    def is_set(self) -> bool:
        return self.stop.is_set()

    def _handle(self, signum: int) -> None:
        if self.stop.is_set():
            os.write(2, b"lfd-daemon: error: second signal, aborting\n")
            os._exit(130)
        log.warning("signal %d: stopping in order (a second one aborts)", signum)
        self.stop.set()
        if self._on_stop is not None:
            self._on_stop()

    def _python_handler(self, signum: int, frame: FrameType | None) -> None:  # noqa: ARG002
        self._handle(signum)

    def __enter__(self) -> StopSignals:
        for sig in SIGNALS:
            old = signal.getsignal(sig)
            if sig == signal.SIGINT and old == signal.SIG_IGN:
                # a background job of a non-interactive shell (`cmd &` in a script, nohup):
                # the Ctrl-C meant for the foreground must not stop it (Python leaves an
                # ignored SIGINT ignored too); SIGTERM still does
                continue
            self._old[sig] = old
            if self._loop is None:
                signal.signal(sig, self._python_handler)
            else:
                self._loop.add_signal_handler(sig, self._handle, sig)
        return self

    def __exit__(self, *_exc: object) -> None:
        for sig, old in self._old.items():
            if self._loop is not None:
                self._loop.remove_signal_handler(sig)
            signal.signal(sig, old)  # type: ignore[arg-type]


@contextlib.contextmanager
def term_interrupts() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt in the main thread, as Ctrl-C does. Python's default
    ends the process at once: `execute` left the sim it had started running and its staging
    directory behind, `process` its staging directory. Unwound, their `finally` blocks and
    exit stacks clean up. A StopSignals inside replaces it while it lasts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _interrupt(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


PARENT_ENV = "LFD_DIE_WITH_PARENT"  # a child's parent pid, for `die_with_parent`
_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int | None = None) -> None:
    """Linux: the kernel sends this process SIGTERM when the thread that started it ends,
    so a child does not outlive a parent killed with kill -9. Given `parent_pid`, a parent
    that is already gone ends it now."""
    if sys.platform != "linux":
        return
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), signal.SIGTERM)
