"""The pick-and-place path of the tracked point, its timeline and the artefact episodes (pure).

A cycle is: rest, reach (rest → pick), a pause at the grasp, move (pick → above the place,
with a lift), a slow final approach (the position motion), a pause before release, retreat.
Each motion is a minimum-jerk submovement (Flash & Hogan 1985), so speed is zero at both ends
and the final approach shows as its own, smaller speed peak.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lfd_daemon import quaternion as qt
from lfd_daemon.messages import Intrinsics

EPISODE_KINDS = ("dropout", "misregistration", "no_hand")


@dataclass(frozen=True)
class Phase:
    """One designed piece of the motion; labels rest reach grasp move position release retreat."""

    label: str
    t_start: float
    t_end: float
    cycle: int


@dataclass(frozen=True)
class Episode:
    """Frames [first, last] (inclusive) that carry one kind of artefact."""

    kind: str  # one of EPISODE_KINDS
    first: int
    last: int
    t_start: float
    t_end: float
    offset_px: tuple[float, float] = (0.0, 0.0)  # misregistration: depth shift vs colour


@dataclass(frozen=True)
class Submovement:
    """A minimum-jerk displacement `delta_m` over [t0, t0 + T], plus a sine lift along `up`."""

    t0: float
    T: float
    delta_m: np.ndarray
    lift_m: float = 0.0


@dataclass(frozen=True)
class Turn:
    """A turning hand (`synth --turn`): roll in the image plane and tilt out of it, each a
    sine of time (rad, s); the hand plane's rotation is R_x(tilt_x) R_y(tilt_y) R_z(roll)."""

    roll: tuple[float, float, float, float]  # mean, amplitude, period, phase
    tilt_x: tuple[float, float, float]  # amplitude, period, phase: about the image's x axis
    tilt_y: tuple[float, float, float]  # ... and its y axis


MAX_TURN_ROLL = np.radians(60.0)
MAX_TURN_TILT = np.radians(25.0)


def sample_turn(rng: np.random.Generator) -> Turn:
    """A roll that sweeps most of ±60° and tilts that reach 15-25°, each slow enough that a
    hand moving things could do it (periods 3-6 s)."""
    amp = float(rng.uniform(np.radians(40.0), MAX_TURN_ROLL))
    mean = float(rng.uniform(-1.0, 1.0)) * (MAX_TURN_ROLL - amp)
    roll = (mean, amp, float(rng.uniform(3.5, 5.5)), float(rng.uniform(0, 2 * np.pi)))

    def tilt() -> tuple[float, float, float]:
        return (float(rng.uniform(np.radians(15.0), MAX_TURN_TILT)), float(rng.uniform(3.0, 6.0)),
                float(rng.uniform(0, 2 * np.pi)))

    return Turn(roll, tilt(), tilt())


def _sine(p: tuple[float, float, float], t_s: np.ndarray) -> np.ndarray:
    amp, period, phase = p
    return amp * np.sin(2.0 * np.pi * np.asarray(t_s, float) / period + phase)


def turn_quats(turn: Turn, t_s: np.ndarray) -> np.ndarray:
    """(N, 4) rotation of the hand plane in C at `t_s` (photo plane → C)."""
    mean, amp, period, phase = turn.roll
    roll = mean + _sine((amp, period, phase), t_s)
    ex, ey, ez = np.eye(3)
    rx = qt.exp(_sine(turn.tilt_x, t_s)[:, None] * ex)
    ry = qt.exp(_sine(turn.tilt_y, t_s)[:, None] * ey)
    return qt.mul(rx, qt.mul(ry, qt.exp(roll[:, None] * ez)))


@dataclass(frozen=True, eq=False)
class Plan:
    """The whole designed motion; evaluate it with `position` at any times."""

    start_m: np.ndarray  # (3,) tip at t = 0, camera frame C
    up: np.ndarray  # (3,) world up expressed in C
    moves: tuple[Submovement, ...]
    phases: tuple[Phase, ...]
    grasp_t: tuple[float, ...]
    release_t: tuple[float, ...]
    duration_s: float
    roll: tuple[float, float, float, float] = (0.0, 0.0, 1.0, 0.0)  # mean, amp, period, phase
    tilt_rad: tuple[float, float] = (0.0, 0.0)  # about the image's vertical and horizontal axes
    episodes: tuple[Episode, ...] = field(default_factory=tuple)
    turn: Turn | None = None  # a turning hand: drawn in perspective, `roll`/`tilt` unused


