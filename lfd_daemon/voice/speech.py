"""Synthetic speech with espeak-ng, for tests, benchmarks and synthetic recordings.

espeak-ng's own word timing is not exposed on its command line, so a keyword's onset inside a
sentence is made known by construction: each piece is synthesized separately, trimmed to its
speech (by energy), and spliced at a known sample offset.
"""

from __future__ import annotations

import io
import shutil
import subprocess
import wave
from dataclasses import dataclass

import numpy as np
from scipy.signal import resample_poly

from lfd_daemon.errors import InputError
from lfd_daemon.voice.dsp import FS_HZ, speech_bounds


def synthesize(text: str, voice: str = "en-us", speed: int = 175) -> np.ndarray:
    """`text` spoken by espeak-ng `voice` at `speed` words per minute: 16 kHz mono int16."""
    exe = shutil.which("espeak-ng")
    if exe is None:
        raise InputError("espeak-ng is not installed (apt install espeak-ng)")
    proc = subprocess.run(
        [exe, "-v", voice, "-s", str(int(speed)), "--stdout", text],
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
