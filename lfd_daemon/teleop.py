"""Teleoperation mapping (pure): the filtered hand point in C → a pose target in W.

No clamping or rate limiting here: the sim owns the workspace clamp, the motion limits and the
deadman, so the daemon only maps and stops sending when the track is lost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfd_daemon.messages import HandState, Target, TargetKind


def to_base(T_base_camera: np.ndarray, pos_c: np.ndarray, vel_c: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """A point and its velocity from the camera frame C into the base frame W."""
    R, p = T_base_camera[:3, :3], T_base_camera[:3, 3]
    return R @ pos_c + p, R @ vel_c


@dataclass(frozen=True)
class Gripper:
    """Widths commanded after the keywords: closed after "grasp", open after "release"."""

    open_m: float
    closed_m: float = 0.0

    def after(self, word: str, current: float) -> float:
        """The width to command from now on, given the event `word` (others leave it)."""
        if word == "grasp":
            return self.closed_m
        if word == "release":
            return self.open_m
        return current


@dataclass(frozen=True)
class TeleopMapper:
    """HandState → Target; None while the filter holds no track (the sim's deadman holds)."""

    T_base_camera: np.ndarray  # (4, 4)
    quat_wxyz: np.ndarray  # (4,) the gripper-down orientation

    def target(self, state: HandState, seq: int, t_sent: float, gripper_width: float = math.nan
               ) -> Target | None:
        if not state.valid or not (np.isfinite(state.pos).all() and np.isfinite(state.vel).all()):
            return None
        pos, vel = to_base(self.T_base_camera, state.pos, state.vel)
        return Target(seq, t_sent, TargetKind.POSE, pos, self.quat_wxyz.copy(), vel,
                      float(gripper_width))

    def hold(self, seq: int, t_sent: float) -> Target:
        """Stay where you are (the end of a teleop session): position and velocity unused."""
        return Target(seq, t_sent, TargetKind.HOLD, np.zeros(3), self.quat_wxyz.copy(),
                      np.zeros(3), math.nan)
