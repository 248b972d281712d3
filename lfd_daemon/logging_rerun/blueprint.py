"""One viewer layout per kind of run, sent with the file (`open_recording(kind=...)`), so each
opens on what that run has and no panel is empty:

- `process`, `learn`: camera with skeleton overlay, 3-D hand and camera in the world, the
  skills (demonstrations with their rollouts), hand speed with segment markers, status and
  voice log;
- `teleop`, `both`: the same with the robot in the 3-D view and its tracking error (`teleop`
  learns nothing: no skills view);
- `execute`, `sim`: the robot and object large, joint torques, tracking error, gripper width
  (apart: millimetres beside centimetres), status (the phase) — no camera, no voice.

0.23.1 has no eye control for 3-D views: the viewer frames a view on the bounding box of what
it shows, so the 3-D views leave out the image-space entities (the depth cloud reaches to the
back wall, the image sits on its plane; both are in the camera panel anyway): what remains is
the robot and table, the camera with its frustum and the hand's path.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from lfd_daemon.logging_rerun import paths

KINDS = ("process", "learn", "teleop", "both", "execute", "sim")
# the image-space entities (colour, depth cloud, 2-D landmarks) stay in the camera panel; the
# pinhole itself is kept for the camera's frustum
EXECUTE_SPLIT = (3, 2)  # execute, sim: the 3-D view over the status | the plots
EXECUTE_LEFT_ROWS = (2.6, 1.4)  # the 3-D view, the status
EXECUTE_ROWS = (1.2, 1.3, 0.9)  # torques, tracking error, gripper width
_NO_IMAGE = (f"- {paths.IMAGE}/**", f"+ {paths.IMAGE}")


def _status() -> rrb.TextDocumentView:
    return rrb.TextDocumentView(name="status", origin=paths.STATUS)


def _world(name: str, *, robot: bool) -> rrb.Spatial3DView:
    contents = [f"+ {paths.WORLD}/**", *_NO_IMAGE]
    if not robot:
        contents += [f"- {paths.ROBOT}/**", f"- {paths.SCENE}/**"]
    return rrb.Spatial3DView(name=name, origin=paths.WORLD, contents=contents,
                             line_grid=rrb.archetypes.LineGrid3D(visible=True, spacing=0.1))


def _hand_panels(robot: bool, skills: bool) -> list[rrb.Container | rrb.View]:
    speed = rrb.TimeSeriesView(name="hand speed (m/s) and segments", origin="/",
                               contents=[paths.HAND_SPEED, paths.HAND_LOST,
                                         f"{paths.SEGMENTS}/**"])
    right: list[rrb.View] = [_status(), rrb.TextLogView(name="voice", origin="voice")]
    if robot:
        right.insert(1, rrb.TimeSeriesView(name="tracking error (mm)", origin="/",
                                           contents=[paths.TRACKING_ERROR]))
    world: rrb.Container | rrb.View = _world(
        "world: hand, camera, robot" if robot else "world: hand and camera", robot=robot)
    if skills:
        world = rrb.Vertical(
            world,
            rrb.Spatial3DView(name="skills: demonstrations and rollouts (W)",
                              origin=paths.WORLD, contents=[f"+ {paths.WORLD}/{paths.SKILLS}/**"]),
            row_shares=[3, 2])
    return [
        rrb.Vertical(rrb.Spatial2DView(name="camera", origin=paths.IMAGE), speed,
                     row_shares=[3, 2]),
        world,
        # the status holds the robot, the rates and a row per skill: most of the column
        rrb.Vertical(*right, row_shares=[5, 2, 2] if robot else [2, 1]),
    ]


def blueprint_for(kind: str) -> rrb.Blueprint:
    """The layout of a run of `kind` (one of `KINDS`)."""
    if kind in ("process", "learn", "teleop", "both"):
        root = rrb.Horizontal(*_hand_panels(kind in ("teleop", "both"), kind != "teleop"),
                              column_shares=[2, 3, 1.3])
    elif kind in ("execute", "sim"):
        # a plot of one series needs no legend (its title says it), and one over the curve
        # hid its right end; the torques' seven fit on the left
        plots = rrb.Vertical(
            rrb.TimeSeriesView(name="joint torques (Nm)", origin=f"{paths.ROBOT}/tau",
                               plot_legend=rrb.PlotLegend(rrb.Corner2D.LeftTop)),
            rrb.TimeSeriesView(name="tracking error (mm)", origin="/",
                               contents=[paths.TRACKING_ERROR],
                               plot_legend=rrb.PlotLegend(visible=False)),
            rrb.TimeSeriesView(name="gripper width (mm)", origin="/", contents=[paths.GRIPPER],
                               plot_legend=rrb.PlotLegend(visible=False)),
            row_shares=list(EXECUTE_ROWS))
        left = rrb.Vertical(_world("robot", robot=True), _status(),
                            row_shares=list(EXECUTE_LEFT_ROWS))
        root = rrb.Horizontal(left, plots, column_shares=list(EXECUTE_SPLIT))
    else:
        raise ValueError(f"unknown kind of run {kind!r}; expected one of {', '.join(KINDS)}")
    return rrb.Blueprint(root, collapse_panels=True)
