"""The move/position rule on analytic speed profiles and noise-free paths."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.segmentation.split import (
    central_speed,
    move_position_boundary,
    split_index,
    split_move_position,
)

T = np.linspace(0.0, 4.0, 401)


def bell(t: np.ndarray, t0: float, t1: float, amp: float) -> np.ndarray:
    """Minimum-jerk speed profile scaled to peak `amp`, zero outside [t0, t1]."""
    s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return amp * 16.0 * s**2 * (1.0 - s) ** 2


def test_single_bell_splits_at_its_peak() -> None:
    assert split_move_position(T, bell(T, 0.5, 2.5, 0.4)) == pytest.approx(1.5, abs=0.011)


def test_prominent_second_peak_is_the_split() -> None:
    speed = bell(T, 0.3, 1.8, 0.5) + bell(T, 2.0, 3.4, 0.5 * 0.45)
    assert split_move_position(T, speed) == pytest.approx(2.7, abs=0.011)


def test_small_final_approach_is_part_of_position() -> None:
    speed = bell(T, 0.3, 1.8, 0.5) + bell(T, 2.0, 3.4, 0.5 * 0.2)
    assert split_move_position(T, speed) == pytest.approx(1.05, abs=0.011)


def test_threshold_is_the_prominence_fraction() -> None:
    speed = bell(T, 0.3, 1.8, 1.0) + bell(T, 2.0, 3.4, 0.35)
    assert split_move_position(T, speed, prominence_frac=0.3) == pytest.approx(2.7, abs=0.011)
    assert split_move_position(T, speed, prominence_frac=0.4) == pytest.approx(1.05, abs=0.011)


def test_pause_with_jitter_before_release_does_not_move_the_split() -> None:
    rng = np.random.default_rng(1)
    speed = bell(T, 0.3, 2.0, 0.5) + 0.003 * np.abs(rng.standard_normal(T.size))
    assert split_move_position(T, speed) == pytest.approx(1.15, abs=0.08)


def test_monotonic_profiles_fall_back_to_the_global_maximum() -> None:
    assert split_index(np.linspace(1.0, 0.0, 50)) == 0
    assert split_index(np.linspace(0.0, 1.0, 50)) == 49
    assert split_index(np.zeros(10)) == 0
    with pytest.raises(ValueError):
        split_index(np.array([]))


def test_boundary_on_a_noise_free_path_uses_central_differences() -> None:
    t = np.linspace(0.0, 2.0, 2001)
    s = t / 2.0
    x = 0.3 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # minimum jerk over 2 s: peak speed at 1 s
    pos = np.stack([x, 0.5 * x, np.full_like(x, 0.8)], axis=1)
    exact = np.hypot(1.0, 0.5) * 0.3 * 30 * s**2 * (1 - s) ** 2 / 2.0
    np.testing.assert_allclose(central_speed(t, pos), exact, atol=1e-5)
    assert move_position_boundary(t, pos) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("seed", range(40))
def test_prominent_peaks_equal_scipy_find_peaks(seed: int) -> None:
    """Random walks, with flat tops and repeated values (rounded), at several prominences."""
    from scipy.signal import find_peaks

    from lfd_daemon.segmentation.split import prominent_peaks

    rng = np.random.default_rng(seed)
    x = np.round(np.cumsum(rng.normal(0, 1, int(rng.integers(1, 300)))), int(rng.integers(0, 2)))
    for p in (0.0, 0.5, 2.0, 0.3 * float(np.ptp(x)) if x.size else 0.0):
        want, _ = find_peaks(x, prominence=p)
        assert prominent_peaks(x, p) == want.tolist()
