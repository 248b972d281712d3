"""The quality gate (pure): is a new demonstration of a skill like the ones it already learned?

Four figures per continuous segment, the first two against the demonstrations the skill
absorbed, each compared from its movement's onset (the last instant the hand was still before
the movement that ends the segment, `movement`): a segment need not start from rest (the
reach of a second cycle starts at the first release, and holds the retreat and a pause before
the reach proper), and what it did before its last start says nothing about its shape:
- shape: RMS distance between the movement's path in its own canonical frame (start at 0,
  goal at (1, 0, 0), so in units of its span) and the mean canonical path of the absorbed
  ones' movements, both on normalised time s = t / T;
- duration ratio: the movement's T over the absorbed movements' mean T;
- valid: the share of camera frames inside the segment with a valid track;
- jump: how far the track jumped away and back between consecutive valid frames inside the
  segment (`largest_jump_m`): a track that followed something else for a while, which a
  span-normalised shape averages away (10 cm over a third of a move: 0.135 spans).
The first demonstration of a skill has nothing to compare with and is always absorbed (its
validity and jump are still recorded). A demonstration is held back when any segment fails.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lfd_daemon.skills import Demo, canonical_frame

GRID = 100  # normalised-time samples the shapes are compared on
STILL_FRACTION = 0.1  # of the segment's peak speed: slower is still
MIN_PAUSE_S = 0.15  # still this long is a pause (a movement may start after it)
MIN_TRAVEL_FRACTION = 0.2  # of the segment's path: less after a pause is no movement


@dataclass(frozen=True)
class GateBounds:
    max_shape: float = 0.25  # spans
    max_duration_ratio: float = 1.5  # the ratio must lie in [1 / this, this]
    min_valid: float = 0.8
    max_jump_m: float = 0.03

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
    jump_m: float = 0.0  # absent from libraries written before it was measured


def movement(demo: Demo) -> Demo:
    """The part of `demo` from the onset of its last movement: the end of the last pause
    (slower than `STILL_FRACTION` of the peak speed for `MIN_PAUSE_S`, or from the segment's
    start) that still has `MIN_TRAVEL_FRACTION` of the path after it; all of it when none."""
    speed = np.linalg.norm(demo.vel, axis=1)
    still = np.r_[False, speed < STILL_FRACTION * speed.max(), False]
    edges = np.flatnonzero(np.diff(still.astype(np.int8)))
    starts, ends = edges[0::2], edges[1::2] - 1  # inclusive sample ranges of the still runs
    path = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(demo.pos, axis=0), axis=1))]
    pause = (((demo.t_s[ends] - demo.t_s[starts] >= MIN_PAUSE_S) | (starts == 0))
             & (path[-1] - path[ends] >= MIN_TRAVEL_FRACTION * path[-1]))
    if not pause.any():
        return demo
    i = int(ends[pause][-1])
    return Demo(demo.label, demo.t_s[i:] - demo.t_s[i], demo.pos[i:], demo.vel[i:], demo.acc[i:])


def largest_jump_m(t: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> float:
    """How far the track jumped away and back: over pairs of steps i < j between consecutive
    valid frames, the least of |s_i| and s_j's length against s_i's direction, largest;
    a step is what the filtered velocities do not explain (|Δp − ½(v₀ + v₁)Δt|). One step
    alone (a track caught up after coasting through a gap) is no jump away and back."""
    ok = np.isfinite(pos).all(axis=1) & np.isfinite(vel).all(axis=1)
    pair = ok[1:] & ok[:-1]
    step = (np.diff(pos, axis=0) - 0.5 * (vel[1:] + vel[:-1]) * np.diff(t)[:, None])[pair]
    if len(step) < 2:
        return 0.0
    size = np.linalg.norm(step, axis=1)
    back = -(step @ step.T) / np.maximum(size, 1e-12)[:, None]  # [i, j]: s_j along −s_i
    both = np.minimum(size[:, None], back)
    return float(max(0.0, np.triu(both, 1).max()))


def canonical_path(demo: Demo) -> np.ndarray:
    """(GRID, 3) positions in the demonstration's canonical frame at evenly spaced s."""
    frame = canonical_frame(demo.pos[0], demo.pos[-1])
    c = frame.point_to(demo.pos)
    s = np.linspace(0.0, 1.0, GRID)
    return np.column_stack([np.interp(s, demo.t_s / demo.duration_s, c[:, d]) for d in range(3)])


def score(demo: Demo, absorbed: Sequence[Demo], valid: float, jump_m: float) -> Quality:
    """The figures of `demo` against the demonstrations its skill absorbed."""
    if not absorbed:
        return Quality(valid, jump_m=jump_m)
    moves = [movement(d) for d in absorbed]
    mine = movement(demo)
    mean = np.mean([canonical_path(d) for d in moves], axis=0)
    shape = float(np.sqrt(np.mean(np.sum((canonical_path(mine) - mean) ** 2, axis=1))))
    ratio = mine.duration_s / float(np.mean([d.duration_s for d in moves]))
    return Quality(valid, shape, ratio, jump_m)


def failures(label: str, q: Quality, bounds: GateBounds) -> list[str]:
    """Why the segment should be held back (empty: it passes, as a skill's first one does)."""
    if q.shape is None:
        return []
    out = []
    if not q.valid >= bounds.min_valid:
        out.append(f"{label}: track valid in {q.valid:.0%} of its frames "
                   f"(need {bounds.min_valid:.0%})")
    if not q.jump_m <= bounds.max_jump_m:
        out.append(f"{label}: the track jumped {100 * q.jump_m:.1f} cm away and back "
                   f"(at most {100 * bounds.max_jump_m:g} cm)")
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
