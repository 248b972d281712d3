"""`record` (shell): a camera (and microphone) captured to a bundle directory or a `.db3`.

Live sources (webcam, RealSense) are stamped on `time.monotonic()`, as the microphone is;
the recording's clock starts at its first colour frame and the audio's first sample sits at
`audio_offset_s` on it (bundle `meta.json`, or `X.meta.json` beside a `.db3`). A recording
given as the source is converted: its frames, times and sidecars (audio, transcript) are
copied. Nothing is overwritten; a recording appears under its name only once complete.
"""

from __future__ import annotations

import os
import shutil
import threading
import time
import wave
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from lfd_daemon.config import Config
from lfd_daemon.contracts import RecordSummary
from lfd_daemon.errors import InputError
from lfd_daemon.files import atomic_write_json, staged_dir, staged_files
from lfd_daemon.sources.base import FrameSource
from lfd_daemon.sources.bundle import AUDIO, TRANSCRIPT, BundleWriter, sidecar_meta
from lfd_daemon.voice.audio import MicSource
from lfd_daemon.voice.dsp import FS_HZ

GENERATOR = "lfd-daemon record"


class WavRecorder:
    """Microphone chunks `(int16 pcm, t0)` into a 16 kHz mono WAV, in a thread; the first
    chunk's t0 is the audio's start on the monotonic clock."""

    def __init__(self, chunks: Iterator[tuple[np.ndarray, float]], path: Path) -> None:
        self.path, self.part = path, path.with_name(f".{path.name}.part")
        self.t0: float | None = None
        self.samples = 0
        self._chunks = chunks
        self._wav = wave.open(str(self.part), "wb")  # noqa: SIM115 - closed in finish()
        self._wav.setnchannels(1)
        self._wav.setsampwidth(2)
        self._wav.setframerate(FS_HZ)
        self._thread = threading.Thread(target=self._run, name="record-audio", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        for pcm, t0 in self._chunks:
            if self.t0 is None:
                self.t0 = t0
            self._wav.writeframes(np.ascontiguousarray(pcm, np.int16).tobytes())
            self.samples += len(pcm)

    def finish(self) -> None:
        """Call once the microphone is closed (its chunks end): the WAV under its name."""
        self._thread.join(timeout=5.0)
        self._wav.close()
        os.replace(self.part, self.path)


def record(cfg: Config, src: FrameSource, out: Path, *, mic: MicSource | None,
           duration_s: float | None, stop: threading.Event) -> RecordSummary:
    """Capture `src` into `out` (a directory, or `X.db3`) until it ends, `duration_s` of
    recording time or `stop`. `mic` is a started microphone (None: no audio). Everything is
    written into a staging place and renamed in at the end; a failure leaves nothing."""
    db3 = out.suffix.lower() == ".db3"
    suffixes = (".wav", ".transcript.csv", ".meta.json")
    for p in [out, *([out.with_suffix(x) for x in suffixes] if db3 else [])]:
        if p.exists():
            raise InputError(f"{p} exists: record never overwrites (choose a new --out)")
    try:
        with staged_files(out.parent) if db3 else staged_dir(out, ()) as stage:
            return _record(cfg, src, stage / out.name if db3 else stage, mic=mic,
                           duration_s=duration_s, stop=stop, shown_as=out)
    finally:
        if mic is not None:
            mic.close()


def _record(cfg: Config, src: FrameSource, work: Path, *, mic: MicSource | None,
            duration_s: float | None, stop: threading.Event, shown_as: Path) -> RecordSummary:
    db3 = work.suffix.lower() == ".db3"
    audio_path, transcript_path = ((work.with_suffix(".wav"), work.with_suffix(".transcript.csv"))
                                   if db3 else (work / AUDIO, work / TRANSCRIPT))
    audio = WavRecorder(iter(mic), audio_path) if mic is not None else None
    span: list[float] = []  # the first and the last frame time
    fps = float(getattr(src, "fps", 0.0) or cfg.camera.fps)

    def frames() -> Iterator[tuple[float, np.ndarray, np.ndarray | None]]:
        for f in src:
            if not span:
                span[:] = [f.t, f.t]
            t = f.t - span[0]
            if stop.is_set() or (duration_s is not None and t > duration_s):
                return
            span[1] = f.t
            yield t, f.bgr(), f.depth

    t_wall = time.monotonic()
    writer = None
    try:
        if db3:
            from lfd_daemon.sources.rs_writer import write_db3

            n = write_db3(work, frames(), src.intrinsics, fps)
        else:
            writer = BundleWriter(work, fps, src.intrinsics, generator=GENERATOR)
            for t, bgr, depth in frames():
                writer.write(t, bgr, depth)
            n = writer.n
    finally:
        if mic is not None:
            mic.close()
        if audio is not None:
            audio.finish()
    if n == 0:
        if writer is not None:
            writer.close()
        raise InputError("no frame was recorded (the source gave none)")
    offset = _audio_offset(src, audio, span)
    _copy_sidecars(src, audio_path, transcript_path, copy_audio=audio is None)
    if writer is not None:
        writer.close(audio_offset_s=offset)
    else:
        atomic_write_json(work.with_suffix(".meta.json"), sidecar_meta(offset, GENERATOR))
    return RecordSummary(path=str(shown_as), frames=n, fps=fps, has_depth=src.has_depth,
                         duration_s=span[1] - span[0], wall_s=time.monotonic() - t_wall,
                         audio_s=None if audio is None else audio.samples / FS_HZ,
                         audio_offset_s=offset,
                         dropped_audio_blocks=0 if mic is None else mic.dropped)


def _audio_offset(src: FrameSource, audio: WavRecorder | None, span: list[float]) -> float:
    """Where the audio's sample 0 is on the recording's clock (its first colour frame = 0)."""
    if audio is not None:
        return audio.t0 - span[0] if audio.t0 is not None and span else 0.0
    return src.audio_offset_s if src.audio_path is not None else 0.0


def _copy_sidecars(src: FrameSource, audio_dst: Path, transcript_dst: Path, *,
                   copy_audio: bool) -> None:
    """A converted recording keeps its own audio and transcript (same clock, same offset)."""
    for have, dst in ((src.audio_path if copy_audio else None, audio_dst),
                      (src.transcript_path, transcript_dst)):
        if have is not None:
            part = dst.with_name(f".{dst.name}.part")
            try:
                shutil.copyfile(have, part)
            except OSError as e:  # copyfile names the source whichever side failed
                raise OSError(e.errno, e.strerror, str(dst)) from None
            os.replace(part, dst)
