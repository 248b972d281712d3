"""Python's cyclic garbage collector around a live session's startup.

Startup allocates most of what the process will ever hold: modules, MediaPipe's graph, the
pronouncing dictionary of the keyword spotter (130,000 entries), Zenoh and Rerun. Each full
collection afterwards walks all of it with the GIL held: 40-100 ms in which no frame moves
(four of them in a replayed session's startup, one more during its frames). So `run` keeps
the collector off while it starts, collects once, and freezes what is alive: later
collections walk only what the session itself allocates.
"""

from __future__ import annotations

import gc


def pause() -> None:
    """No cyclic collection until `settle`: startup allocates, nothing it makes is garbage."""
    gc.disable()


def settle() -> None:
    """Collect once, move every object alive into the permanent generation, collect again
    from now on (also when `pause` was never called)."""
    gc.collect()
    gc.freeze()
    gc.enable()
