"""Pure signal helpers on 16 kHz int16 audio: where speech is, and noise at a given SNR."""

from __future__ import annotations

import numpy as np

FS_HZ = 16000  # every engine here takes 16 kHz mono
FRAME_S = 0.01  # energy frames for speech bounds


def frame_rms(pcm: np.ndarray, fs_hz: int = FS_HZ, frame_s: float = FRAME_S) -> np.ndarray:
    """RMS of consecutive non-overlapping frames (the tail shorter than a frame is dropped)."""
    n = int(round(frame_s * fs_hz))
    m = len(pcm) // n
    x = np.asarray(pcm[: m * n], dtype=np.float64).reshape(m, n)
    return np.sqrt(np.mean(x * x, axis=1))


def speech_bounds(pcm: np.ndarray, rel_db: float = -35.0, fs_hz: int = FS_HZ) -> tuple[int, int]:
    """(first, last + 1) sample of the frames whose energy is within `rel_db` of the peak.

    A relative threshold, so it finds the same onset at any loudness; silence gives (0, 0).
    """
    rms = frame_rms(pcm, fs_hz)
    if rms.size == 0 or rms.max() <= 0:
        return 0, 0
    on = np.flatnonzero(rms >= rms.max() * 10 ** (rel_db / 20))
    n = int(round(FRAME_S * fs_hz))
    return int(on[0] * n), int((on[-1] + 1) * n)


def active_power(pcm: np.ndarray, rel_db: float = -35.0, fs_hz: int = FS_HZ) -> float:
    """Mean power of the speech frames only, so pauses don't lower the SNR reference."""
    rms = frame_rms(pcm, fs_hz)
    if rms.size == 0 or rms.max() <= 0:
        return 0.0
    act = rms[rms >= rms.max() * 10 ** (rel_db / 20)]
    return float(np.mean(act * act))


def pink_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-variance 1/f noise (spectral shaping of white noise), like room and fan noise."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.arange(spec.size, dtype=np.float64)
    f[0] = 1.0
    x = np.fft.irfft(spec / np.sqrt(f), n)
    return x / x.std()


def noise_sigma(pcm: np.ndarray, snr_db: float) -> float:
    """Noise std that puts `pcm`'s active speech `snr_db` above it."""
    return float(np.sqrt(active_power(pcm) / 10 ** (snr_db / 10)))


def with_noise(pcm: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """`pcm` plus pink noise of std `sigma`, clipped to int16."""
    y = np.asarray(pcm, dtype=np.float64) + pink_noise(len(pcm), rng) * sigma
    return np.clip(np.round(y), -32768, 32767).astype(np.int16)


def add_noise(pcm: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """`pcm` plus pink noise at `snr_db` below its active-speech power."""
    return with_noise(pcm, noise_sigma(pcm, snr_db), rng)
