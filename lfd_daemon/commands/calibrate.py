"""`lfd-daemon calibrate`: camera intrinsics and `T_base_camera` from a ChArUco board.

Show the board to the camera from many angles (for the intrinsics), then lay it face up on
the table at a known place and hold still: the last view gives the camera's pose. Writes a
config fragment (TOML) to merge with --config: `[camera] intrinsics` (not for sources that
carry their own: RealSense, bundles) and, with --board-pose, `[calibration] T_base_camera`.
A live camera runs until Ctrl-C or --duration.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

MAX_VIEWS = 40  # intrinsics from at most this many distinct views
NEW_VIEW_PX = 20.0  # a view counts as new when its corners moved this much (mean)
OWN_INTRINSICS = ("bundle", "realsense", "realsense-recording")


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("calibrate", help="camera intrinsics and T_base_camera from a ChArUco "
                       "board", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--source", required=True, metavar="S",
                   help="webcam[:INDEX], realsense[:SERIAL], a recording or images:DIR")
    p.add_argument("--board", default="7x5", metavar="COLSxROWS", help="squares (default 7x5)")
    p.add_argument("--square", type=float, default=0.04, metavar="M",
                   help="square side in metres (default 0.04)")
    p.add_argument("--marker", type=float, default=0.03, metavar="M",
                   help="marker side in metres (default 0.03)")
    p.add_argument("--dictionary", default="DICT_5X5_100", help="ArUco dictionary")
    p.add_argument("--board-pose", metavar="X,Y,Z[,YAW]", help="where the board's origin "
                   "corner lies in the robot base frame (m), face up, turned YAW degrees "
                   "about z from the base's x axis; gives T_base_camera")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--config", metavar="F", help="TOML config merged over the defaults")
    p.add_argument("--out", required=True, type=Path, metavar="F.toml",
                   help="the config fragment to write")
    p.set_defaults(func=run)


def _board(args: argparse.Namespace):  # noqa: ANN202 - BoardSpec, imported late
    from lfd_daemon.calibration.charuco import BoardSpec
    from lfd_daemon.commands.process import positive
    from lfd_daemon.errors import InputError

    try:
        cols, rows = (int(v) for v in args.board.lower().split("x"))
    except ValueError:
        raise InputError(f"--board wants COLSxROWS, got {args.board!r}") from None
    if cols < 3 or rows < 3:
        raise InputError("--board: at least 3x3 squares")
    positive("--square", args.square)
    positive("--marker", args.marker)
    if args.marker >= args.square:
        raise InputError("--marker must be smaller than --square")
    import cv2

    if not args.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, args.dictionary):
        raise InputError(f"--dictionary {args.dictionary!r}: not an OpenCV ArUco dictionary")
    return BoardSpec(cols, rows, args.square, args.marker, args.dictionary)


def _board_pose(text: str | None) -> tuple[np.ndarray, float] | None:
    from lfd_daemon.errors import InputError

    if text is None:
        return None
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) not in (3, 4) or not all(math.isfinite(x) for x in v):
        raise InputError(f"--board-pose wants X,Y,Z or X,Y,Z,YAW (numbers), got {text!r}")
    return np.array(v[:3]), math.radians(v[3] if len(v) == 4 else 0.0)


def run(args: argparse.Namespace) -> int:
    import cv2

    from lfd_daemon.calibration.charuco import (
        board_in_base,
        board_pose,
        calibrate_intrinsics,
        camera_in_base,
        detect,
        moved_px,
    )
    from lfd_daemon.commands.process import positive
    from lfd_daemon.config import load_config
    from lfd_daemon.errors import InputError
    from lfd_daemon.files import atomic_write_text
    from lfd_daemon.signals import StopSignals
    from lfd_daemon.sources import open_source

    cfg = load_config(args.config)
    spec, pose = _board(args), _board_pose(args.board_pose)
    positive("--duration", args.duration)
    out = Path(args.out)
    if out.is_dir() or not out.parent.is_dir():  # before the board is shown, not after
        raise InputError(f"--out {out}: not a file in an existing directory")
    board = spec.board()
    detector = cv2.aruco.CharucoDetector(board)
    views, seen, last = [], 0, None
    with open_source(args.source, cfg.camera, max_depth_m=math.inf) as src, \
            StopSignals() as stop:
        own = src.kind in OWN_INTRINSICS
        if own and pose is None:
            raise InputError(f"{args.source} carries its own intrinsics: give --board-pose "
                             "for T_base_camera, or there is nothing to calibrate")
        t0 = None
        for f in src:
            t0 = f.t if t0 is None else t0
            if stop.is_set() or (args.duration is not None and f.t - t0 > args.duration):
                break
            gray = cv2.cvtColor(f.color, cv2.COLOR_BGR2GRAY if f.color_order == "bgr"
                                else cv2.COLOR_RGB2GRAY)
            v = detect(detector, board, gray)
            seen += 1
            if v is None:
                continue
            last = v
            if len(views) < MAX_VIEWS and (not views or moved_px(views[-1], v) > NEW_VIEW_PX):
                views.append(v)
        k = src.intrinsics
    if last is None:
        raise InputError(f"no {spec.columns}x{spec.rows} ChArUco board ({spec.dictionary}) "
                         f"found in {seen} frame(s) of {args.source}")
    lines = [f"# lfd-daemon calibrate: {args.source}, {spec.columns}x{spec.rows} board, "
             f"{spec.square_m:g} m squares"]
    if own:
        K = np.array([[k.fx, 0, k.cx], [0, k.fy, k.cy], [0, 0, 1.0]])
        dist = np.asarray(k.dist, dtype=float)
        print(f"intrinsics: the source's own (fx {k.fx:.1f}, fy {k.fy:.1f} px)")
    else:
        if len(views) < 4:
            raise InputError(f"only {len(views)} distinct view(s) of the board: show it from "
                             "more angles (at least 4)")
        K, dist, rms = calibrate_intrinsics(views, (k.width, k.height))
        print(f"intrinsics from {len(views)} views: fx {K[0, 0]:.1f}, fy {K[1, 1]:.1f}, "
              f"cx {K[0, 2]:.1f}, cy {K[1, 2]:.1f} px, RMS {rms:.2f} px")
        lines += ["[camera]", f"intrinsics = {_floats([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])}",
                  f"intrinsics_size = [{k.width}, {k.height}]",
                  f"distortion = {_floats(dist)}"]
    if pose is not None:
        T_cam_board, rms_pose = board_pose(last, K, dist)
        T = camera_in_base(board_in_base(*pose), T_cam_board)
        print(f"camera at {np.round(T[:3, 3], 4).tolist()} m in the base frame (board pose "
              f"RMS {rms_pose:.2f} px over {len(last.obj)} corners)")
        rows = ",\n".join(f"  {_floats(r)}" for r in T)
        lines += ["[calibration]", f"T_base_camera = [\n{rows},\n]"]
    atomic_write_text(out, "\n".join(lines) + "\n")  # an OSError: its file and errno, exit 1
    print(f"→ {args.out} (use it with --config, or merge it into your config)")
    return 0


def _floats(v) -> str:  # noqa: ANN001 - any sequence of numbers
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"
