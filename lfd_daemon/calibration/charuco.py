"""ChArUco board → camera intrinsics, and the camera's pose in the robot base W (pure).

The board's frame is OpenCV's: origin at the outer corner of the chessboard's first square
(the top-left of the printed image), x along the columns, y along the rows, z into the board.
Lying face up on the table, its z points down; `board_in_base` builds that pose from where
its origin is in W and how it is turned about W's z.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MIN_CORNERS = 6  # fewer ChArUco corners in a view give no usable pose


@dataclass(frozen=True)
class BoardSpec:
    columns: int = 7
    rows: int = 5
    square_m: float = 0.04
    marker_m: float = 0.03
    dictionary: str = "DICT_5X5_100"

    def board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.columns, self.rows), self.square_m, self.marker_m,
                                      d)


@dataclass(frozen=True, eq=False)
class View:
    """The board's corners seen in one image: ids (N,), board points (N, 3) m, pixels (N, 2)."""

    ids: np.ndarray
    obj: np.ndarray
    img: np.ndarray


def detect(detector: cv2.aruco.CharucoDetector, board: cv2.aruco.CharucoBoard,
           gray: np.ndarray) -> View | None:
    corners, ids, _, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    obj, img = board.matchImagePoints(corners, ids)
    return View(ids.ravel(), obj.reshape(-1, 3).astype(np.float64),
                img.reshape(-1, 2).astype(np.float64))


def moved_px(a: View, b: View) -> float:
    """Mean pixel motion of the corners two views share (inf when they share none)."""
    _, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
    if not len(ia):
        return float("inf")
    return float(np.mean(np.linalg.norm(a.img[ia] - b.img[ib], axis=1)))


def calibrate_intrinsics(views: list[View], size: tuple[int, int]
                         ) -> tuple[np.ndarray, np.ndarray, float]:
    """K (3×3), distortion (5) and the RMS reprojection error (px) over all views."""
    rms, K, dist, _, _ = cv2.calibrateCamera(
        [v.obj.astype(np.float32) for v in views], [v.img.astype(np.float32) for v in views],
        size, None, None)
    return K, dist.ravel()[:5], float(rms)


def board_pose(view: View, K: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, float]:
    """T_camera_board (4×4) and its RMS reprojection error (px)."""
    ok, rvec, tvec = cv2.solvePnP(view.obj, view.img, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("solvePnP found no board pose")
    proj, _ = cv2.projectPoints(view.obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - view.img) ** 2, axis=1))))
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(rvec)[0]
    T[:3, 3] = tvec.ravel()
    return T, rms


def board_in_base(origin_m: np.ndarray, yaw_rad: float) -> np.ndarray:
    """T_base_board of a board face up on a table: its x along W's x turned by `yaw_rad`."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = origin_m
    return T


def camera_in_base(T_base_board: np.ndarray, T_camera_board: np.ndarray) -> np.ndarray:
    """T_base_camera from the board's pose in W and in the camera."""
    return T_base_board @ np.linalg.inv(T_camera_board)
