"""Motion fusion (`[voice] fusion = "motion"`): the hand's slow-downs check and complete the words.

A grasp happens where the hand arrives at its reach target and slows; a release where it
slows again after the move, just before it leaves. So a *slow-down* is a stretch of at least
`MIN_DWELL_S` where the smoothed speed stays below `SLOW_FRAC` of the window's peak speed (the
brief dip between the move's and the position's speed peaks is shorter than that). Inside a
slow-down the hand is *still* where the speed is below `STILL_FRAC` of the peak: a grasp
closes `GRASP_AFTER_S` after the hand comes to rest, a release opens `RELEASE_BEFORE_S` before
it sets off again (the hand lets go, then leaves).

- A keyword whose onset is farther than `NEAR_S` from every slow-down is flagged.
- Two words in the same slow-down (`same_rest`) have no motion between them: a release in
  its grasp's rest, or a grasp in the rest where its reach begins, is a false word.
- A grasp heard while the hand stays open (`closes_near`) is a false word where the aperture
  can tell (from the second cycle on, for a hand that visibly closes). One heard after the
  hand closed in the slow-down and set off with the object (`late_grasp`) is placed back
  where the hand came to rest.
- A release without a grasp: the grasp is placed where the hand comes to rest in the last
  slow-down before the one the release falls in.
- A grasp while holding (the release was missed): the release is placed where the hand sets
  off at the end of the first slow-down after the previous grasp's own.
- A release while holding whose move shows two slow-downs or more (the release and the next
  grasp were missed): both are placed, the release in the first and the grasp in the last,
  unless the hand's aperture shows it stayed closed between them (pauses while carrying).
- A reach holds a cycle neither word of which was heard where the hand's aperture shows it
  closed (a *hold*) across two of its slow-downs: the pick is the first slow-down that ends
  after the hand closed and the place the last that starts before it opened, and both words
  are placed there. A reach with three slow-downs or more (a rest, a pick, a place) and no
  such hold is reported and not learned as a reach.

Pure functions on a window's times and speeds; the segmenter calls them.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

SMOOTH_S = 0.1  # σ of the Gaussian the positions are smoothed with
SLOW_FRAC = 0.1  # slow: speed below this × the window's peak speed
# chosen on the synthetic seed 4 recording only (DECISIONS.md); evaluated on others
STILL_FRAC = 0.02  # still: below this × the peak
GRASP_AFTER_S = 0.05  # grasp: this long after the hand comes to rest
RELEASE_BEFORE_S = 0.05  # release: this long before it sets off
MIN_DWELL_S = 0.25  # a slow stretch at least this long is a slow-down
NEAR_S = 0.3  # a keyword this close to a slow-down agrees (a spotter onset's tolerance)
UNHEARD_CYCLE_SLOWDOWNS = 3  # in a reach: a rest, then a pick and a place (a whole cycle)
# a hand that closed: its closed aperture (10th percentile) below this × its open one (90th);
# the tuning seeds 31 and 7 of `synth --pinch` give 0.42-0.44, a hand that never closes 0.97
HOLD_CONTRAST = 0.75


def smoothed_speed(t_s: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """|v| of positions (N, 3) smoothed by a Gaussian of `SMOOTH_S` (in samples at the median
    step), by central differences: non-causal like the RTS smoother, but vectorised, since the
    check runs in the live loop at every event (RTS over a window costs tens of ms)."""
    if len(t_s) < 3:
        return np.zeros(len(t_s))
    sigma = SMOOTH_S / float(np.median(np.diff(t_s)))
    smooth = gaussian_filter1d(np.asarray(pos, float), sigma, axis=0, mode="nearest")
    return np.linalg.norm(np.gradient(smooth, t_s, axis=0), axis=1)


def slowdowns(t_s: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """(k, 4) slow-downs of a window in time order: start, end, first and last still time
    (the sample of least speed when none is still)."""
    t_s, speed = np.asarray(t_s, float), np.asarray(speed, float)
    if t_s.size < 2 or not np.max(speed) > 0.0:
        return np.empty((0, 4))
    peak = np.max(speed)
    edges = np.diff(np.r_[0, (speed < SLOW_FRAC * peak).astype(np.int8), 0])
    rows = []
    for i, j in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if t_s[j - 1] - t_s[i] < MIN_DWELL_S:
            continue
        still = i + np.flatnonzero(speed[i:j] < STILL_FRAC * peak)
        if not still.size:
            still = i + np.array([np.argmin(speed[i:j])])
        rows.append((t_s[i], t_s[j - 1], t_s[still[0]], t_s[still[-1]]))
    return np.array(rows).reshape(-1, 4)


def near_slowdown(t: float, spans: np.ndarray) -> bool:
    """Whether `t` lies within `NEAR_S` of a slow-down."""
    return bool(np.any((spans[:, 0] - NEAR_S <= t) & (t <= spans[:, 1] + NEAR_S)))


def _containing(t: float, spans: np.ndarray) -> int | None:
    """Index of the slow-down nearest `t` if `t` is near one."""
    if not near_slowdown(t, spans):
        return None
    d = np.maximum(spans[:, 0] - t, 0.0) + np.maximum(t - spans[:, 1], 0.0)
    return int(np.argmin(d))


def same_rest(spans: np.ndarray, t_a: float, t_b: float) -> bool:
    """Whether `t_a` and `t_b` fall in the same slow-down (each within `NEAR_S` of it): the
    hand did not move between them."""
    a = _containing(t_a, spans)
    return a is not None and a == _containing(t_b, spans)


def missing_grasp(spans: np.ndarray, t_release: float) -> float | None:
    """Grasp time for a release heard without one: the arrival of the slow-down before the
    release's own; None when the motion shows none."""
    own = _containing(t_release, spans)
    end = spans[own, 0] if own is not None else t_release
    before = spans[spans[:, 1] < end]
    if not len(before):
        return None
    return float(min(before[-1, 2] + GRASP_AFTER_S, before[-1, 1]))


