"""MediaPipe Pose's body → one hand's palm landmarks and their colour-only depth (pure).

Pose has no hand skeleton, only three points per hand: the wrist and what MediaPipe names
the index and pinky knuckles (landmarks 15-20), taken here as the wrist and the index and
little-finger MCPs (0, 5, 17). The middle and ring MCPs (9, 13) follow from them by the
generic palm of `orientation.TEMPLATE_RIGHT` (an affine map fixed by the three points; it
is the same for either hand's template), so the tracked "palm" is the usual mean of the
wrist and the four MCPs; the fingers and the thumb stay NaN (Pose does not see them).

Sides: MediaPipe Pose names landmarks by the person's own side in the image as the camera
sees it (not mirrored): on both real clips of tests/integration/test_pose_real.py its right
wrist is the hand that Hands labels "Left" (Hands assumes a mirrored image) in every frame
where both see it. A selfie preview flipped left-right is `[tracking] mirrored = true`.

Colour-only depth: Pose's world landmarks are metric and camera-aligned but centred on the
hips and of a generic body size; rescaled so the shoulders are `shoulder_width_m` apart, the
translation that best projects the visible ones onto their pixels is linear (as for the
hand in `monocular.py`), and each palm landmark is deprojected at its own fitted depth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.depth import deproject
from lfd_daemon.perception.landmarks import INDEX_MCP, MIDDLE_MCP, WRIST
from lfd_daemon.perception.monocular import fit_translation
from lfd_daemon.perception.orientation import TEMPLATE_RIGHT

N_BODY = 33
L_SHOULDER, R_SHOULDER = 11, 12
# (wrist, pinky, index) of the person's left and right hand in Pose's 33 landmarks
HAND_POINTS = {"left": (15, 17, 19), "right": (16, 18, 20)}
RING_MCP, PINKY_MCP = 13, 17
PALM_SEEN = np.array([WRIST, INDEX_MCP, PINKY_MCP])
PALM_DERIVED = np.array([MIDDLE_MCP, RING_MCP])
# Middle and ring MCP as combinations a (index − wrist) + b (pinky − wrist) on the generic palm.
_COEF = np.linalg.solve(TEMPLATE_RIGHT[[1, 4], :2].T, TEMPLATE_RIGHT[[2, 3], :2].T).T  # (2, 2)
# MediaPipe's POSE_CONNECTIONS, for the body skeleton in Rerun.
CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 7), (0, 4), (4, 5), (5, 6), (6, 8), (9, 10), (11, 12),
    (11, 13), (13, 15), (15, 17), (15, 19), (15, 21), (17, 19), (12, 14), (14, 16), (16, 18),
    (16, 20), (16, 22), (18, 20), (11, 23), (12, 24), (23, 24), (23, 25), (24, 26), (25, 27),
    (26, 28), (27, 29), (28, 30), (29, 31), (30, 32), (27, 31), (28, 32),
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class Body:
    """One person as MediaPipe Pose reports them: pixels, world landmarks (m), visibility."""

    px: np.ndarray  # (33, 2)
    world: np.ndarray  # (33, 3), hip-centred, MediaPipe's generic body size
    visibility: np.ndarray  # (33,)


def pose_side(hand: str, mirrored: bool) -> str:
    """Pose's side name of the person's `hand`: swapped in a mirrored image."""
    return {"right": "left", "left": "right"}[hand] if mirrored else hand


def palm_landmarks(points: np.ndarray) -> np.ndarray:
    """(21, D) hand landmarks from (wrist, pinky, index) rows (3, D): wrist and the four MCPs
    set, every other landmark NaN."""
    w, p, i = points
    out = np.full((21, points.shape[1]), np.nan)
    out[WRIST], out[INDEX_MCP], out[PINKY_MCP] = w, i, p
    out[PALM_DERIVED] = w + _COEF[:, :1] * (i - w) + _COEF[:, 1:] * (p - w)
    return out


def hand_seen(body: Body, side: str, min_visibility: float) -> bool:
    """Whether the hand's wrist, pinky and index are all at least `min_visibility` visible."""
    return bool(np.all(body.visibility[list(HAND_POINTS[side])] >= min_visibility))


def body_scale(body: Body, shoulder_width_m: float) -> float:
    """Factor from Pose's world landmarks to metres of this person."""
    span = float(np.linalg.norm(body.world[L_SHOULDER] - body.world[R_SHOULDER]))
    return shoulder_width_m / span if span > 1e-6 else float("nan")


def body_depths(body: Body, k: Intrinsics, shoulder_width_m: float,
                min_visibility: float) -> np.ndarray:
    """(33,) depth (m) of every body landmark: the rescaled world body translated so its
    visible landmarks project best onto their pixels (all of them when fewer than 4 are)."""
    W = body.world * body_scale(body, shoulder_width_m)
    a = (body.px[:, 0] - k.cx) / k.fx
    b = (body.px[:, 1] - k.cy) / k.fy
    use = body.visibility >= min_visibility
    if use.sum() < 4:
        use[:] = True
    T = fit_translation(a[use], b[use], W[use])
    return W[:, 2] + T[2]


def monocular_palm(body: Body, side: str, px: np.ndarray, k: Intrinsics,
                   shoulder_width_m: float, min_visibility: float) -> np.ndarray:
    """(21, 3) palm landmarks in C: the pixels `px` (21, 2) at the body's fitted depths."""
    z_body = body_depths(body, k, shoulder_width_m, min_visibility)
    z = palm_landmarks(z_body[list(HAND_POINTS[side])][:, None])[:, 0]
    return deproject(px, z, k)
