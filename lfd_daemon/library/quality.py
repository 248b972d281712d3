"""The quality gate (pure): is a new demonstration of a skill like the ones it already learned?

Three figures per continuous segment, each against the demonstrations the skill absorbed:
- shape: RMS distance between the segment's path in its own canonical frame (start at 0, goal
  at (1, 0, 0), so in units of its span) and the mean canonical path of the absorbed ones,
  both on normalised time s = t / T;
- duration ratio: T over the absorbed demonstrations' mean T;
- valid: the share of camera frames inside the segment with a valid track.
The first demonstration of a skill has nothing to compare with and is always absorbed (its
validity is still recorded). A demonstration is held back when any of its segments fails.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lfd_daemon.skills import Demo, canonical_frame

GRID = 100  # normalised-time samples the shapes are compared on


@dataclass(frozen=True)
class GateBounds:
    max_shape: float = 0.25  # spans
    max_duration_ratio: float = 1.5  # the ratio must lie in [1 / this, this]
    min_valid: float = 0.8

    @classmethod
    def from_config(cls, skills_cfg: object) -> GateBounds:
        """From `config.SkillsConfig` (duck-typed: this module stays pure)."""
        c = skills_cfg
        return cls(c.gate_max_shape, c.gate_max_duration_ratio, c.gate_min_valid)


@dataclass(frozen=True)
class Quality:
    """Figures of one segment; shape and duration_ratio are None for a skill's first one."""

    valid: float
    shape: float | None = None
    duration_ratio: float | None = None


def canonical_path(demo: Demo) -> np.ndarray:
    """(GRID, 3) positions in the demonstration's canonical frame at evenly spaced s."""
    frame = canonical_frame(demo.pos[0], demo.pos[-1])
    c = frame.point_to(demo.pos)
    s = np.linspace(0.0, 1.0, GRID)
    return np.column_stack([np.interp(s, demo.t_s / demo.duration_s, c[:, d]) for d in range(3)])


def score(demo: Demo, absorbed: Sequence[Demo], valid: float) -> Quality:
    """The figures of `demo` against the demonstrations its skill absorbed."""
    if not absorbed:
        return Quality(valid)
    mean = np.mean([canonical_path(d) for d in absorbed], axis=0)
    shape = float(np.sqrt(np.mean(np.sum((canonical_path(demo) - mean) ** 2, axis=1))))
    ratio = demo.duration_s / float(np.mean([d.duration_s for d in absorbed]))
    return Quality(valid, shape, ratio)


def failures(label: str, q: Quality, bounds: GateBounds) -> list[str]:
    """Why the segment should be held back (empty: it passes, as a skill's first one does)."""
    if q.shape is None:
        return []
    out = []
    if not q.valid >= bounds.min_valid:
        out.append(f"{label}: track valid in {q.valid:.0%} of its frames "
                   f"(need {bounds.min_valid:.0%})")
    if not q.shape <= bounds.max_shape:
        out.append(f"{label}: shape {q.shape:.2f} spans from the skill's mean "
                   f"(at most {bounds.max_shape:g})")
    r, lim = q.duration_ratio, bounds.max_duration_ratio
    if r is None or not (1.0 / lim <= r <= lim):
        out.append(f"{label}: {r:.2f} times the skill's mean duration "
                   f"(allowed {1.0 / lim:.2f}-{lim:g})")
    return out


def verdict(quality: Mapping[str, Quality], bounds: GateBounds) -> str:
    """'' when the demonstration may be absorbed, else the reasons in one line."""
    reasons = [r for label, q in quality.items() for r in failures(label, q, bounds)]
    return "; ".join(reasons)
