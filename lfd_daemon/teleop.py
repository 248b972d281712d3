"""Teleoperation mapping (pure): the filtered hand point and frame in C → a pose target in W,
and the gripper width from the keywords or the pinch.

Positions are not clamped here: the sim owns the workspace clamp, the motion limits (angular
too) and the deadman, so the daemon only maps and stops sending when the track is lost. The
orientation is relative (`OrientationClutch`) and its tilt from vertical is clamped here, where
the mode that allows tilt is known.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.config import TeleopConfig
from lfd_daemon.filtering.rotation import RotationOutput
from lfd_daemon.messages import HandState, Target, TargetKind
from lfd_daemon.perception.landmarks import aperture_m
from lfd_daemon.robot.safety import limit_tilt

Z = np.array([0.0, 0.0, 1.0])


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


class PinchGripper:
    """The gripper width from the thumb-index aperture of the filtered hand.

    Linear from `pinch_closed_m` (closed) to `pinch_open_m` (the gripper's full width), so
    with the defaults (2-10 cm onto 0-8 cm) a millimetre of pinch is a millimetre of gripper.
    Hysteresis as a play operator: the width held moves only once the mapped width is more
    than half the band away, and then by what exceeds it, so the filtered landmarks' jitter
    sends no chatter and a steady pinch gives a steady width; fully closed and fully open
    are reached exactly. The pinch is seen while the filter tracks the hand from an
    observation (not coasting) and both tips are known; else `step` gives NaN.
    """

    def __init__(self, cfg: TeleopConfig, max_width_m: float) -> None:
        self.closed_m, self.open_m = cfg.pinch_closed_m, cfg.pinch_open_m
        self.half_band_m = cfg.pinch_hysteresis_m / 2.0
        self.max_width_m = max_width_m
        self.held_m = math.nan

    def step(self, state: HandState) -> float:
        """The width (m) to command for this state, NaN while the pinch is not seen (the
        held width is kept for when it is seen again)."""
        a = aperture_m(state.landmarks) if state.valid and not state.coasting else math.nan
        if not math.isfinite(a):
            return math.nan
        frac = (a - self.closed_m) / (self.open_m - self.closed_m)
        w = min(max(frac, 0.0), 1.0) * self.max_width_m
        h = self.held_m
        if w in (0.0, self.max_width_m) or not math.isfinite(h):
            self.held_m = w
        elif w > h + self.half_band_m:
            self.held_m = w - self.half_band_m
        elif w < h - self.half_band_m:
            self.held_m = w + self.half_band_m
        return self.held_m


class GripperWidth:
    """The width sent with each teleop target (`[teleop] gripper`), NaN = unchanged.

    `voice`: the keywords' latch (`Gripper`), as before the pinch existed. `pinch`: the
    pinch's width while it is seen, unchanged while it is not. `both`: the pinch while it is
    seen; a keyword heard while it is not closes or opens the gripper until it is seen again.
    """

    def __init__(self, cfg: TeleopConfig, max_width_m: float) -> None:
        self.mode = cfg.gripper
        self.keywords = Gripper(open_m=max_width_m)
        self.pinch = PinchGripper(cfg, max_width_m)
        self.width = math.nan  # unchanged until the first keyword (or a seen pinch)
        self.pinch_seen = False

    def on_state(self, state: HandState) -> float:
        """The width to send with this state's target."""
        if self.mode != "voice":
            w = self.pinch.step(state)
            if math.isfinite(w):
                self.width, self.pinch_seen = w, True
            elif self.pinch_seen:  # just lost: the gripper stays as it is
                self.width, self.pinch_seen = math.nan, False
        return self.width

    def on_word(self, word: str) -> None:
        if self.mode == "voice" or (self.mode == "both" and not self.pinch_seen):
            self.width = self.keywords.after(word, self.width)


@dataclass(frozen=True)
class TeleopMapper:
    """HandState → Target; None while the filter holds no track (the sim's deadman holds)."""

    T_base_camera: np.ndarray  # (4, 4)
    quat_wxyz: np.ndarray  # (4,) the gripper-down orientation

    def target(self, state: HandState, seq: int, t_sent: float, gripper_width: float = math.nan,
               quat_wxyz: np.ndarray | None = None) -> Target | None:
        """`quat_wxyz`: the gripper orientation to command (None: gripper down)."""
        if not state.valid or not (np.isfinite(state.pos).all() and np.isfinite(state.vel).all()):
            return None
        pos, vel = to_base(self.T_base_camera, state.pos, state.vel)
        q = self.quat_wxyz if quat_wxyz is None else quat_wxyz
        return Target(seq, t_sent, TargetKind.POSE, pos, np.array(q, float), vel,
                      float(gripper_width))

    def hold(self, seq: int, t_sent: float) -> Target:
        """Stay where you are (the end of a teleop session): position and velocity unused."""
        return Target(seq, t_sent, TargetKind.HOLD, np.zeros(3), self.quat_wxyz.copy(),
                      np.zeros(3), math.nan)


class OrientationClutch:
    """The gripper orientation from the hand's, relative to the moment of arming.

    Arming is the first frame with an orientation track (again after each loss: a lost track
    declutches): the hand's orientation then means the gripper's last commanded one (gripper
    down at the start). Afterwards the hand's turn since arming, in W, turns the gripper
    (`full`), or only its part about the base z (`yaw`), or nothing (`off`); the result's tilt
    from vertical is clamped (`clamped` counts the frames)."""

    def __init__(self, cfg: TeleopConfig, T_base_camera: np.ndarray, q_down_wxyz: np.ndarray
                 ) -> None:
        self.mode = cfg.orientation
        self.max_tilt_rad = math.radians(cfg.max_tilt_deg)
        self.q_base_camera = qt.from_matrix(np.asarray(T_base_camera, float)[:3, :3])
        self.q_down = qt.normalize(np.asarray(q_down_wxyz, float))
        self.q_cmd = self.q_down
        self._armed: tuple[np.ndarray, np.ndarray] | None = None  # hand in W, gripper
        self.clamped = 0

    def step(self, rot: RotationOutput) -> np.ndarray:
        """The gripper orientation (wxyz, in W) to command with this frame's target."""
        if not rot.valid:
            self._armed = None
            return self.q_cmd
        hand = qt.mul(self.q_base_camera, rot.quat_wxyz)
        if self._armed is None:
            self._armed = (hand, self.q_cmd)
        if self.mode == "off":
            return self.q_cmd
        hand0, grip0 = self._armed
        turn = qt.mul(hand, qt.conj(hand0))  # in W's axes
        if self.mode == "yaw":
            turn = qt.exp(float(qt.swing_twist(turn, Z)[0]) * Z)
        q, clamped = limit_tilt(qt.mul(turn, grip0), self.q_down, self.max_tilt_rad)
        self.clamped += clamped
        self.q_cmd = qt.normalize(q)
        return self.q_cmd
