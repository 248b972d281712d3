"""Bounded hand-offs between threads that must never block past a stop request."""

from __future__ import annotations

import queue
import threading
from typing import Any


def put_unless_stopped(q: queue.Queue, item: Any, stop: threading.Event,
                       poll_s: float = 0.1) -> bool:
    """Put `item`, waiting for room, until `stop` is set; True if it was put."""
    while not stop.is_set():
        try:
            q.put(item, timeout=poll_s)
            return True
        except queue.Full:
            continue
    return False
