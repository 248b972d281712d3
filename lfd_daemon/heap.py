"""Python's cyclic garbage collector around a live session's startup.

Startup allocates most of what the process will ever hold: modules, MediaPipe's graph, the
pronouncing dictionary of the keyword spotter (130,000 entries), Zenoh and Rerun. Each full
collection afterwards walks all of it with the GIL held: 40-100 ms in which no frame moves
(four of them in a replayed session's startup, one more during its frames). So `run` keeps
the collector off while it starts, collects once, and freezes what is alive: later
collections walk only what the session itself allocates.
"""

from __future__ import annotations

import contextlib
import gc
from collections.abc import Iterator


@contextlib.contextmanager
def paused() -> Iterator[None]:
    """No cyclic collection in the block until `settle` (startup allocates, little of it is
    garbage); on again at its end whatever happened, so a failed startup leaves it on."""
    gc.disable()
    try:
        yield
    finally:
        gc.enable()


def settle() -> None:
    """Collect once, move every object alive into the permanent generation, collect again
    from now on (also outside `paused`)."""
    gc.collect()
    gc.freeze()
    gc.enable()
