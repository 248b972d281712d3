"""What several benchmarks share: the demo recording, the shared real data, a timing loop, and
a session directory whose config points Zenoh at a loopback endpoint."""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import REPO_ROOT

DEMO = REPO_ROOT / "recordings" / "synth_demo"


def shared_data() -> Path:
    """$LFD_SHARED_DATA, else `shared/data` beside the repository."""
    return Path(os.environ.get("LFD_SHARED_DATA", REPO_ROOT.parent / "shared" / "data"))


def times_ms(fn: Callable[[], object], n: int, warmup: int) -> list[float]:
    """`fn` called `n` times after `warmup` calls: its wall time per call (ms)."""
    for _ in range(warmup):
        fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1e3)
    return ts


def timed_ms(name: str, fn: Callable[[], object], n: int, warmup: int = 3) -> Figure:
    """`times_ms` as a figure."""
    return Figure.of(name, "ms", times_ms(fn, n, warmup))


def cycle(fn: Callable[[object], object], items: Sequence[object]) -> Callable[[], object]:
    """`fn` on the next item in order at each call, round and round."""
    it = itertools.cycle(items)
    return lambda: fn(next(it))


def loopback_config(tmp: Path, endpoint: str) -> Path:
    """`tmp` made, with `tmp/bench.toml` listening on and connecting to `endpoint`."""
    tmp.mkdir()
    cfg = tmp / "bench.toml"
    cfg.write_text(f'[zenoh]\nlisten = "{endpoint}"\nconnect = ["{endpoint}"]\n')
    return cfg
