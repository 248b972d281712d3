"""The move/position boundary (DESIGN.md, Segmentation), shared with the synthetic truth.

Between grasp and release the hand first transports the object (move) and then brings it
into place (position). The split is the last speed maximum whose prominence is at least
`prominence_frac` of the window's peak speed; position is the decreasing stretch after it and
runs to release, so a pause before release (near-zero speed, tiny bumps of small prominence)
does not cut it short.
"""

from __future__ import annotations

import numpy as np

PROMINENCE_FRAC = 0.3


def _base(x: list[float], peak: int, step: int) -> float:
    """The lowest sample from `peak` towards `step` before the signal rises above it."""
    top, low, k = x[peak], x[peak], peak
    while 0 <= k < len(x) and x[k] <= top:
        low = min(low, x[k])
        k += step
    return low


def prominent_peaks(x: np.ndarray, min_prominence: float) -> list[int]:
    """Interior maxima of `x` whose prominence is at least `min_prominence`, in order: what
    `scipy.signal.find_peaks(x, prominence=min_prominence)` returns (a flat top counts at its
    middle; checked against it in the tests). Our own because importing scipy.signal costs
    the daemon's startup 0.5-0.8 s, and the windows are a few hundred samples."""
    x = np.asarray(x, float).tolist()
    n, out, i = len(x), [], 1
    while i < n - 1:
        if x[i - 1] < x[i]:
            j = i + 1
            while j < n - 1 and x[j] == x[i]:
                j += 1
            if x[j] < x[i]:
                peak = (i + j - 1) // 2
                bases = (_base(x, peak, -1), _base(x, peak, 1))
                if x[peak] - max(bases) >= min_prominence:
                    out.append(peak)
            i = j
        else:
            i += 1
    return out


def split_index(speed: np.ndarray, prominence_frac: float = PROMINENCE_FRAC) -> int:
    """Index of the last prominent speed maximum; the global maximum when there is none.

    Only interior maxima are peaks, so a speed profile that is monotonic over the window (no
    interior maximum) falls back to its largest sample.
    """
    speed = np.asarray(speed, float)
    if speed.ndim != 1 or speed.size == 0:
        raise ValueError("speed must be a non-empty 1-D array")
    peak = float(np.max(speed))
    if not peak > 0.0:
        return 0
    peaks = prominent_peaks(speed, prominence_frac * peak)
    return peaks[-1] if peaks else int(np.argmax(speed))


def split_move_position(
    t: np.ndarray, speed: np.ndarray, prominence_frac: float = PROMINENCE_FRAC
) -> float:
    """The time (s) where move ends and position begins, from speed samples at times `t`."""
    t = np.asarray(t, float)
    if t.shape != np.shape(speed):
        raise ValueError("t and speed must have the same shape")
    return float(t[split_index(speed, prominence_frac)])


def central_speed(t_s: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """|v| by (second-order, non-uniform) central differences of positions (N, 3)."""
    t_s = np.asarray(t_s, float)
    pos = np.asarray(pos, float)
    if len(t_s) < 2:
        return np.zeros(len(t_s))
    return np.linalg.norm(np.gradient(pos, t_s, axis=0), axis=1)


def move_position_boundary(
    t_s: np.ndarray, pos: np.ndarray, prominence_frac: float = PROMINENCE_FRAC
) -> float:
    """The same boundary on a noise-free grasp→release path (the synthetic ground truth)."""
    return split_move_position(t_s, central_speed(t_s, pos), prominence_frac)
