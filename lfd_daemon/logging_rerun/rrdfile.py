"""Whether a `.rrd` file is whole. Rerun 0.23.1's file sink reports a failed write (a full
disk) on stderr only and carries on, so a run.rrd cut short looked like a good one.

The file's framing tells (`re_log_encoding`, 0.23): a stream is a 12-byte header (`RRF2`, four
version bytes, four option bytes), then messages, each a 16-byte header (kind and payload
length, u64 little-endian) and its payload; kind 0 ends the stream and carries nothing. A
file may hold several streams back to back. Only the headers are read: 1.6 µs a message of
~2 kB, a second for a 1 GB file (about half an hour of `run`). A day-long session's file
would take a minute and read all over the disk, so the walk stops at `WALK_BUDGET_S` and
says that it did not finish. The file's end alone cannot tell: a stream's last Arrow
message ends in zeros, like the end message.
"""

from __future__ import annotations

import errno
import logging
import math
import os
import shutil
import struct
import time
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

MAGIC = b"RRF2"
STREAM_HEADER_BYTES = 12
MESSAGE_HEADER = struct.Struct("<QQ")
END = 0  # the message kind that ends a stream
FULL_BYTES = 1 << 20  # free space below this after a cut: the disk was full
WALK_BUDGET_S = 3.0  # ~2 million messages, ~3.5 GB of run.rrd in the page cache


def cut_at(path: Path) -> int | None:
    """The offset from which `path` is not whole (a stream or message cut short, or no end
    message), or None when every stream in it ends. TimeoutError past `WALK_BUDGET_S`."""
    cut = _walk(path, WALK_BUDGET_S)
    return None if cut is None else cut[0]


def seal(path: Path) -> int | None:
    """End a file whose writer was killed: cut back to its last whole message, and an end
    message after it when that is inside a stream. The bytes dropped, or None when it was
    whole. In place (a copy of gigabytes is not worth it): stopped midway, it is cut at a
    message boundary, still loadable, and sealed by the next call. ValueError when it does
    not begin as a Rerun file."""
    cut = _walk(path, math.inf)
    if cut is None:
        return None
    at, in_stream = cut
    if at == 0:
        raise ValueError(f"{path}: not a Rerun file (no {MAGIC.decode()} header)")
    size = os.path.getsize(path)
    with open(path, "r+b") as f:
        f.truncate(at)
        if in_stream:
            f.seek(at)
            f.write(MESSAGE_HEADER.pack(END, 0))
        f.flush()
        os.fsync(f.fileno())
    return size - at


def _walk(path: Path, budget_s: float) -> tuple[int, bool] | None:
    """Where `path` stops being whole and whether that is inside a stream (after its header
    and whole messages) rather than where a stream should begin; None when whole."""
    size = os.path.getsize(path)
    if size == 0:
        return 0, False
    deadline, n = time.monotonic() + budget_s, 0
    with open(path, "rb") as f:
        pos = 0
        while pos < size:
            f.seek(pos)
            if f.read(STREAM_HEADER_BYTES)[:4] != MAGIC or pos + STREAM_HEADER_BYTES > size:
                return pos, False
            pos += STREAM_HEADER_BYTES
            while True:
                f.seek(pos)
                head = f.read(MESSAGE_HEADER.size)
                if len(head) < MESSAGE_HEADER.size:
                    return pos, True
                kind, length = MESSAGE_HEADER.unpack(head)
                if pos + MESSAGE_HEADER.size + length > size:
                    return pos, True
                pos += MESSAGE_HEADER.size + length
                if kind == END:
                    break
                n += 1
                if not n % 4096 and time.monotonic() > deadline:
                    raise TimeoutError(f"{path}: not walked within {budget_s:g} s")
    return None


def check_whole(path: Path) -> None:
    """OSError naming `path` (ENOSPC when the disk is full, else EIO) unless it is whole (or
    too large to walk in time: then a warning says so)."""
    try:
        at = cut_at(path)
    except TimeoutError:
        log.warning("%s: %.1f GB, not checked whole within %g s", path,
                    os.path.getsize(path) / 1e9, WALK_BUDGET_S)
        return
    if at is not None:
        code = errno.ENOSPC if shutil.disk_usage(Path(path).parent).free < FULL_BYTES \
            else errno.EIO
        raise OSError(code, f"{os.strerror(code)}: Rerun wrote it whole only up to byte {at:,}",
                      str(path))


@dataclass
class GrowthWatch:
    """Whether a file being logged to has stopped growing (pure). `run` logs its health to
    run.rrd every second and the SDK flushes every 0.25 s, so a file that stays the same size
    for `stall_s` is one Rerun's writer gave up on: its error went to stderr only, and the
    session would otherwise learn of it at its end."""

    stall_s: float
    size: int = -1
    t_grew: float = math.nan

    def stalled(self, t: float, size: int) -> bool:
        if size != self.size:
            self.size, self.t_grew = size, t
            return False
        return t - self.t_grew >= self.stall_s
