"""The default viewer layout: camera with overlay, 3-D hand and robot, speed, voice log."""

from __future__ import annotations

import rerun.blueprint as rrb

from lfd_daemon.logging_rerun import paths


def default_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial2DView(name="camera", origin=paths.IMAGE),
            rrb.Spatial3DView(name="world", origin=paths.WORLD),
            rrb.Vertical(
                rrb.TimeSeriesView(name="hand speed", origin="/",
                                   contents=[f"{paths.HAND_SPEED}", f"{paths.SEGMENTS}/**"]),
                rrb.TextLogView(name="voice", origin="voice"),
            ),
            column_shares=[2, 2, 1],
        ),
        collapse_panels=True,
    )
