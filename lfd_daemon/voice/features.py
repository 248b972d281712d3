"""Log-mel and cepstral frames of 16 kHz speech, in one call or streaming (pure numpy).

25 ms Hann windows every 10 ms, 40 mel bands (60-7600 Hz), log of the band energy plus a
floor (a fixed one, about -75 dBFS, plus `level_floor`: `REL_FLOOR_DB` below the loudest
frame), cepstra 1-12 (c0, the loudness, is left out: a template must match at any level)
and their deltas over ±2 frames (`with_deltas`, `DeltaStream`).

The level-relative floor is what makes faint noise harmless: without it the deep valleys
of a word's spectrum (its closure, the low bands of /s/) are compared in log units however
far below the speech they lie, and 30 dB babble filled them (DECISIONS.md).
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
REL_FLOOR_DB = 30.0  # the level floor below the loudest frame (chosen on the tuning part)
DELTA_N = 2  # deltas over ±2 frames
PARAMS = {"kind": "log-mel", "frame": FRAME, "hop": HOP, "n_mels": N_MELS, "n_ceps": N_CEPS,
          "rate_hz": FS_HZ, "rel_floor_db": REL_FLOOR_DB, "delta_n": DELTA_N}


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


def level_floor(mel_energy: np.ndarray) -> float:
    """Per-band energy `REL_FLOOR_DB` below the mean band energy of the loudest frame."""
    m = np.asarray(mel_energy)
    return float(m.mean(axis=1).max()) * 10 ** (-REL_FLOOR_DB / 10) if len(m) else 0.0


def _delta_weights() -> np.ndarray:
    w = np.arange(-DELTA_N, DELTA_N + 1, dtype=np.float64)
    return w / np.sum(w * w)


def with_deltas(c: np.ndarray, lengths: np.ndarray | None = None) -> np.ndarray:
    """(frames, 2 × d): frames and their regression deltas, edges repeated; with `lengths`,
    `c` is several sequences one after the other (templates), each with its own edges."""
    c = np.asarray(c, np.float64)
    n = np.asarray([len(c)] if lengths is None else lengths)
    start = np.repeat(np.cumsum(n) - n, n)
    pos = np.arange(len(c)) - start
    last = np.repeat(n - 1, n)
    w = _delta_weights()
    d = sum(wk * c[start + np.clip(pos + k, 0, last)]
            for k, wk in zip(range(-DELTA_N, DELTA_N + 1), w, strict=True))
    return np.hstack([c, d])


def features(mel_energy: np.ndarray) -> np.ndarray:
    """A take's frames as the spotter compares them: its level floor, cepstra, deltas."""
    m = np.asarray(mel_energy)
    return with_deltas(cepstra(m + level_floor(m)))


class DeltaStream:
    """`with_deltas` over a stream: each frame leaves once the `DELTA_N` after it are in, so
    the output lags the input by `DELTA_N` frames (20 ms); the first frame is repeated
    before the stream, as `with_deltas` does."""

    def __init__(self) -> None:
        self._buf: np.ndarray | None = None  # DELTA_N frames out already, then those pending

    def feed(self, c: np.ndarray) -> np.ndarray:
        c = np.asarray(c, np.float64)
        if self._buf is None:
            if len(c) == 0:
                return np.zeros((0, 2 * c.shape[1]))
            self._buf = np.repeat(c[:1], DELTA_N, axis=0)
        x = np.concatenate([self._buf, c])
        n = len(x) - 2 * DELTA_N
        if n <= 0:
            self._buf = x
            return np.zeros((0, 2 * x.shape[1]))
        self._buf = x[n:]
        w = _delta_weights()
        d = sum(w[i] * x[i : i + n] for i in range(len(w)))
        return np.hstack([x[DELTA_N : DELTA_N + n], d])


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
