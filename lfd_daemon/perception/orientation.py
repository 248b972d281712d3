"""The hand's orientation from its 3-D landmarks in camera frame C (pure, vectorised).

The hand frame: x from the wrist towards the middle-finger MCP (distal), z the palm normal
out of the palm, y = z × x (towards the little finger on a right hand). It is fitted to the
palm alone, the wrist and the four finger MCPs (0, 5, 9, 13, 17): they sit on the
metacarpals, which hardly move against each other, so a curled finger, a bent thumb or a
fingertip with a bad depth reading leaves the frame where it is. The fit is Horn's (1987)
closed-form absolute orientation of a generic palm template (scaled; missing landmarks
weigh 0) onto the observed points; when one point lies far off it (a misread depth), the
best fit leaving one finger MCP out is used instead. It needs the wrist and two MCPs spanning a
plane, or there is no frame.

Handedness: a flat palm seen from the front and the mirrored palm seen from the back are
the same points, so the geometry cannot say which way the palm faces; MediaPipe's label
does. The left hand's template is the right one mirrored (y → −y), which turns the frame by
180° about x: so the label must not be read per frame, or a flickering label would flip the
frame. `HandednessLatch` keeps the first label of a track until the track is lost.
MediaPipe labels hands as if the image were mirrored (a selfie camera); our cameras are not,
so its "Left" (0) is a right hand.
"""

from __future__ import annotations

import numpy as np

from lfd_daemon.perception.landmarks import INDEX_MCP, MIDDLE_MCP, WRIST
from lfd_daemon.quaternion import to_matrix

PALM = np.array([WRIST, INDEX_MCP, MIDDLE_MCP, 13, 17])
# A generic right palm in the hand frame, in units of wrist → middle MCP: the MCPs fan out
# across the palm, the little finger's knuckle lowest. Proportions: the median of MediaPipe's
# landmarks on the four photos in ../shared/data/photos that the accuracy tests do not use
# (the webcam and thumbs-up ones). A person's own palm only turns the frame by a constant of
# a few degrees, which relative teleoperation ignores.
TEMPLATE_RIGHT = np.array([[0.0, 0.0, 0.0], [1.04, -0.27, 0.0], [1.0, 0.0, 0.0],
                           [0.89, 0.22, 0.0], [0.73, 0.42, 0.0]])
TEMPLATE_LEFT = TEMPLATE_RIGHT * np.array([1.0, -1.0, 1.0])
OUTLIER_RATIO = 3.0  # the full fit's worst residual over the best leave-one-out fit's ...
OUTLIER_FLOOR = 0.08  # ... and over this share of the span: one palm point is misread
MAX_RESIDUAL = 0.3  # a fit with a point this share of the span off is no frame
MIN_GAP = 0.05  # Horn's top two eigenvalues this close (relatively): the points lie on a line
# The leave-one-out fits: each finger MCP left out in turn (never the wrist: without it the
# knuckles lie on a shallow arc, nearly a line).
_VARIANTS = np.array([[1, 0, 1, 1, 1], [1, 1, 0, 1, 1], [1, 1, 1, 0, 1], [1, 1, 1, 1, 0]], bool)


def _horn_map() -> np.ndarray:
    """(9, 16): Horn's symmetric 4×4 matrix N.ravel() = S.ravel() @ this (N is linear in the
    cross-covariance S, S_ij = Σ a_i b_j)."""
    out = np.zeros((9, 16))
    # (row, col of N) ← ± S entries, as in Horn (1987), Eq. 4.
    terms = {
        (0, 0): ((0, 0, 1), (1, 1, 1), (2, 2, 1)), (0, 1): ((1, 2, 1), (2, 1, -1)),
        (0, 2): ((2, 0, 1), (0, 2, -1)), (0, 3): ((0, 1, 1), (1, 0, -1)),
        (1, 1): ((0, 0, 1), (1, 1, -1), (2, 2, -1)), (1, 2): ((0, 1, 1), (1, 0, 1)),
        (1, 3): ((2, 0, 1), (0, 2, 1)), (2, 2): ((0, 0, -1), (1, 1, 1), (2, 2, -1)),
        (2, 3): ((1, 2, 1), (2, 1, 1)), (3, 3): ((0, 0, -1), (1, 1, -1), (2, 2, 1)),
    }
    for (r, c), entries in terms.items():
        for i, j, sign in entries:
            out[3 * i + j, 4 * r + c] += sign
            if r != c:
                out[3 * i + j, 4 * c + r] += sign
    return out


_HORN_MAP = _horn_map()


def is_right_hand(label: int) -> bool:
    """MediaPipe's handedness label (0 "Left", 1 "Right", of a mirrored image) → right hand."""
    return label == 0