def min_jerk(s: np.ndarray) -> np.ndarray:
    """10s³ − 15s⁴ + 6s⁵ on [0, 1], clamped outside."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def position(plan: Plan, t_s: np.ndarray) -> np.ndarray:
    """(N, 3) noise-free tip positions in C at times `t_s`."""
    t_s = np.asarray(t_s, dtype=np.float64)
    out = np.broadcast_to(plan.start_m, (t_s.size, 3)).copy()
    for m in plan.moves:
        s = min_jerk((t_s - m.t0) / m.T)
        out += s[:, None] * m.delta_m[None, :]
        if m.lift_m:
            out += (m.lift_m * np.sin(np.pi * s))[:, None] * plan.up[None, :]
    return out


def roll_rad(plan: Plan, t_s: np.ndarray) -> np.ndarray:
    """In-plane rotation of the hand image at `t_s`: a slow sway, as a hand turns while moving."""
    mean, amp, period, phase = plan.roll
    return mean + amp * np.sin(2.0 * np.pi * np.asarray(t_s) / period + phase)


def frame_times(plan: Plan, fps: float, max_duration_s: float | None = None) -> np.ndarray:
    dur = plan.duration_s if max_duration_s is None else min(plan.duration_s, max_duration_s)
    return np.arange(int(np.floor(dur * fps)) + 1) / fps


@dataclass(frozen=True)
class Keypoints:
    """Where the tip rests, picks and places in each cycle (C, metres); rests has cycles + 1."""

    rests: np.ndarray  # (cycles + 1, 3)
    picks: np.ndarray  # (cycles, 3)
    places: np.ndarray  # (cycles, 3)
    lifts_m: np.ndarray  # (cycles,)
    approach_m: np.ndarray  # (cycles, 3) place → start of the final approach


def build_plan(kp: Keypoints, up: np.ndarray, rng: np.random.Generator) -> Plan:
    """The timeline of all cycles through `kp`, with seeded durations and pauses."""
    t = 0.0
    moves: list[Submovement] = []
    phases: list[Phase] = []
    grasps: list[float] = []
    releases: list[float] = []
    cycles = len(kp.picks)
    for c in range(cycles):
        rest = float(rng.uniform(0.5, 0.7) if c == 0 else rng.uniform(0.3, 0.5))
        phases.append(Phase("rest", t, t + rest, c))
        t += rest
        T_reach = float(rng.uniform(1.0, 1.4))
        moves.append(Submovement(t, T_reach, kp.picks[c] - kp.rests[c]))
        phases.append(Phase("reach", t, t + T_reach, c))
        t += T_reach
        pause = float(rng.uniform(0.6, 0.8))
        grasps.append(t + float(rng.uniform(0.05, 0.15)))
        phases.append(Phase("grasp", t, t + pause, c))
        t += pause
        pre = kp.places[c] + kp.approach_m[c]
        T_move = float(rng.uniform(1.2, 1.6))
        moves.append(Submovement(t, T_move, pre - kp.picks[c], float(kp.lifts_m[c])))
        # The slow final approach starts as the move's speed has all but died out, so the
        # two speed peaks stay apart (the segmenter splits at the last prominent one).
        t_app = t + 0.97 * T_move
        phases.append(Phase("move", t, t_app, c))
        T_app = float(rng.uniform(0.55, 0.7))
        moves.append(Submovement(t_app, T_app, -kp.approach_m[c]))
        phases.append(Phase("position", t_app, t_app + T_app, c))
        t = t_app + T_app
        hold = float(rng.uniform(0.5, 0.7))
        releases.append(t + hold)
        phases.append(Phase("release", t, t + hold, c))
        t += hold + 0.15
        T_ret = float(rng.uniform(0.9, 1.2))
        moves.append(Submovement(t, T_ret, kp.rests[c + 1] - kp.places[c]))
        phases.append(Phase("retreat", t, t + T_ret, c))
        t += T_ret
    phases.append(Phase("rest", t, t + 0.5, cycles))
    t += 0.5
    roll = (float(rng.uniform(-0.15, 0.15)), float(rng.uniform(0.05, 0.1)),
            float(rng.uniform(3.0, 5.0)), float(rng.uniform(0, 2 * np.pi)))
    tilt = (float(rng.uniform(-0.25, 0.25)), float(rng.uniform(-0.15, 0.15)))
    return Plan(kp.rests[0].copy(), up, tuple(moves), tuple(phases), tuple(grasps),
                tuple(releases), t, roll, tilt)


def _frames(t0: float, dur: float, fps: float) -> tuple[int, int]:
    """The frames of an episode of at least `dur` seconds (frame count × period) from `t0`."""
    first = int(np.ceil(t0 * fps - 1e-9))
    return first, first + max(1, int(np.ceil(dur * fps - 1e-6))) - 1


def place_episodes(
    plan: Plan,
    fps: float,
    rng: np.random.Generator,
    *,
    dropout_s: float,
    misreg_s: float,
    no_hand_s: float,
    misreg_px: tuple[float, float],
    image_vel: np.ndarray,
) -> tuple[Episode, ...]:
    """One episode of each kind per cycle, where each is hardest and yet honest.

    Misregistration while the hand moves fast (a lagging depth frame, as in real RGB-D
    data), offset against the image motion; the fingertip dropout near the pick or the place;
    the no-hand episode during the retreat. `image_vel` (N, 2) is the tip's pixel velocity at
    the frame times.
    """
    eps: list[Episode] = []
    by = {(p.label, p.cycle): p for p in plan.phases}
    cycles = len(plan.grasp_t)
    for c in range(cycles):
        mv = by[("move", c)]
        t0 = _within(rng, mv.t_start + 0.15, mv.t_end - misreg_s - 0.15)
        first, last = _frames(t0, misreg_s, fps)
        v = image_vel[min((first + last) // 2, len(image_vel) - 1)]
        ang = np.arctan2(-v[1], -v[0]) + rng.uniform(-0.35, 0.35)
        mag = rng.uniform(*misreg_px)
        off = (float(mag * np.cos(ang)), float(mag * np.sin(ang)))
        eps.append(Episode("misregistration", first, last, first / fps, last / fps, off))

        if rng.random() < 0.5:
            win = by[("reach", c)]
            t0 = float(rng.uniform(win.t_end - 0.5, win.t_end))
        else:
            win = by[("position", c)]
            t0 = float(rng.uniform(win.t_start + 0.1, win.t_end))
        first, last = _frames(t0, dropout_s, fps)
        eps.append(Episode("dropout", first, last, first / fps, last / fps))

        rt = by[("retreat", c)]
        t0 = _within(rng, rt.t_start + 0.1, rt.t_end - no_hand_s - 0.2)
        first, last = _frames(t0, no_hand_s, fps)
        eps.append(Episode("no_hand", first, last, first / fps, last / fps))
    return tuple(sorted(eps, key=lambda e: e.first))


def _within(rng: np.random.Generator, a: float, b: float) -> float:
    return float(rng.uniform(a, max(a, b)))


def episode_masks(episodes: tuple[Episode, ...], n: int) -> dict[str, np.ndarray]:
    """Per-frame booleans (n,) for each episode kind."""
    out = {k: np.zeros(n, bool) for k in EPISODE_KINDS}
    for e in episodes:
        out[e.kind][max(0, e.first) : min(n, e.last + 1)] = True
    return out


def project(k: Intrinsics, xyz: np.ndarray) -> np.ndarray:
    """(..., 3) points in C → (..., 2) pixels (pinhole, no distortion)."""
    z = xyz[..., 2]
    return np.stack([k.fx * xyz[..., 0] / z + k.cx, k.fy * xyz[..., 1] / z + k.cy], axis=-1)


def hand_pixels(
    k: Intrinsics, tip_m: np.ndarray, roll: np.ndarray, offsets_m: np.ndarray
) -> np.ndarray:
    """(N, 21, 2) landmark pixels: the hand photo pasted flat, scaled by f/z at the tip depth.

    `offsets_m` (21, 2) are the landmarks relative to the tip in the hand's plane, metres.
    """
    c, s = np.cos(roll), np.sin(roll)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (N, 2, 2)
    rotated = np.einsum("nij,lj->nli", rot, offsets_m)
    scale = k.fx / tip_m[:, 2]
    return project(k, tip_m)[:, None, :] + scale[:, None, None] * rotated


def _extent(offsets_m: np.ndarray, max_roll: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounding box (min xy, max xy) of the hand's landmarks about the tip over ±max_roll."""
    angles = np.linspace(-max_roll, max_roll, 9)
    pts = hand_pixels(_UNIT, np.tile([0.0, 0.0, 1.0], (9, 1)), angles, offsets_m)
    return pts.reshape(-1, 2).min(0), pts.reshape(-1, 2).max(0)


