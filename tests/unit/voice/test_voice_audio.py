"""WAV sources: any rate, channel count and sample type → 16 kHz mono int16, streamed."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from scipy.io import wavfile
from scipy.signal import resample_poly

from lfd_daemon.errors import InputError
from lfd_daemon.voice import audio
from lfd_daemon.voice.audio import wav_chunks


def _tone(fs: int, dur_s: float) -> np.ndarray:
    t = np.arange(int(fs * dur_s)) / fs
    return 0.5 * np.sin(2 * np.pi * 440 * t) + 0.2 * np.sin(2 * np.pi * 3000 * t)


def _collect(path: Path, t0: float = 0.0, chunk_s: float = 0.1) -> tuple[np.ndarray, list]:
    chunks = list(wav_chunks(path, t0, chunk_s))
    return np.concatenate([c for c, _ in chunks]), [t for _, t in chunks]


@pytest.mark.parametrize("fs, channels, kind", [
    (16000, 1, "int16"), (44100, 2, "int16"), (48000, 1, "float32"), (8000, 1, "uint8"),
    (22050, 3, "int32"),
])
def test_conversion_matches_whole_file_resampling(tmp_path, monkeypatch, caplog, fs, channels,
                                                   kind) -> None:
    monkeypatch.setattr(audio, "_BLOCK_S", 0.37)  # many blocks, odd boundaries
    x = _tone(fs, 2.3)
    chans = np.stack([x * (1 - 0.2 * c) for c in range(channels)], axis=1)
    if kind == "float32":
        data = chans.astype(np.float32)
    elif kind == "uint8":
        data = np.round(chans * 127 + 128).astype(np.uint8)
    else:
        scale = 32767 if kind == "int16" else 2**31 - 1
        data = np.round(chans * scale).astype(kind)
    path = tmp_path / "a.wav"
    wavfile.write(path, fs, data if channels > 1 else data[:, 0])
    caplog.set_level(logging.INFO, logger="lfd_daemon.voice.audio")
    pcm, starts = _collect(path, t0=-0.25)
    mono = audio.to_float(data)
    g = np.gcd(16000, fs)
    ref = resample_poly(mono, 16000 // g, fs // g) if fs != 16000 else mono
    assert pcm.dtype == np.int16 and len(pcm) == len(ref)
    assert np.max(np.abs(pcm - np.round(ref))) <= 1  # the same as one call on the whole file
    assert starts[0] == -0.25 and np.allclose(np.diff(starts), 0.1)
    said = f"{fs} Hz, {channels} channel(s), {kind} → 16000 Hz mono"
    converted = any(said in r.getMessage() for r in caplog.records)
    assert converted == (fs != 16000 or channels != 1 or kind != "int16")


def test_level_is_kept_across_sample_types() -> None:
    assert audio.to_float(np.array([[16384]], np.int16))[0] == 16384
    assert audio.to_float(np.array([[0.5]], np.float32))[0] == 16384
    assert audio.to_float(np.array([[2**30]], np.int32))[0] == 16384
    assert audio.to_float(np.array([[192]], np.uint8))[0] == 16384


@pytest.mark.parametrize("content, msg", [(None, "not found"), (b"RIFFxxxxWAVEjunk", "WAV")])
def test_bad_files(tmp_path, content, msg) -> None:
    p = tmp_path / "x.wav"
    if content is not None:
        p.write_bytes(content)
    with pytest.raises(InputError, match=msg):
        list(wav_chunks(p, 0.0, 0.1))


def test_a_cut_off_file_is_read_with_one_warning(tmp_path, caplog, recwarn) -> None:
    """A recording cut off (killed mid-write) keeps its samples on the clock; it printed
    scipy's two-line WavFileWarning and went on silently."""
    p = tmp_path / "cut.wav"
    wavfile.write(p, 16000, (_tone(16000, 2.0) * 20000).astype(np.int16))
    p.write_bytes(p.read_bytes()[: 44 + 2 * 16000])  # 1 s of the 2 s its header states
    with caplog.at_level(logging.WARNING, logger="lfd_daemon.voice.audio"):
        pcm, t = _collect(p)
    assert len(pcm) == 16000 and t[0] == 0.0
    assert [r.getMessage() for r in caplog.records] == [
        f"{p} ends before its header says (cut off?): using the 1.00 s it holds"]
    assert not [w for w in recwarn if issubclass(w.category, wavfile.WavFileWarning)]
