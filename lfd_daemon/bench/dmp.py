"""Skill benchmarks, side by side with movement_primitives (DESIGN.md: medians of 100 runs
after warm-up). Fit: a 3-D, 300-sample segment with 50 weights, resampling included. Rollout:
a whole 1.5 s move (goal-velocity DMP) at 1 kHz. `mp_*` are movement_primitives'
`DMPWithFinalVelocity.imitate` and `.open_loop` on the same data, each ours' reference; it is
a test dependency, so its figures are left out when it is not installed."""

from __future__ import annotations

import numpy as np

from lfd_daemon.bench.common import times_ms
from lfd_daemon.bench.figures import Figure
from lfd_daemon.messages import Segment
from lfd_daemon.skills._learn import DmpParams
from lfd_daemon.skills._resample import demo_from_segment
from lfd_daemon.skills.skill import Skill

RUNS = 100
WARMUP = 5
TAU_S = 1.5


def _segment(n: int, tau: float) -> Segment:
    t = np.linspace(0.0, tau, n)
    s = t / tau
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = np.column_stack([0.4 * mj, 0.2 * mj + 0.05 * np.sin(np.pi * s), 0.1 * np.sin(np.pi * s)])
    return Segment("move", 0.0, tau, 0, t, pos, np.gradient(pos, t, axis=0))


def run_benchmarks(runs: int = RUNS) -> list[Figure]:
    """Ours and movement_primitives' fit and rollout (ms), whole and per second of motion;
    each of ours has mp's as its reference (ratio < 1: ours is faster)."""
    seg = _segment(300, TAU_S)
    params = DmpParams(n_weights=50)
    T = np.eye(4)

    def fit() -> Skill:
        skill = Skill("move", "goal_velocity", params)
        skill.absorb(demo_from_segment(seg, T, params.n_samples), 0)
        _ = skill.weights
        return skill

    skill = fit()
    assert seg.t_s is not None and seg.pos is not None
    start, goal = seg.pos[0], seg.pos[-1] + 0.05
    times = {
        "fit_300x50": times_ms(fit, runs, WARMUP),
        "rollout_move_1p5s_1khz": times_ms(
            lambda: skill.rollout(start, goal, TAU_S, np.zeros(3), np.array([0.2, 0.0, 0.0])),
            runs, WARMUP),
    }
    try:
        from movement_primitives.dmp import DMPWithFinalVelocity
    except ImportError:
        mp_times = {}
    else:
        mp = DMPWithFinalVelocity(n_dims=3, execution_time=TAU_S, dt=0.001, n_weights_per_dim=50)
        t_s, pos = seg.t_s, seg.pos
        mp_times = {"fit_300x50": times_ms(lambda: mp.imitate(t_s, pos), runs, WARMUP),
                    "rollout_move_1p5s_1khz": times_ms(mp.open_loop, runs, WARMUP)}
    out: list[Figure] = []
    for name, ms in times.items():
        for suffix, unit, scale in (("ms", "ms", 1.0), ("ms_per_s", "ms/s", 1.0 / TAU_S)):
            ref = None
            if name in mp_times:
                ref = Figure.of(f"mp_{name}_{suffix}", unit, [t * scale for t in mp_times[name]])
            out.append(Figure.of(f"skills_{name}_{suffix}", unit, [t * scale for t in ms], ref))
            if ref is not None:
                out.append(ref)
    return out
