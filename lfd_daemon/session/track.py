"""Per-frame hand tracking: MediaPipe hands + depth → observation → Kalman → `HandState`.

Pure: detection happens outside (it is the expensive, threaded part); this combines its
result with depth, filters all 21 landmarks and derives the tracked point.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.filtering.kalman import HandKalman
from lfd_daemon.messages import HandObservation, HandState, Intrinsics
from lfd_daemon.perception.landmarks import point_weights
from lfd_daemon.perception.observe import ObservationBuilder, RawHand

_NAN3 = np.full(3, np.nan)


class HandTrack:
    def __init__(self, cfg: Config, hand_template: np.ndarray | None = None) -> None:
        self.weights = point_weights(cfg.tracking.point)
        self.observer = ObservationBuilder(cfg.tracking, cfg.kalman, self.weights, hand_template)
        self.kalman = HandKalman(cfg.kalman, n_points=21)

    @property
    def hand_size_seen_m(self) -> float:
        """See `ObservationBuilder.hand_size_seen_m` (NaN without depth)."""
        return self.observer.hand_size_seen_m

    def point(self, landmarks: np.ndarray) -> np.ndarray:
        """The tracked point from (21, 3) landmarks (NaN where any of its landmarks is)."""
        idx = np.flatnonzero(self.weights)
        return self.weights[idx] @ landmarks[idx]

    def step(
        self, index: int, t: float, hands: list[RawHand], depth_m: np.ndarray | None,
        k: Intrinsics,
    ) -> tuple[HandObservation, HandState]:
        obs = self.observer.build(index, t, hands, depth_m, k)
        out = (self.kalman.step(t, obs.xyz, obs.meas_std) if obs.detected
               else self.kalman.step(t, None, None))
        pos = self.point(out.pos)
        if out.valid and np.isfinite(pos).all():  # the tracked point itself has a state
            state = HandState(index, t, True, pos, self.point(out.vel), out.pos, out.coasting)
        else:
            state = HandState(index, t, False, _NAN3, _NAN3, np.full((21, 3), np.nan), False)
        return obs, state
