"""Raw MediaPipe hands + depth → one `HandObservation` in camera frame C (pure, stateful).

Depth sources, best first, per frame (DESIGN.md, Perception):
- `depth`: the tracked point's own depth reading, on the hand surface;
- `other-landmarks`: the point is seen but its depth is missing or implausible: the hand's
  depth from the other landmarks plus the point's last observed offset from it;
- `monocular`: no usable depth at all: the person's hand template or the world landmarks
  fitted to the pixels (`monocular.py`), or for a hand from Pose the body's world landmarks
  fitted to its pixels (`body.py`), rescaled by the last depth/monocular ratio when one
  is known;
- `none`: no hand detected.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lfd_daemon.config import KalmanConfig, TrackingConfig
from lfd_daemon.messages import DepthSource, HandObservation, Intrinsics
from lfd_daemon.perception.body import Body, monocular_palm
from lfd_daemon.perception.depth import deproject, landmark_depths
from lfd_daemon.perception.landmarks import WRIST
from lfd_daemon.perception.monocular import monocular_landmarks

_NAN21x3 = np.full((21, 3), np.nan)
_MAX_HAND_SPEED_MPS = 3.0  # a hand depth moving faster than this is a misreading
_SIZE_SAMPLES = 900  # the hand-size-seen estimate keeps the last this many depth frames


@dataclass(frozen=True, eq=False)
class RawHand:
    """One hand as MediaPipe reports it: pixels, world landmarks (m), score, handedness;
    from Pose also the body it belongs to (only the palm's landmarks are set, others NaN)."""

    px: np.ndarray  # (21, 2)
    world: np.ndarray  # (21, 3)
    score: float
    handedness: int  # MediaPipe Hands' label: 0 "Left", 1 "Right" (of a mirrored image)
    body: Body | None = None


def select_hand(hands: list[RawHand], prev_wrist_px: np.ndarray | None) -> RawHand | None:
    """The hand nearest the previously selected one, else the most confident."""
    if not hands:
        return None
    if prev_wrist_px is not None and len(hands) > 1:
        d = [np.linalg.norm(h.px[WRIST] - prev_wrist_px) for h in hands]
        return hands[int(np.argmin(d))]
    return max(hands, key=lambda h: h.score)


class ObservationBuilder:
    """Keeps the memory the fallbacks need: landmark offsets, last hand depth, mono ratio."""

    def __init__(self, tracking: TrackingConfig, kalman: KalmanConfig, weights: np.ndarray,
                 hand_template: np.ndarray | None = None):
        self.cfg = tracking
        self.template = hand_template  # the person's hand (`hand_photo`), for monocular depth
        self.kcfg = kalman
        self.point_idx = np.flatnonzero(weights)
        self.offset = np.full(21, np.nan)  # landmark depth − hand depth, last seen
        self.z_hand: float = float("nan")
        self.t_hand: float = -np.inf
        self.mono_ratio: float = float("nan")
        self.prev_wrist: np.ndarray | None = None
        self._size_seen: deque[float] = deque(maxlen=_SIZE_SAMPLES)

    @property
    def hand_size_seen_m(self) -> float:
        """The hand size (wrist → middle MCP) that would make the monocular estimate agree
        with depth: MediaPipe's own landmarks measured against the depth camera, the number
        to configure as `[tracking] hand_size_m` for colour-only use. NaN before any depth."""
        return float(np.median(self._size_seen)) if self._size_seen else float("nan")

    def build(
        self, index: int, t: float, hands: list[RawHand], depth_m: np.ndarray | None,
        k: Intrinsics,
    ) -> HandObservation:
        hand = select_hand(hands, self.prev_wrist)
        if hand is None:
            self.prev_wrist = None
            return HandObservation(index, t, False, np.full((21, 2), np.nan), _NAN21x3,
                                   _NAN21x3, 0.0, -1, "none", np.full((21, 3), np.nan))
        self.prev_wrist = hand.px[WRIST]
        c = self.cfg
        if hand.body is None:
            mono = monocular_landmarks(hand.px, hand.world, k, c.hand_size_m, self.template)
        else:
            side = "right" if hand.handedness == 0 else "left"
            mono = monocular_palm(hand.body, side, hand.px, k, c.shoulder_width_m,
                                  c.min_visibility)
        z, source = self._depths(t, hand.px, depth_m, mono, hand.body is None)
        if source == "monocular":
            xyz = mono * (self.mono_ratio if np.isfinite(self.mono_ratio) else 1.0)
        else:
            xyz = deproject(hand.px, z, k)
        return HandObservation(index, t, True, hand.px, xyz, hand.world, hand.score,
                               hand.handedness, source, self._std(xyz[:, 2], source))

    def _depths(
        self, t: float, px: np.ndarray, depth_m: np.ndarray | None, mono: np.ndarray,
        hand_scaled: bool,
    ) -> tuple[np.ndarray, DepthSource]:
        if depth_m is None:
            return mono[:, 2], "monocular"
        c = self.cfg
        zl, z_hand = landmark_depths(depth_m, px, tip_fraction=c.tip_fraction,
                                     band_m=c.depth_band_m, percentile=c.depth_percentile,
                                     outlier_m=c.outlier_m)
        # The whole hand's depth jumping faster than a hand moves is misregistered depth.
        jump = abs(z_hand - self.z_hand) if np.isfinite(self.z_hand) else 0.0
        if jump > 0.05 + _MAX_HAND_SPEED_MPS * (t - self.t_hand):
            z_hand = float("nan")
        if not np.isfinite(z_hand):
            return mono[:, 2], "monocular"
        seen = np.isfinite(zl)
        self.offset[seen] = zl[seen] - z_hand
        self.z_hand, self.t_hand = z_hand, t
        z_mono = float(np.nanmedian(mono[:, 2]))
        if z_mono > 0:
            self.mono_ratio = z_hand / z_mono
            if hand_scaled:  # a hand from Pose is scaled by the shoulders, not the hand
                self._size_seen.append(self.cfg.hand_size_m * self.mono_ratio)
        z = np.where(seen, zl, z_hand + np.nan_to_num(self.offset, nan=0.0))
        source: DepthSource = "depth" if seen[self.point_idx].all() else "other-landmarks"
        return z, source

    def _std(self, z: np.ndarray, source: DepthSource) -> np.ndarray:
        """Per-landmark, per-axis measurement std (m), growing with depth as stereo does."""
        k = self.kcfg
        z = np.abs(z)
        lateral = k.px_std_m * np.maximum(z, 0.2)
        if source == "depth":
            axial = k.meas_std_m * np.maximum(z, 0.2) ** 2
        elif source == "other-landmarks":
            axial = np.full_like(z, k.other_landmarks_std_m)
        else:
            axial = k.monocular_std_m * np.maximum(z, 0.2)
            lateral = lateral + 0.1 * axial
        return np.stack([lateral, lateral, axial], axis=-1)