def _bounds(spans: np.ndarray, t_from: float, t_to: float) -> tuple[float, float]:
    """The end of the slow-down `t_from` falls in (else `t_from`) and the start of the one
    `t_to` falls in (else `t_to`): the phase between two events, without their own rests."""
    a, b = _containing(t_from, spans), _containing(t_to, spans)
    return (spans[a, 1] if a is not None else t_from, spans[b, 0] if b is not None else t_to)


def between(spans: np.ndarray, t_from: float, t_to: float) -> np.ndarray:
    """The slow-downs wholly inside the phase between two events (`_bounds`)."""
    start, end = _bounds(spans, t_from, t_to)
    return spans[(spans[:, 0] > start) & (spans[:, 1] < end)]


def missing_release(spans: np.ndarray, t_grasp: float, t_next_grasp: float) -> float | None:
    """Release time for a grasp heard while holding since `t_grasp`: the departure of the
    first slow-down after the previous grasp's own and before the new grasp's; None if none."""
    inner = between(spans, t_grasp, t_next_grasp)
    if not len(inner):
        return None
    return float(max(inner[0, 3] - RELEASE_BEFORE_S, inner[0, 0]))


def missing_release_and_grasp(spans: np.ndarray, t_grasp: float, t_release: float
                              ) -> tuple[float, float] | None:
    """(release, grasp) for a release heard while holding since `t_grasp` whose move shows
    two or more slow-downs: the hand set the object down and picked one up again, both words
    unheard. The release leaves the first of them and the grasp arrives in the last (the
    rules of `missing_release` and `missing_grasp`); None for one slow-down or none, which a
    pause while carrying explains."""
    inner = between(spans, t_grasp, t_release)
    if len(inner) < 2:
        return None
    return (float(max(inner[0, 3] - RELEASE_BEFORE_S, inner[0, 0])),
            float(min(inner[-1, 2] + GRASP_AFTER_S, inner[-1, 1])))


def open_aperture(ap_reach_m: np.ndarray) -> float | None:
    """The hand's open aperture: the 90th percentile of its aperture over a reach."""
    return _percentile(ap_reach_m, 90)


def closed_aperture(ap_held_m: np.ndarray) -> float | None:
    """The hand's closed aperture: the 10th percentile of its aperture while it held."""
    return _percentile(ap_held_m, 10)


def _percentile(ap_m: np.ndarray, q: float) -> float | None:
    """The q-th percentile of the known apertures; None when fewer than three are known."""
    ap = ap_m[np.isfinite(ap_m)]
    return float(np.percentile(ap, q)) if ap.size >= 3 else None


def closes_near(ap_near_m: np.ndarray, closed_m: float | None, open_m: float | None) -> bool:
    """Whether the hand closed near a grasp heard while it reached: its aperture within
    `NEAR_S` of the word falls below the midpoint of its closed aperture in the last cycle
    (`closed_aperture`) and its open one in this reach (`open_aperture`). The synthetic hand
    is closed by the word; a real one may close a little after. Before the first hold, for
    a hand that does not visibly close, or an aperture not known, it cannot tell: True."""
    near = ap_near_m[np.isfinite(ap_near_m)]
    mid = None if closed_m is None or open_m is None else _closed_below(closed_m, open_m)
    return mid is None or not near.size or bool(np.min(near) < mid)


