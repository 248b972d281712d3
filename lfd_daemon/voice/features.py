"""Log-mel and cepstral frames of 16 kHz speech, in one call or streaming (pure numpy).

25 ms Hann windows every 10 ms, 40 mel bands (60-7600 Hz), log of the band energy plus a
floor (a fixed one, about -75 dBFS, or a noise estimate: `noisy`), cepstra 1-12 (c0, the
loudness, is left out: a template must match at any level).
"""

from __future__ import annotations

from functools import cache

import numpy as np

from lfd_daemon.voice.dsp import FS_HZ

FRAME = 400  # samples, 25 ms
HOP = 160  # 10 ms
NFFT = 512
N_MELS = 40
N_CEPS = 12
FLOOR = 1e-1  # mel energy floor in int16 units²
PARAMS = {"kind": "log-mel", "frame": FRAME, "hop": HOP, "n_mels": N_MELS, "n_ceps": N_CEPS,
          "rate_hz": FS_HZ}


@cache
def _mel_dct() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window, mel filterbank (bins × bands) and DCT-II rows 1..N_CEPS."""
    def mel(f: np.ndarray) -> np.ndarray:
        return 2595.0 * np.log10(1.0 + f / 700.0)

    edges_mel = np.linspace(mel(np.array(60.0)), mel(np.array(7600.0)), N_MELS + 2)
    edges = 700.0 * (10 ** (edges_mel / 2595.0) - 1.0)
    f = np.fft.rfftfreq(NFFT, 1.0 / FS_HZ)
    lo, mid, hi = edges[:-2, None], edges[1:-1, None], edges[2:, None]
    fb = np.maximum(0.0, np.minimum((f - lo) / (mid - lo), (hi - f) / (hi - mid)))
    k = np.arange(N_MELS)
    dct = np.cos(np.pi / N_MELS * (k[None, :] + 0.5) * np.arange(1, N_CEPS + 1)[:, None])
    return np.hanning(FRAME), fb.T.copy(), dct.T.copy()


def mel(pcm: np.ndarray) -> np.ndarray:
    """(frames, N_MELS) band energies of int16 (or float in int16 units) audio."""
    x = np.asarray(pcm, np.float64)
    n = 1 + (len(x) - FRAME) // HOP if len(x) >= FRAME else 0
    if n == 0:
        return np.zeros((0, N_MELS))
    win, fb, _ = _mel_dct()
    idx = np.arange(FRAME)[None, :] + HOP * np.arange(n)[:, None]
    spec = np.abs(np.fft.rfft(x[idx] * win, NFFT)) ** 2 / FRAME
    return spec @ fb


def cepstra(mel_energy: np.ndarray) -> np.ndarray:
    """(frames, N_CEPS) cepstra 1..12 of band energies (floor added)."""
    return np.log(np.asarray(mel_energy) + FLOOR) @ _mel_dct()[2]


def noisy(mel_energy: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Band energies as they would be heard over additive noise of band energy `noise`."""
    return np.asarray(mel_energy) + noise[None, :]


class MelStream:
    """`mel` over a stream fed in chunks of any size: the same frames as one call."""

    def __init__(self) -> None:
        self._tail = np.zeros(0)
        self.frames = 0  # frames emitted so far; frame i starts at sample i * HOP

    def feed(self, pcm: np.ndarray) -> np.ndarray:
        x = np.concatenate([self._tail, np.asarray(pcm, np.float64)])
        out = mel(x)
        self._tail = x[len(out) * HOP :]
        self.frames += len(out)
        return out
