"""Per-frame cost of the two trackers on the same real frames (ms), Pose beside Hands."""

from __future__ import annotations

import cv2
import numpy as np

from lfd_daemon.bench.common import cycle, shared_data, timed_ms
from lfd_daemon.bench.figures import Figure
from lfd_daemon.bench.frame_stages import K
from lfd_daemon.config import TrackingConfig

CLIP = "slp_pose_test_video.mp4"  # a person waving: both trackers find something
N_FRAMES = 30


def _frames() -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(shared_data() / "videos" / CLIP))
    out = []
    while len(out) < N_FRAMES:
        ok, bgr = cap.read()
        if not ok:
            break
        out.append(np.ascontiguousarray(bgr[..., ::-1]))
    cap.release()
    return out


def run_benchmarks() -> list[Figure]:
    """Each tracker in its video (tracking) mode over the clip's first frames, in order."""
    from lfd_daemon.perception.body import body_depths
    from lfd_daemon.perception.pose import PoseDetector, open_detector

    rgbs = _frames()
    if not rgbs:
        return []
    h, w = rgbs[0].shape[:2]
    with open_detector(TrackingConfig(model="hands", point="index_tip")) as det:
        hands = timed_ms(f"hands_{w}x{h}_ms", cycle(det.detect, rgbs), 2 * len(rgbs))
    with open_detector(TrackingConfig(model="pose", point="palm")) as det:
        pose = timed_ms(f"pose_{w}x{h}_ms", cycle(det.detect, rgbs), 2 * len(rgbs))
    with PoseDetector(TrackingConfig(model="pose", point="palm")) as pd:
        body = next(b for b in map(pd.detect_body, rgbs) if b is not None)
    return [hands, pose.beside(hands),
            timed_ms("pose_body_depth_ms", lambda: body_depths(body, K, 0.38, 0.5), 500)]
