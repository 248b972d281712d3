"""Frame sources: one interface over webcams, RealSense cameras and recordings, video files,
recording bundles and image folders (DESIGN.md, Command line: source specs)."""

from __future__ import annotations

import logging
from pathlib import Path

from lfd_daemon.config import CameraConfig
from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.sources.base import FrameSource

log = logging.getLogger(__name__)
SPECS = ("webcam[:INDEX]", "realsense[:SERIAL]", "images:DIR",
         "a .bag/.db3 recording", "a .mp4/.avi/.mkv/.webm video", "a bundle directory")


def open_source(spec: str, cam: CameraConfig, *, intrinsics: Intrinsics | None = None,
                fps: float | None = None, max_depth_m: float | None = None,
                realtime: bool = False) -> FrameSource:
    """Open the source a spec names; every problem is an `InputError`/`DeviceError` line.

    `max_depth_m` defaults to the config's clip distance; `realtime` paces recordings.
    """
    clip = cam.max_depth_m if max_depth_m is None else max_depth_m
    src = _open(spec, cam, intrinsics, fps, clip)
    if src.kind in ("bundle", "realsense-recording", "realsense"):
        for name, value in (("--intrinsics", intrinsics), ("--fps", fps)):
            if value is not None:
                log.warning("%s does not apply to %s: it carries its own", name, spec)
    # Paced by the frames' own timestamps: librealsense's real-time playback follows the
    # recorder's write times instead, which for a written (synthetic) recording are not real.
    src.paced = realtime and src.kind in ("video", "images", "bundle", "realsense-recording")
    return src


def _open(spec: str, cam: CameraConfig, intrinsics: Intrinsics | None, fps: float | None,
          clip: float) -> FrameSource:
    scheme, _, rest = spec.partition(":")
    if scheme == "webcam":
        from lfd_daemon.sources.video import WebcamSource

        if rest and not rest.isdigit():
            raise InputError(f"webcam index must be a number, got {rest!r}")
        return WebcamSource(int(rest or 0), cam, intrinsics)
    if scheme == "realsense":
        from lfd_daemon.sources.realsense import RealSenseLive

        return RealSenseLive(rest or None, cam, clip)
    if scheme == "images":
        from lfd_daemon.sources.images import ImageFolderSource

        root = Path(rest)
        if not root.is_dir():
            raise InputError(f"images:{rest}: no such directory")
        return ImageFolderSource(root, cam, intrinsics, fps, clip)
    path = Path(spec)
    if not path.exists():
        if ":" in spec and not Path(scheme).exists() and "/" not in scheme:
            raise InputError(f"unknown source {spec!r}; expected " + ", ".join(SPECS))
        raise InputError(f"{spec}: no such file or directory")
    if path.is_dir():
        from lfd_daemon.sources.bundle import BundleSource

        return BundleSource(path, clip)
    suffix = path.suffix.lower()
    from lfd_daemon.sources.realsense import RECORDING_SUFFIXES
    from lfd_daemon.sources.video import VIDEO_SUFFIXES

    if suffix in RECORDING_SUFFIXES:
        from lfd_daemon.sources.realsense import RealSenseRecording

        src = RealSenseRecording(path, clip)
        _sidecars(src, path)
        return src
    if suffix in VIDEO_SUFFIXES:
        from lfd_daemon.sources.video import VideoFileSource

        return VideoFileSource(path, cam, intrinsics, fps)
    raise InputError(f"{spec}: unsupported file type {suffix or '(none)'}; expected "
                     + ", ".join(SPECS))


def _sidecars(src: FrameSource, path: Path) -> None:
    """A `.db3` made by `synth` carries its audio, transcript and truth beside it as `X.*`,
    and in `X.meta.json` what a bundle's meta.json would say of the audio (docs/bundle.md)."""
    for attr, candidate in (("audio_path", path.with_suffix(".wav")),
                            ("transcript_path", path.with_suffix(".transcript.csv")),
                            ("truth_path", path.with_suffix(".truth.json"))):
        if candidate.is_file():
            setattr(src, attr, candidate)
    meta = path.with_suffix(".meta.json")
    if meta.is_file():
        from lfd_daemon.sources.bundle import read_sidecar_meta

        src.audio_offset_s = read_sidecar_meta(meta)["audio_offset_s"]


__all__ = ["FrameSource", "open_source", "SPECS"]
