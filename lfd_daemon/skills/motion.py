"""Motion skills: one DMP named by the user, learned from whole tracks (pure).

A motion is not cut by grasp/release: the demonstration is the tracked point's whole valid
track (or its part between the "start" and "stop" words, when given as a time window).
The track, in C, is RTS-smoothed like a segment (the forward filter's lag would cut the
corners), its still ends (slower than `STILL_FRAC` of the peak speed: the hand resting
before and after) are trimmed, it is moved into W and resampled onto the skill's grid. The
skill is the "goal" DMP of reach/position (`Skill`), so every demonstration is absorbed in its
own canonical frame, by the same sufficient statistics, and a rollout maps the one shape onto
the new start → goal by a similarity: a goal whose displacement is short, reversed or zero
in an axis turns and scales the shape, never mirrors one axis of it or divides by a
demonstrated displacement (movement_primitives issue 70: per-axis scaling by
(g − y0) / (g_demo − y0_demo)).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.segmentation.smooth import rts_smooth
from lfd_daemon.skills._learn import DmpParams, Statistics
from lfd_daemon.skills._resample import Demo, resample_hermite, to_base
from lfd_daemon.skills.skill import DemoRecord, Skill

STILL_FRAC = 0.05
FORMAT = "lfd-motion-skills"
VERSION = 1


@dataclasses.dataclass(frozen=True)
class TrackRules:
    """What a track must be to be learned from (from `[segmentation]` and `[skills]`)."""

    smooth_accel_std: float = 1.5
    smooth_meas_std_m: float = 0.005
    max_gap_s: float = 1.0
    min_duration_s: float = 0.25
    min_samples: int = 8


def track_demo(
    traj: np.ndarray, T_base_cam: np.ndarray, n_samples: int, rules: TrackRules,
    window_s: tuple[float, float] | None = None, what: str = "track",
) -> Demo:
    """A demonstration in W from trajectory.csv rows (N, ≥ 8: t, x, y, z, vx, vy, vz, valid, ...).

    The longest valid run (gaps up to `max_gap_s` bridged by the smoother) inside `window_s`.
    Raises InputError saying why when nothing learnable is left."""
    traj = np.asarray(traj, float)
    if traj.ndim != 2 or traj.shape[1] < 8 or len(traj) == 0:
        raise InputError(f"{what}: empty trajectory")
    t = traj[:, 0]
    ok = (traj[:, 7] == 1) & np.isfinite(traj[:, :4]).all(axis=1)
    if window_s is not None:
        ok &= (t >= window_s[0]) & (t <= window_s[1])
    idx = np.flatnonzero(ok)
    if len(idx) < rules.min_samples:
        raise InputError(f"{what}: {len(idx)} valid samples, need at least {rules.min_samples}")
    breaks = np.flatnonzero(np.diff(t[idx]) > rules.max_gap_s)
    runs = np.split(idx, breaks + 1)
    run = max(runs, key=lambda r: t[r[-1]] - t[r[0]])
    rows = np.arange(run[0], run[-1] + 1)
    measured = ok[rows]
    pos = np.where(measured[:, None], traj[rows, 1:4], 0.0)
    pos, vel = rts_smooth(t[rows], pos, measured, rules.smooth_accel_std, rules.smooth_meas_std_m)
    speed = np.linalg.norm(vel, axis=1)
    moving = np.flatnonzero(speed > STILL_FRAC * speed.max()) if speed.max() > 0 else []
    if len(moving) < rules.min_samples:
        raise InputError(f"{what}: the hand hardly moves ({len(moving)} moving samples, need "
                         f"at least {rules.min_samples})")
    a, b = moving[0], moving[-1] + 1
    ts, pos, vel = t[rows][a:b], pos[a:b], vel[a:b]
    duration = float(ts[-1] - ts[0])
    if duration < rules.min_duration_s:
        raise InputError(f"{what}: the motion lasts {duration:.2f} s, need at least "
                         f"{rules.min_duration_s:g} s")
    pos, vel = to_base(T_base_cam, pos, vel)
    grid = np.linspace(0.0, duration, n_samples)
    pos_r, vel_r = resample_hermite(ts - ts[0], pos, vel, grid)
    return Demo("motion", grid, pos_r, vel_r, np.gradient(vel_r, grid, axis=0))


def learn_motion(name: str, demos: list[Demo], params: DmpParams,
                 skill: Skill | None = None) -> Skill:
    """`skill` (a new one when None) with every demonstration of `demos` absorbed in turn."""
    sk = Skill(name, "goal", params) if skill is None else skill
    for d in demos:
        sk.absorb(d, len(sk.records))
    return sk


def _arr(x: np.ndarray) -> list[Any]:
    return np.asarray(x, float).tolist()


def to_dict(skills: dict[str, Skill]) -> dict[str, Any]:
    """The motion skills file: per name the DMP's parameters, weights, statistics and demos
    (W, SI units; the fields of skills.json's DMP skills)."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "frame": "base",
        "skills": {
            n: {"variant": s.variant, "count": s.count, "dmp": dataclasses.asdict(s.params),
                "weights": _arr(s.weights),
                "statistics": {"A": _arr(s.stats.A), "b": _arr(s.stats.b)},
                "demos": [{"demo": r.demo, "start": _arr(r.start), "goal": _arr(r.goal),
                           "start_velocity": _arr(r.start_velocity),
                           "goal_velocity": _arr(r.goal_velocity), "duration_s": r.duration_s}
                          for r in s.records]}
            for n, s in sorted(skills.items())
        },
    }


def from_dict(d: Any, where: str) -> dict[str, Skill]:
    """The skills of a motion skills file; InputError naming `where` when it is not one."""
    if not isinstance(d, dict) or d.get("format") != FORMAT or d.get("version") != VERSION:
        raise InputError(f"{where} is not a motion skills file (format {FORMAT} {VERSION})")
    out = {}
    try:
        for name, s in d["skills"].items():
            params = DmpParams(**s["dmp"])
            n = params.n_weights
            A = np.asarray(s["statistics"]["A"], float).reshape(n, n)
            b = np.asarray(s["statistics"]["b"], float).reshape(n, 3)
            recs = [DemoRecord(int(r["demo"]), *(np.asarray(r[k], float).reshape(3) for k in
                                                  ("start", "goal", "start_velocity",
                                                   "goal_velocity")), float(r["duration_s"]))
                    for r in s["demos"]]
            if not (np.isfinite(A).all() and np.isfinite(b).all() and recs
                    and len(recs) == int(s["count"])
                    and all(math.isfinite(r.duration_s) and r.duration_s > 0 for r in recs)):
                raise ValueError(f"skill {name!r}: statistics or demos inconsistent")
            sk = Skill(name, "goal", params)
            sk.set_state(Statistics(A, b, len(recs)), recs)
            out[name] = sk
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise InputError(f"{where} is malformed: {type(e).__name__}: {e}") from None
    return out
