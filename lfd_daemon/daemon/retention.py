"""Retention of `runs_dir` at `run`'s start: the oldest sessions go first until at most
`keep_sessions` remain and they take at most `max_runs_gb`; the current one never goes, nor
anything in `runs_dir` that is not named like a session."""

from __future__ import annotations

import logging
import os
import re
import shutil
from pathlib import Path

log = logging.getLogger(__name__)
SESSION_NAME = re.compile(r"\d{8}T\d{6}Z-[0-9a-f]{6}")  # live.session_dir's names


def to_remove(sizes_b: list[int], keep: int, max_b: float) -> int:
    """How many of the sessions (their sizes, oldest first, the current one last) go."""
    total, n = sum(sizes_b), len(sizes_b)
    for i, size in enumerate(sizes_b[:-1]):
        if n - i <= keep and total <= max_b:
            return i
        total -= size
    return max(n - 1, 0)


def _size_b(path: Path) -> int:
    return sum(os.lstat(os.path.join(d, f)).st_size
               for d, _, files in os.walk(path) for f in files)


def apply_retention(current: Path, keep: int, max_gb: float) -> list[Path]:
    """Remove old sessions beside `current`; those removed, oldest first."""
    old = sorted(p for p in current.parent.iterdir()
                 if p != current and p.is_dir() and SESSION_NAME.fullmatch(p.name))
    n = to_remove([*map(_size_b, old), _size_b(current)], keep, max_gb * 1e9)
    for p in old[:n]:
        shutil.rmtree(p, ignore_errors=True)
    if n:
        log.info("retention: removed %d old session(s) from %s", n, current.parent)
    return old[:n]
