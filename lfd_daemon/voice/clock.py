"""Audio timestamps (pure): sample positions → run clock, and live-microphone anchoring.

DESIGN.md, Frames and time: audio sample n is at t0 + n/fs, with t0 = monotonic() at the
first callback minus the block length and the input latency, re-anchored periodically.
"""

from __future__ import annotations

import bisect

from lfd_daemon.voice.dsp import FS_HZ


class SampleTimeline:
    """Where each fed chunk starts on the run clock, so an engine's sample position (or
    seconds since it started) maps to run time even if a live stream was re-anchored."""

    def __init__(self, fs_hz: int = FS_HZ, keep: int = 4096) -> None:
        self.fs_hz = fs_hz
        self.keep = keep
        self._n: list[int] = []
        self._t: list[float] = []
        self.total = 0

    def add(self, n_samples: int, t0_s: float) -> None:
        self._n.append(self.total)
        self._t.append(t0_s)
        self.total += n_samples
        if len(self._n) > self.keep:
            del self._n[: -self.keep], self._t[: -self.keep]

    def time_at(self, sample: float) -> float:
        """Run time of stream sample `sample` (fractional allowed), from its chunk's anchor."""
        if not self._n:
            raise ValueError("no audio fed yet")
        i = max(bisect.bisect_right(self._n, sample) - 1, 0)
        return self._t[i] + (sample - self._n[i]) / self.fs_hz


class MicClock:
    """t0 of each microphone block from monotonic arrival times.

    A callback can only be late, never early, relative to capture, so the best estimate of
    the stream's t0 is the minimum over blocks of (arrival − latency − samples so far / fs).
    Re-anchoring to that minimum every `reanchor_s` of audio follows the drift between the
    sound card's clock and monotonic() without following callback jitter.
    """

    def __init__(self, fs_hz: int = FS_HZ, reanchor_s: float = 10.0) -> None:
        self.fs_hz = fs_hz
        self.reanchor_s = reanchor_s
        self._t0: float | None = None
        self._best = float("inf")
        self._n = 0
        self._n_anchor = 0

    def stamp(self, n_samples: int, arrival_s: float, latency_s: float) -> float:
        """t0 of a block of `n_samples` that arrived (callback start) at `arrival_s`."""
        est = arrival_s - latency_s - (self._n + n_samples) / self.fs_hz
        self._best = min(self._best, est)
        if self._t0 is None or (self._n - self._n_anchor) >= self.reanchor_s * self.fs_hz:
            self._t0 = self._best
            self._best = float("inf")
            self._n_anchor = self._n
        t = self._t0 + self._n / self.fs_hz
        self._n += n_samples
        return t
