"""The tracked point is configurable: index tip, thumb-index pinch midpoint, palm centre, wrist."""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.config import config_from_dict
from lfd_daemon.perception.landmarks import INDEX_TIP, THUMB_TIP, WRIST
from lfd_daemon.session.track import HandTrack


@pytest.mark.parametrize("point", ["index_tip", "pinch", "palm", "wrist"])
def test_each_tracked_point_is_a_weighted_landmark_mean(point):
    rng = np.random.default_rng(1)
    lm = rng.normal(size=(21, 3))
    track = HandTrack(config_from_dict({"tracking": {"point": point}}))
    p = track.point(lm)
    expected = {"index_tip": lm[INDEX_TIP], "wrist": lm[WRIST],
                "pinch": 0.5 * (lm[INDEX_TIP] + lm[THUMB_TIP]),
                "palm": lm[[0, 5, 9, 13, 17]].mean(axis=0)}[point]
    np.testing.assert_allclose(p, expected, atol=1e-12)
