"""Per-frame cost of each perception stage at 640×480 (ms: median and range of the calls)."""

from __future__ import annotations

import glob

import cv2
import numpy as np

from lfd_daemon.bench.common import cycle, shared_data, timed_ms
from lfd_daemon.bench.figures import Figure
from lfd_daemon.config import load_config
from lfd_daemon.messages import Intrinsics

K = Intrinsics(554.25, 554.25, 320.5, 240.5, 640, 480)


def _frames() -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for f in sorted(glob.glob(str(shared_data() / "rgbd" / "hrt1_task_1" / "rgb" / "*.jpg")))[:30]:
        bgr = cv2.imread(f)
        d = cv2.imread(f.replace("/rgb/", "/depth/").replace(".jpg", ".png"), cv2.IMREAD_UNCHANGED)
        out.append((bgr, d.astype(np.float32) / 1000.0))
    return out


def run_benchmarks() -> list[Figure]:
    from lfd_daemon.filtering.kalman import HandKalman
    from lfd_daemon.perception.depth import landmark_depths
    from lfd_daemon.perception.hands import HandDetector
    from lfd_daemon.perception.landmarks import point_weights
    from lfd_daemon.perception.monocular import hand_template, monocular_landmarks
    from lfd_daemon.perception.observe import ObservationBuilder

    cfg = load_config()
    frames = _frames()
    if not frames:
        return []
    det = HandDetector(cfg.tracking)
    rgbs = [f[0][..., ::-1] for f in frames]
    hands = [det.detect(r) for r in rgbs]
    res = [timed_ms("mediapipe_ms", cycle(det.detect, rgbs), 30)]
    det.close()
    seen = [(h[0], d) for h, (_, d) in zip(hands, frames, strict=True) if h]
    h, depth = seen[0]
    res.append(timed_ms("depth_sample_ms", lambda: landmark_depths(depth, h.px), 500))
    res.append(timed_ms("monocular_ms",
                        lambda: monocular_landmarks(h.px, h.world, K, 0.085), 500))
    tm = hand_template(h.px, 0.085)
    res.append(timed_ms("monocular_template_ms",
                        lambda: monocular_landmarks(h.px, h.world, K, 0.085, tm), 500))
    ob = ObservationBuilder(cfg.tracking, cfg.kalman, point_weights("index_tip"))
    t = iter(np.arange(10**6) * 0.033)
    res.append(timed_ms("observation_ms", lambda: ob.build(0, next(t), [h], depth, K), 500))
    o = ob.build(0, 1e5, [h], depth, K)
    kf = HandKalman(cfg.kalman)
    t2 = iter(np.arange(10**6) * 0.033)
    res.append(timed_ms("kalman21_ms", lambda: kf.step(next(t2), o.xyz, o.meas_std), 2000))
    bgr = frames[0][0]
    q = [cv2.IMWRITE_JPEG_QUALITY, cfg.rerun.jpeg_quality]  # as the Rerun logger encodes
    res.append(timed_ms("jpeg_encode_ms", lambda: cv2.imencode(".jpg", bgr, q), 100))
    return res