def let_go(ap_held_m: np.ndarray, ap_between_m: np.ndarray, open_m: float | None) -> bool:
    """Whether the hand let go between the place and the pick that `missing_release_and_grasp`
    found: its median aperture there at least halfway from closed (the 10th percentile while
    held) to open (`open_aperture` of the reach before). A hand that does not visibly close
    (closed above `HOLD_CONTRAST` × open, as for `holds`) or an aperture not known cannot
    tell: True, and the speed decides alone."""
    closed_m = closed_aperture(ap_held_m)
    between = ap_between_m[np.isfinite(ap_between_m)]
    if open_m is None or closed_m is None or between.size < 3:
        return True
    mid = _closed_below(closed_m, open_m)
    return mid is None or bool(np.median(between) >= mid)


def _closed_below(closed_m: float, open_m: float) -> float | None:
    """The aperture below which the hand counts as closed: the midpoint of its closed and
    open apertures; None when they differ by less than `HOLD_CONTRAST` (a hand that does not
    visibly close, or whose aperture is not known)."""
    if not open_m > 0.0 or closed_m > HOLD_CONTRAST * open_m:
        return None
    return 0.5 * (closed_m + open_m)


def unheard_cycle(spans: np.ndarray, t_from: float, t_to: float) -> int:
    """The slow-downs between a release (or the stream's start) and the next grasp (or the
    stream's end) when they are too many for one reach, else 0. A reach may rest once and
    pause once; `UNHEARD_CYCLE_SLOWDOWNS` or more hold a pick and a place besides: a cycle
    neither word of which was heard, which must not be learned as this reach."""
    n = len(between(spans, t_from, t_to))
    return n if n >= UNHEARD_CYCLE_SLOWDOWNS else 0


def holds(t_s: np.ndarray, aperture_m: np.ndarray) -> np.ndarray:
    """(k, 2) stretches where the hand is closed: its aperture below the midpoint of its closed
    (10th percentile) and open (90th) apertures over the window. None when the two differ by
    less than `HOLD_CONTRAST` (a hand that did not close, or whose aperture is not known)."""
    t_s, ap = np.asarray(t_s, float), np.asarray(aperture_m, float)
    ok = np.isfinite(ap)
    if ok.sum() < 3:
        return np.empty((0, 2))
    mid = _closed_below(*np.percentile(ap[ok], [10, 90]))
    if mid is None:
        return np.empty((0, 2))
    edges = np.diff(np.r_[0, (ok & (ap < mid)).astype(np.int8), 0])
    i, j = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return np.column_stack([t_s[i], t_s[j - 1]]).reshape(-1, 2)


def late_grasp(spans: np.ndarray, t_grasp: float, closed: np.ndarray) -> float | None:
    """Where a grasp heard late belongs: heard after the hand set off from the slow-down it is
    near, while a hold (`holds`) that began in that slow-down and more than `NEAR_S` before
    the word lasts (the hand closed on the object and left with it; the word was a repeat,
    or slow). Placed as `missing_grasp` places one; None otherwise."""
    k = _containing(t_grasp, spans)
    if k is None or t_grasp <= spans[k, 1]:
        return None
    h = closed[(closed[:, 0] < t_grasp - NEAR_S) & (closed[:, 0] <= spans[k, 1])
               & (closed[:, 1] >= t_grasp)]
    return float(min(spans[k, 2] + GRASP_AFTER_S, spans[k, 1])) if len(h) else None


def unheard_pick_and_place(spans: np.ndarray, t_from: float, t_to: float, closed: np.ndarray
                           ) -> tuple[float, float] | None:
    """(grasp, release) of the first cycle neither word of which was heard, between two
    events, from the first hold (`holds`) inside the phase that spans two of its slow-downs:
    the pick is the first that ends after the hand closed, the place the last that starts
    before it opened (placed as `missing_grasp` and `missing_release` place them). A shorter
    hold (the hand shaping itself while it reaches) spans none. None without such a hold."""
    start, end = _bounds(spans, t_from, t_to)
    inner = between(spans, t_from, t_to)
    for h0, h1 in closed[(closed[:, 0] > start) & (closed[:, 1] < end)]:
        after, before = inner[inner[:, 1] > h0], inner[inner[:, 0] < h1]
        if len(after) and len(before) and after[0, 0] < before[-1, 0]:
            return (float(min(after[0, 2] + GRASP_AFTER_S, after[0, 1])),
                    float(max(before[-1, 3] - RELEASE_BEFORE_S, before[-1, 0])))
    return None
