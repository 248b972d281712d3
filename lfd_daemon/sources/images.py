"""`images:DIR`: `rgb/*.jpg|png`, optional 16-bit `depth/*.png` (millimetres), paired by name."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from lfd_daemon.config import CameraConfig
from lfd_daemon.errors import InputError
from lfd_daemon.messages import Frame, Intrinsics
from lfd_daemon.sources.base import FrameSource, clip_depth, with_size
from lfd_daemon.sources.imagesize import image_size, size_problem

_IMAGE_SUFFIXES = {".jpg", ".jpeg", ".png"}


class ImageFolderSource(FrameSource):
    """An image sequence at a fixed rate (`--fps`, else the config), depth registered to colour."""

    kind = "images"

    def __init__(self, root: Path, cam: CameraConfig, intrinsics: Intrinsics | None,
                 fps: float | None, max_depth_m: float | None) -> None:
        rgb_dir = root / "rgb"
        if not rgb_dir.is_dir():
            raise InputError(f"images:{root}: no rgb/ folder (expected rgb/*.jpg|png, "
                             "optional depth/*.png)")
        self.rgb = sorted(p for p in rgb_dir.iterdir() if p.suffix.lower() in _IMAGE_SUFFIXES)
        if not self.rgb:
            raise InputError(f"images:{root}: rgb/ holds no .jpg or .png images")
        depth_dir = root / "depth"
        self.depth = {p.stem: p for p in depth_dir.glob("*.png")} if depth_dir.is_dir() else {}
        self.has_depth = bool(self.depth)
        self.fps = fps or cam.fps
        self.max_depth_m = max_depth_m
        self.n_frames = len(self.rgb)
        first = self._read_color(self.rgb[0])
        h, w = first.shape[:2]
        self.intrinsics = with_size(intrinsics, w, h, cam)

    @staticmethod
    def _read(path: Path, flags: int = cv2.IMREAD_COLOR) -> np.ndarray | None:
        """The decoded image, refused from its header first when it is too large."""
        try:
            with open(path, "rb") as f:
                size = image_size(f)
        except OSError as e:
            raise InputError(f"{path}: cannot read ({e.strerror})") from None
        problem = None if size is None else size_problem(*size)
        if problem:
            raise InputError(f"{path}: {problem}")
        return cv2.imread(str(path), flags)

    @classmethod
    def _read_color(cls, path: Path) -> np.ndarray:
        img = cls._read(path)
        if img is None:
            raise InputError(f"{path}: not a readable image")
        return img

    def _read_depth(self, stem: str, shape: tuple[int, int]) -> np.ndarray | None:
        path = self.depth.get(stem)
        if path is None:
            return None
        raw = self._read(path, cv2.IMREAD_ANYDEPTH)
        if raw is None or raw.dtype != np.uint16 or raw.shape != shape:
            raise InputError(f"{path}: not a 16-bit depth image of size {shape[1]}x{shape[0]}")
        return clip_depth(raw.astype(np.float32) * 0.001, self.max_depth_m)

    def frames(self) -> Iterator[Frame]:
        for i, path in enumerate(self.rgb):
            img = self._read_color(path)
            if img.shape[:2] != (self.intrinsics.height, self.intrinsics.width):
                raise InputError(f"{path}: size differs from the first image")
            depth = self._read_depth(path.stem, img.shape[:2]) if self.has_depth else None
            yield Frame(i, i / self.fps, img, "bgr", depth, self.intrinsics)