DEPTH_SPREAD = 0.12  # pick and place depths vary ± this share of the distance
MOVE_M = (0.2, 0.35)  # lateral pick → place distance, as on a table in front of a person
_MIN_MOVE_M = 0.12


def sample_keypoints(
    k: Intrinsics,
    offsets_m: np.ndarray,
    distance_m: float,
    cycles: int,
    up: np.ndarray,
    rng: np.random.Generator,
    *,
    margin_px: float = 6.0,
    max_roll: float = 0.3,
) -> Keypoints:
    """Rest, pick and place points such that the whole hand stays in the image.

    Pick and place lie `MOVE_M` apart sideways (less where the view is narrow), on either
    side; their depths vary ± `DEPTH_SPREAD`·distance; the hand rests nearer, low in the view.
    """
    lo, hi = _extent(offsets_m, max_roll)
    n_rest = cycles + 1

    def box(z: float, rise_m: float) -> tuple[float, float, float, float]:
        """Where the tip may be at depth z (metric x range, pixel v range)."""
        f = k.fx / z
        u0, u1 = margin_px - lo[0] * f, k.width - 1 - margin_px - hi[0] * f
        v0, v1 = margin_px - lo[1] * f + rise_m * f, k.height - 1 - margin_px - hi[1] * f
        if u1 <= u0 or v1 <= v0:
            raise ValueError("hand does not fit")
        return (u0 - k.cx) / k.fx * z, (u1 - k.cx) / k.fx * z, v0, v1

    def at(x: float, z: float, v: float) -> np.ndarray:
        return np.array([x, (v - k.cy) / k.fy * z, z])

    def vert(b: tuple[float, float, float, float], fv: tuple[float, float]) -> float:
        return b[2] + (b[3] - b[2]) * rng.uniform(*fv)

    lifts = rng.uniform(0.03, 0.06, cycles)
    rise_up = rng.uniform(0.06, 0.08, cycles)
    rests = []
    for _ in range(n_rest):
        z = distance_m - 0.05 + rng.uniform(-0.02, 0.02)
        b = box(z, 0.0)
        x = b[0] + (b[1] - b[0]) * rng.uniform(0.35, 0.65)
        rests.append(at(x, z, vert(b, (0.6, 1.0))))
    spread = DEPTH_SPREAD * distance_m
    picks, places, approach = [], [], []
    for c in range(cycles):
        rise = lifts[c] + rise_up[c] + 0.01
        zp, zq = distance_m + rng.uniform(-spread, spread, 2)
        bp, bq = box(zp, rise), box(zq, rise)
        sign = 1.0 if rng.random() < 0.5 else -1.0
        # Pick x so that pick and place (x + sign·L) both lie in their boxes.
        room = max(bq[1] - bp[0], bp[1] - bq[0]) if sign > 0 else max(bp[1] - bq[0], 0.0)
        length = min(float(rng.uniform(*MOVE_M)), room)
        if length < _MIN_MOVE_M:
            sign, length = -sign, min(float(rng.uniform(*MOVE_M)),
                                      max(bq[1] - bp[0], bp[1] - bq[0]))
        if length < _MIN_MOVE_M:
            raise ValueError("hand does not fit")
        d = sign * length
        x_lo, x_hi = max(bp[0], bq[0] - d), min(bp[1], bq[1] - d)
        if x_hi < x_lo:
            sign, d = -sign, -d
            x_lo, x_hi = max(bp[0], bq[0] - d), min(bp[1], bq[1] - d)
        if x_hi < x_lo:
            raise ValueError("hand does not fit")
        x = float(rng.uniform(x_lo, x_hi))
        p = at(x, zp, vert(bp, (0.0, 1.0)))
        q = at(x + d, zq, vert(bq, (0.0, 1.0)))
        back = p - q
        back -= np.dot(back, up) * up
        back /= max(np.linalg.norm(back), 1e-9)
        picks.append(p)
        places.append(q)
        approach.append(rise_up[c] * up + 0.02 * back)
    return Keypoints(np.array(rests), np.array(picks), np.array(places), lifts,
                     np.array(approach))


def fits(k: Intrinsics, tip_m: np.ndarray, roll: np.ndarray, offsets_m: np.ndarray,
         margin_px: float = 4.0) -> bool:
    """Whether every landmark stays inside the image at every one of these frames."""
    px = hand_pixels(k, tip_m, roll, offsets_m)
    return bool(np.all(px[..., 0] >= margin_px) & np.all(px[..., 0] <= k.width - 1 - margin_px)
                & np.all(px[..., 1] >= margin_px) & np.all(px[..., 1] <= k.height - 1 - margin_px))


_UNIT = Intrinsics(1.0, 1.0, 0.0, 0.0, 1, 1)