def _centred_templates() -> tuple[np.ndarray, np.ndarray]:
    """Both templates centred on every subset of their points, weighted by it: (2, 32, 5, 3)
    indexed by [right, subset bits], and their sums of squares (2, 32). A fit looks its
    template up instead of centring it again every frame."""
    subsets = (np.arange(32)[:, None] >> np.arange(5)) & 1  # (32, 5): bit i = point i
    n = np.maximum(subsets.sum(axis=1), 1)[:, None]
    out = np.stack([(T - (subsets @ T / n)[:, None]) * subsets[..., None]
                    for T in (TEMPLATE_LEFT, TEMPLATE_RIGHT)])
    return out, (out * out).sum(axis=(2, 3))


_TEMPLATES, _TEMPLATES_SQ = _centred_templates()
_BITS = 1 << np.arange(5)


def hand_frames(xyz: np.ndarray, right: np.ndarray | bool) -> np.ndarray:
    """Hand frames (N, 4) wxyz in C from landmarks `xyz` (N, 21, 3) m, NaN where missing;
    NaN rows where the palm points do not fix a frame. `right` (N,) or one bool for all.

    Per frame, the fit on all seen palm points is kept unless its worst point is off by more
    than `OUTLIER_FLOOR` of the span and by `OUTLIER_RATIO` times the worst of the best fit
    leaving one finger MCP out (a misread depth pulls the full fit aside: its residual shrinks,
    but stays many times the clean fit's); then that leave-one-out fit is used. The
    leave-one-out fits are solved only for the frames whose full fit is off by that floor or
    unusable: a clean palm costs one fit."""
    p = np.asarray(xyz, float)[:, PALM]  # (N, 5, 3)
    seen = np.isfinite(p).all(axis=2)
    p = np.where(seen[..., None], p, 0.0)
    right = np.asarray(right, int)
    q, ok, worst, scale = (a[:, 0] for a in _fit(right, p, seen[:, None, :]))
    out = np.where(ok[:, None], q, np.nan)
    need = np.flatnonzero(~ok | (worst > OUTLIER_FLOOR * scale))
    if need.size == 0:
        return out
    seen_n = seen[need]
    lq, lok, lworst, _ = _fit(right[need] if right.ndim else right, p[need],
                              seen_n[:, None, :] & _VARIANTS)
    # a leave-one-out fit counts only where it really left a seen point out
    loo_worst = np.where(lok & seen_n[:, 1:], lworst, np.inf)
    best = np.argmin(loo_worst, axis=1)
    best_worst = loo_worst[np.arange(need.size), best]
    use = np.isfinite(best_worst) & ((worst[need] > OUTLIER_RATIO * best_worst) | ~ok[need])
    out[need[use]] = lq[use, best[use]]
    return out


def _fit(right: np.ndarray, p: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, ...]:
    """Horn's fits of the template (right: 1, left: 0; (N,) or one) onto points p (N, 5, 3),
    one per 0/1 weighting w (N, V, 5): rotations (N, V, 4) with w ≥ 0, whether each is
    usable, its worst residual (m), its scale (m per span)."""
    subset = w @ _BITS
    right = right.reshape(-1, 1) if right.ndim else right
    a, aa = _TEMPLATES[right, subset], _TEMPLATES_SQ[right, subset]  # (N, V, 5, 3), (N, V)
    wf = w.astype(float)
    n = wf.sum(axis=2)
    b = (p[:, None] - (wf @ p / np.maximum(n, 1.0)[..., None])[:, :, None]) * wf[..., None]
    S = a.swapaxes(2, 3) @ b
    lam, vec = np.linalg.eigh((S.reshape(*n.shape, 9) @ _HORN_MAP).reshape(*n.shape, 4, 4))
    q = vec[..., -1]
    q = q * np.where(q[..., :1] < 0.0, -1.0, 1.0)
    scale = np.sqrt((b * b).sum(axis=(2, 3)) / np.maximum(aa, 1e-12))
    fit = scale[..., None, None] * (a @ to_matrix(q).swapaxes(2, 3))
    worst = np.sqrt(((b - fit) ** 2).sum(axis=3).max(axis=2))
    ok = ((n >= 3) & w[..., 0] & (lam[..., 3] - lam[..., 2] >= MIN_GAP * np.abs(lam[..., 3]))
          & (worst <= MAX_RESIDUAL * scale))
    return q, ok, worst, scale


class HandednessLatch:
    """The handedness of the current track: the first label after `reset`, kept until the
    next `reset` (when the track is lost); later disagreeing labels are only counted."""

    def __init__(self) -> None:
        self.right: bool | None = None
        self.disagreements = 0

    def reset(self) -> None:
        self.right = None

    def update(self, label: int) -> bool:
        """The track's handedness given this frame's label (-1 unknown: a right hand until a
        label is known)."""
        if label not in (0, 1):
            return True if self.right is None else self.right
        right = is_right_hand(label)
        if self.right is None:
            self.right = right
        elif right != self.right:
            self.disagreements += 1
        return self.right
