"""Subsequence DTW of many templates against a stream of feature frames, all at once (pure).

Every template may start at any stream frame. Steps (Δstream, Δtemplate) are (1, 1), (1, 2)
and (2, 1), so a match may be between half and twice the template's speed, and every step
needs only the two previous stream frames: one frame updates every template cell of every
template in a few vectorised operations. Step costs are weighted by the template frames they
advance (2 for (1, 2)), so a path's cost over the template length is an average distance per
template frame, comparable between templates and paths (Sakoe & Chiba's template-side
normalisation).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


class SubsequenceDTW:
    """Templates (each (M_k, d)) matched against frames fed in order."""

    def __init__(self, templates: Sequence[np.ndarray]) -> None:
        if not templates or any(len(t) < 3 for t in templates):
            raise ValueError("every template needs at least 3 frames")
        self.lengths = np.array([len(t) for t in templates])
        self.retemplate(np.concatenate([np.asarray(t, np.float64) for t in templates]))
        pos = np.concatenate([np.arange(m) for m in self.lengths])
        self._first = pos == 0
        self._no1 = pos < 1  # no j-1 inside the template
        self._no2 = pos < 2
        self.ends = np.cumsum(self.lengths) - 1
        n = len(self.T)
        self._d1 = np.full(n, np.inf)  # costs at the previous stream frame
        self._d2 = np.full(n, np.inf)  # and the one before
        self._s1 = np.zeros(n, np.int64)  # stream frame where each path began
        self._s2 = np.zeros(n, np.int64)
        self.t = 0  # stream frames consumed

    def retemplate(self, T: np.ndarray) -> None:
        """New frames for the same templates (noise compensation); paths carry on."""
        self.T = np.asarray(T, np.float64)
        self._t2 = np.sum(self.T ** 2, axis=1)

    def distances(self, frames: np.ndarray) -> np.ndarray:
        """(frames, template cells) Euclidean distances."""
        x = np.asarray(frames, np.float64)
        d2 = self._t2[None, :] - 2.0 * x @ self.T.T + np.sum(x * x, axis=1)[:, None]
        return np.sqrt(np.maximum(d2, 0.0))

    def feed(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each new frame: every template's normalised cost of its best path ending
        there (frames, templates), and where that path began (stream frame)."""
        cost = self.distances(frames)
        n_t = len(self.lengths)
        scores = np.empty((len(cost), n_t))
        starts = np.empty((len(cost), n_t), np.int64)
        inf = np.inf
        for i, c in enumerate(cost):
            a = np.where(self._no1, inf, np.roll(self._d1, 1)) + c
            b = np.where(self._no2, inf, np.roll(self._d1, 2)) + 2.0 * c
            e = np.where(self._no1, inf, np.roll(self._d2, 1)) + c
            sa, sb, se = np.roll(self._s1, 1), np.roll(self._s1, 2), np.roll(self._s2, 1)
            d = np.minimum(a, np.minimum(b, e))
            s = np.where(d == a, sa, np.where(d == b, sb, se))
            d = np.where(self._first, c, d)
            s = np.where(self._first, self.t, s)
            self._d2, self._s2 = self._d1, self._s1
            self._d1, self._s1 = d, s
            scores[i] = d[self.ends] / self.lengths
            starts[i] = s[self.ends]
            self.t += 1
        return scores, starts


def best_scores(templates: Sequence[np.ndarray], frames: np.ndarray) -> np.ndarray:
    """Each template's best normalised cost anywhere in `frames` (inf if none fits)."""
    if len(frames) == 0:
        return np.full(len(templates), np.inf)
    sc, _ = SubsequenceDTW(templates).feed(frames)
    return sc.min(axis=0)
