"""`lfd-daemon calibrate` on rendered views of a ChArUco board (known camera and poses):
real ArUco detection, intrinsics and `T_base_camera` read back as a config."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lfd_daemon.calibration.charuco import BoardSpec, board_in_base
from lfd_daemon.cli import main
from lfd_daemon.config import load_config

W, H = 640, 480
K = np.array([[610.0, 0.0, 322.0], [0.0, 610.0, 236.0], [0.0, 0.0, 1.0]])
SPEC = BoardSpec()
PPS, BORDER = 60, 40  # board image: pixels per square, white border
ORIGIN, YAW = np.array([0.45, 0.12, 0.0]), np.radians(10.0)


def _camera_in_base() -> np.ndarray:
    """0.6 m up at x = 0.2, looking along x and 50° down (x right = −y of the base)."""
    c, s = np.cos(np.radians(50)), np.sin(np.radians(50))
    z, x = np.array([c, 0.0, -s]), np.array([0.0, -1.0, 0.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = (0.2, 0.0, 0.6)
    return T


def _render(board_img: np.ndarray, T_cam_board: np.ndarray, rng) -> np.ndarray:
    m = SPEC.square_m / PPS  # metres per board-image pixel
    A = np.array([[m, 0, (0.5 - BORDER) * m], [0, m, (0.5 - BORDER) * m], [0, 0, 1.0]])
    Hm = K @ T_cam_board[:3, [0, 1, 3]] @ A
    img = cv2.warpPerspective(board_img, Hm, (W, H), flags=cv2.INTER_LINEAR,
                              borderValue=int(rng.integers(90, 160)))
    img = np.clip(img + rng.normal(0, 2.0, img.shape), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)


def _random_pose(rng) -> np.ndarray:
    rx, ry, rz = rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.4, 0.4)
    R = cv2.Rodrigues(np.array([rx, ry, rz]))[0]
    centre = np.array([SPEC.columns, SPEC.rows, 0.0]) * SPEC.square_m / 2
    t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.04, 0.04), rng.uniform(0.45, 0.7)])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t - R @ centre
    return T


@pytest.fixture(scope="module")
def views(tmp_path_factory):
    rng = np.random.default_rng(7)
    size = (SPEC.columns * PPS, SPEC.rows * PPS)
    board_img = cv2.copyMakeBorder(SPEC.board().generateImage(size, marginSize=0), BORDER,
                                   BORDER, BORDER, BORDER, cv2.BORDER_CONSTANT, value=255)
    root = tmp_path_factory.mktemp("charuco")
    (root / "rgb").mkdir()
    T_base_cam = _camera_in_base()
    poses = [_random_pose(rng) for _ in range(12)]
    poses.append(np.linalg.inv(T_base_cam) @ board_in_base(ORIGIN, YAW))  # on the table, last
    for i, T in enumerate(poses):
        cv2.imwrite(str(root / "rgb" / f"{i:06d}.png"), _render(board_img, T, rng))
    return root, T_base_cam


def test_intrinsics_and_camera_pose_from_the_board(views, tmp_path, capsys, figures):
    root, T_true = views
    out = tmp_path / "cal.toml"
    pose = f"{ORIGIN[0]},{ORIGIN[1]},{ORIGIN[2]},{np.degrees(YAW)}"
    assert main(["calibrate", "--source", f"images:{root}", "--board-pose", pose,
                 "--out", str(out)]) == 0
    assert "intrinsics from 13 views" in capsys.readouterr().out
    cfg = load_config(out)  # the fragment is a valid config
    fx, fy, cx, cy = cfg.camera.intrinsics
    assert cfg.camera.intrinsics_size == (W, H)
    figures.record("calibrate fx error", abs(fx - K[0, 0]) / K[0, 0] * 100, "%", "<= 1")
    figures.record("calibrate principal point error", np.hypot(cx - K[0, 2], cy - K[1, 2]),
                   "px", "<= 3")
    assert abs(fx - K[0, 0]) <= 0.01 * K[0, 0] and abs(fy - K[1, 1]) <= 0.01 * K[1, 1]
    assert np.hypot(cx - K[0, 2], cy - K[1, 2]) <= 3.0
    T = np.asarray(cfg.calibration.T_base_camera)
    dt = np.linalg.norm(T[:3, 3] - T_true[:3, 3])
    dR = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3].T @ T_true[:3, :3]) - 1) / 2, -1, 1)))
    figures.record("calibrate camera position error", dt * 1e3, "mm", "<= 10")
    figures.record("calibrate camera rotation error", dR, "deg", "<= 0.5")
    assert dt <= 0.01 and dR <= 0.5


def test_calibrated_intrinsics_are_used_for_images_and_video(views, tmp_path):
    from lfd_daemon.sources import open_source

    cfg_path = tmp_path / "cam.toml"
    cfg_path.write_text("[camera]\nintrinsics = [600.0, 610.0, 319.5, 239.5]\n"
                        "intrinsics_size = [1280, 960]\n")
    with open_source(f"images:{views[0]}", load_config(cfg_path).camera) as src:
        k = src.intrinsics  # 640×480 frames: half the calibrated size
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx((300.0, 305.0, 159.5, 119.5))


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--board", "7by5"], "--board"),
    (["--marker", "0.05"], "--marker"),
    (["--board-pose", "1,2"], "--board-pose"),
    (["--dictionary", "DICT_NOPE"], "--dictionary"),
    (["--out", "/nonexistent/dir/c.toml"], "not a file in an existing directory"),
])
def test_bad_calibrate_arguments(views, tmp_path, capsys, argv, fragment):
    rc = main(["calibrate", "--source", f"images:{views[0]}", "--out", str(tmp_path / "c.toml"),
               *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment in err[0], err


def test_no_board_in_view_is_one_line(tmp_path, capsys):
    (tmp_path / "rgb").mkdir()
    for i in range(3):
        cv2.imwrite(str(tmp_path / "rgb" / f"{i:06d}.png"), np.full((H, W, 3), 120, np.uint8))
    rc = main(["calibrate", "--source", f"images:{tmp_path}", "--out", str(tmp_path / "c.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no 7x5 ChArUco board" in err[0], err
    assert not (tmp_path / "c.toml").exists()
