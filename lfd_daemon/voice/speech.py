"""Synthetic speech with espeak-ng, for tests, benchmarks and synthetic recordings.

espeak-ng's own word timing is not exposed on its command line, so a keyword's onset inside a
sentence is made known by construction: each piece is synthesized separately, trimmed to its
speech (by energy), and spliced at a known sample offset.
"""

from __future__ import annotations

import hashlib
import io
import os
import shutil
import subprocess
import wave
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
from scipy.signal import resample_poly

from lfd_daemon.errors import InputError
from lfd_daemon.voice.dsp import FS_HZ, speech_bounds


def synthesize(text: str, voice: str = "en-us", speed: int = 175, pitch: int = 50
               ) -> np.ndarray:
    """`text` spoken by espeak-ng `voice` at `speed` words per minute and `pitch` (0-99,
    espeak-ng's default 50): 16 kHz mono int16."""
    exe = _espeak()
    pitch_args = [] if pitch == 50 else ["-p", str(int(pitch))]
    proc = subprocess.run(
        [exe, "-v", voice, "-s", str(int(speed)), *pitch_args, "--stdout", text],
        capture_output=True,
        check=False,
    )
    if proc.returncode != 0 or not proc.stdout:
        raise InputError(f"espeak-ng failed for voice {voice!r}: {proc.stderr.decode().strip()}")
    with wave.open(io.BytesIO(_fix_stream_header(proc.stdout))) as w:
        fs = w.getframerate()
        x = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").astype(np.float64)
    g = np.gcd(FS_HZ, fs)
    y = resample_poly(x, FS_HZ // g, fs // g)
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def _espeak() -> str:
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise InputError("espeak-ng is not installed (apt install espeak-ng)")
    return exe


@cache
def _version() -> bytes:
    return subprocess.run([_espeak(), "--version"], capture_output=True, check=False).stdout


def cache_dir() -> Path:
    """Where synthesized speech is kept between runs ($XDG_CACHE_HOME/lfd-daemon/espeak-ng)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "lfd-daemon" / "espeak-ng"


def cached_synthesize(text: str, voice: str, speed: int, pitch: int = 50) -> np.ndarray:
    """`synthesize`, kept on disk keyed by the arguments and the espeak-ng version: speech
    grids are made once per machine, not per test run."""
    key = hashlib.sha256(repr((text, voice, int(speed), int(pitch), _version())).encode())
    path = cache_dir() / f"{key.hexdigest()[:32]}.npy"
    try:
        return np.load(path)
    except (OSError, ValueError):
        pass
    pcm = synthesize(text, voice, speed, pitch)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.save(f, pcm)
    os.replace(tmp, path)
    return pcm


def _fix_stream_header(data: bytes) -> bytes:
    """espeak-ng writing to a pipe leaves the RIFF sizes unset (0xFFFFFFFF); set them."""
    data = bytearray(data)
    pos = data.find(b"data")
    if pos >= 0:
        data[4:8] = (len(data) - 8).to_bytes(4, "little")
        data[pos + 4 : pos + 8] = (len(data) - pos - 8).to_bytes(4, "little")
    return bytes(data)


@dataclass(frozen=True)
class Spliced:
    """Audio made of pieces, with where each piece's speech starts and ends (seconds)."""

    pcm: np.ndarray  # int16, 16 kHz
    starts_s: tuple[float, ...]
    ends_s: tuple[float, ...]


def splice(pieces: list[np.ndarray], gaps_s: list[float], lead_s: float = 0.0) -> Spliced:
    """Trim each piece to its speech and join them with the given gaps (len(pieces) - 1)."""
    if len(gaps_s) != len(pieces) - 1:
        raise ValueError("need one gap between each pair of pieces")
    out = [np.zeros(int(round(lead_s * FS_HZ)), np.int16)]
    n = len(out[0])
    starts, ends = [], []
    for i, p in enumerate(pieces):
        a, b = speech_bounds(p)
        seg = p[a:b]
        starts.append(n / FS_HZ)
        n += len(seg)
        ends.append(n / FS_HZ)
        out.append(seg)
        if i < len(gaps_s):
            gap = np.zeros(int(round(gaps_s[i] * FS_HZ)), np.int16)
            out.append(gap)
            n += len(gap)
    return Spliced(np.concatenate(out), tuple(starts), tuple(ends))
