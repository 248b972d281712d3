"""Incremental learning: one demonstration at a time equals one fit on all of them stacked;
several noisy demonstrations with different starts and goals average into one shape."""

from __future__ import annotations

import numpy as np
import pytest
from dmp_synth import rms

from lfd_daemon.messages import Segment
from lfd_daemon.skills import (
    DmpParams,
    Skill,
    TaskModel,
    canonical_frame,
    demo_from_segment,
)
from lfd_daemon.skills._learn import to_canonical
from lfd_daemon.skills._transform import target_forces

PARAMS = DmpParams()


def shape(variant: str, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A canonical path c(s) from (0,0,0) to (1,0,0) and dc/ds: from rest to rest ("goal"),
    or from rest to a moving end ("goal_velocity"), with a bump off the straight line."""
    if variant == "goal":
        x, xd = 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4
        z = 0.4 * 64 * s**3 * (1 - s) ** 3
        zd = 0.4 * 192 * (s**2 * (1 - s) ** 3 - s**3 * (1 - s) ** 2)
    else:
        x, xd = 2 * s**2 - s**3, 4 * s - 3 * s**2
        z, zd = 0.8 * s**2 * (1 - s), 0.8 * (2 * s - 3 * s**2)
    zeros = np.zeros_like(s)
    return np.column_stack([x, zeros, z]), np.column_stack([xd, zeros, zd])


def motion(variant: str, start, goal, tau: float, n: int):
    """t, pos, vel in W of the shared shape mapped onto start -> goal."""
    frame = canonical_frame(start, goal)
    t = np.linspace(0.0, tau, n)
    c, cd = shape(variant, t / tau)
    return t, frame.point_from(c), frame.vector_from(cd) / tau


def shape_noise(rng: np.random.Generator, t: np.ndarray, sigma_m: float, width: int = 5):
    """Low-pass Gaussian noise (n, 3) of RMS about `sigma_m` (what survives an RTS smoother),
    faded out towards both ends, and its time derivative.

    The fade keeps each demonstration's own start, goal and end velocities exact, so the figure
    measures how shapes average. With noisy ends each single demonstration's error is dominated
    by its four endpoint vectors (start, goal, their velocities), few random numbers, so a lucky
    single one beats the average far more often (see the skills decisions note).
    """
    k = np.exp(-0.5 * (np.arange(-3 * width, 3 * width + 1) / width) ** 2)
    raw = rng.standard_normal((len(t) + len(k) - 1, 3))
    noise = np.column_stack([np.convolve(raw[:, d], k, mode="valid") for d in range(3)])
    noise *= sigma_m / noise.std() * np.sin(np.pi * t / t[-1])[:, None] ** 2
    return noise, np.gradient(noise, t, axis=0)


def demo_of(t, pos, vel, label="reach"):
    return demo_from_segment(Segment(label, 0.0, t[-1], 0, t, pos, vel), np.eye(4),
                             PARAMS.n_samples)


STARTS = [np.array(v) for v in ([0.3, -0.2, 0.1], [0.5, 0.1, 0.3], [0.2, 0.3, 0.05],
                                 [0.45, -0.05, 0.2])]
GOALS = [np.array(v) for v in ([0.6, 0.1, 0.15], [0.25, -0.2, 0.1], [0.55, 0.05, 0.35],
                                [0.45, 0.3, 0.25])]


@pytest.mark.parametrize("variant", ["goal", "goal_velocity"])
def test_incremental_equals_batch(variant, figures):
    rng = np.random.default_rng(7)
    demos = []
    for i, (s, g) in enumerate(zip(STARTS, GOALS, strict=True)):
        t, p, v = motion(variant, s, g, 0.8 + 0.3 * i, 80 + 37 * i)
        noise, noise_d = shape_noise(rng, t, 0.002)
        demos.append(demo_of(t, p + noise, v + noise_d))

    incremental = Skill("s", variant, PARAMS)
    counts = []
    for i, d in enumerate(demos):
        incremental.absorb(d, i)
        counts.append(incremental.count)
    assert counts == [1, 2, 3, 4]

    # batch: every demonstration's rows stacked, ridge as extra rows, one least-squares solve
    rows, rhs = [], []
    for d in demos:
        _, y, yd, ydd = to_canonical(d)
        z, Phi = PARAMS.design(d.t_s / d.duration_s)
        rows.append(Phi)
        rhs.append(target_forces(variant, d.t_s, y, yd, ydd, z, PARAMS.alpha_y, PARAMS.beta_y))
    n = PARAMS.n_weights
    Phi_all = np.vstack([*rows, np.sqrt(PARAMS.ridge) * np.eye(n)])
    F_all = np.vstack([*rhs, np.zeros((n, 3))])
    w_batch = np.linalg.lstsq(Phi_all, F_all, rcond=None)[0]

    rel = float(np.max(np.abs(incremental.weights - w_batch)) / np.max(np.abs(w_batch)))
    figures.record(f"inc_vs_batch_rel_{variant}", rel, "", "<= 1e-9")
    assert np.all(np.isfinite(incremental.weights))
    assert rel <= 1e-9

    # the order of absorption does not matter either
    reverse = Skill("s", variant, PARAMS)
    for i, d in reversed(list(enumerate(demos))):
        reverse.absorb(d, i)
    assert np.max(np.abs(reverse.weights - incremental.weights)) <= 1e-9 * np.max(
        np.abs(w_batch))


@pytest.mark.parametrize("variant", ["goal", "goal_velocity"])
def test_four_noisy_demos_beat_any_single_one(variant, figures):
    """Each noisy demonstration has its own start, goal and duration; all are scored on a
    start and goal none of them had, against the noise-free motion there."""
    rng = np.random.default_rng(11)
    demos = []
    for i, (s, g) in enumerate(zip(STARTS, GOALS, strict=True)):
        t, p, v = motion(variant, s, g, 1.0 + 0.15 * i, 100 + 15 * i)
        noise, noise_d = shape_noise(rng, t, 0.003)
        demos.append(demo_of(t, p + noise, v + noise_d))

    start, goal, tau = np.array([0.4, 0.0, 0.15]), np.array([0.65, 0.25, 0.3]), 1.2
    t_true, p_true, v_true = motion(variant, start, goal, tau, 1201)

    def error(skill: Skill) -> float:
        gv = v_true[-1] if variant == "goal_velocity" else None
        ro = skill.rollout(start, goal, tau, np.zeros(3), gv)
        at = np.column_stack([np.interp(t_true, ro.t_s, ro.pos[:, d]) for d in range(3)])
        return rms(at, p_true)

    singles = []
    for i, d in enumerate(demos):
        one = Skill("s", variant, PARAMS)
        one.absorb(d, i)
        singles.append(error(one))
    together = Skill("s", variant, PARAMS)
    for i, d in enumerate(demos):
        together.absorb(d, i)
    err4 = error(together)
    for i, e in enumerate(singles):
        figures.record(f"{variant}_single_{i}_mm", e * 1e3, "mm")
    figures.record(f"{variant}_four_mm", err4 * 1e3, "mm", "< best single")
    assert together.count == 4
    assert err4 < min(singles)


def test_skill_counts_and_reset():
    from dmp_synth import T_BASE_CAM, pick_and_place

    task = TaskModel()
    for cycle in range(3):
        task.absorb(pick_and_place(cycle=cycle, t0=10.0 * cycle, T_base_cam=T_BASE_CAM),
                    T_BASE_CAM)
    assert {n: s.count for n, s in task.skills.items()} == {"reach": 3, "move": 3, "position": 3}
    assert task.gripper_counts == {"grasp": 3, "release": 3}
    assert [sorted(d.segments) for d in task.demos] == [["move", "position", "reach"]] * 3
    task.reset("move")
    assert task.skills["move"].count == 0 and task.skills["move"].records == []
    assert not np.any(task.skills["move"].weights)
    assert task.skills["reach"].count == 3
    assert len(task.demos) == 3  # the demonstrations stay for a replay
    task.reset("grasp")
    assert task.gripper_counts["grasp"] == 0
    with pytest.raises(KeyError):
        task.reset("wave")
