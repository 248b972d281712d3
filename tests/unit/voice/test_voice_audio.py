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


def _wav_bytes(fs: int = 16000, data: np.ndarray | None = None) -> bytes:
    import io

    buf = io.BytesIO()
    wavfile.write(buf, fs, (_tone(fs, 0.3) * 20000).astype(np.int16) if data is None else data)
    return buf.getvalue()


def _patched(raw: bytes, at: int, fmt: str, value: int) -> bytes:
    import struct

    b = bytearray(raw)
    b[at : at + struct.calcsize(fmt)] = struct.pack(fmt, value)
    return bytes(b)


# offsets in the 44-byte header scipy writes: 4 RIFF size, 22 channels, 24 rate, 28 bytes/s,
# 32 block align, 34 bits per sample, 40 data size
@pytest.mark.parametrize("name, damage", [
    ("no channels", lambda w: _patched(w, 22, "<H", 0)),  # was ZeroDivisionError
    ("no block size", lambda w: _patched(w, 32, "<H", 0)),
    ("60-bit floats", lambda w: _patched(_patched(w, 20, "<H", 3), 34, "<H", 60)),
    ("no data chunk", lambda w: _patched(w[:36], 4, "<I", 28)),  # UnboundLocalError
    ("a chunk header cut", lambda w: _patched(w + b"LIST\x01", 4, "<I", len(w) - 3)),  # struct
])
def test_a_damaged_header_is_one_input_error(tmp_path, name, damage) -> None:  # noqa: ARG001
    """Each of these was a traceback (exit 1) from scipy's parser before; `voice spot`,
    `voice enroll --from` and `process --voice` read every WAV here."""
    p = tmp_path / "x.wav"
    p.write_bytes(damage(_wav_bytes()))
    with pytest.raises(InputError, match="not a readable WAV file"):
        list(wav_chunks(p, 0.0, 0.1))


@pytest.mark.parametrize("fs, channels, what", [
    (44101, 1, "sample rate 44101 Hz"),  # 16000/44101: a filter that took all memory
    (4000, 1, "sample rate 4000 Hz"), (1_000_000, 1, "sample rate 1000000 Hz"),
    (16000, 65, "65 channels"),
])
def test_rates_and_channels_out_of_range_are_refused(tmp_path, fs, channels, what) -> None:
    p = tmp_path / "x.wav"
    p.write_bytes(_wav_bytes(fs, np.zeros((800, channels), np.int16)))
    with pytest.raises(InputError, match=what):
        list(wav_chunks(p, 0.0, 0.1))


@pytest.mark.parametrize("fs", [8000, 11025, 22050, 37800, 44100, 88200, 96000, 192000])
def test_every_standard_rate_is_read(tmp_path, fs) -> None:
    p = tmp_path / "x.wav"
    p.write_bytes(_wav_bytes(fs))
    pcm, _ = _collect(p)
    assert abs(len(pcm) - 0.3 * 16000) <= 1


def test_samples_that_are_not_finite_are_read_as_silence_and_counted(tmp_path, monkeypatch,
                                                                     caplog) -> None:
    """A float WAV's NaN or inf was cast to int16 as -32768, a full-scale click, with numpy's
    RuntimeWarning and exit 0. Counted once each across the resampler's overlapping blocks."""
    monkeypatch.setattr(audio, "_BLOCK_S", 0.37)
    x = (_tone(48000, 2.0) * 0.5).astype(np.float32)
    x[1000:1100], x[30000:30007], x[-3:] = np.nan, np.inf, -np.inf
    p = tmp_path / "x.wav"
    wavfile.write(p, 48000, np.stack([x, x], axis=1))
    with caplog.at_level(logging.WARNING, logger="lfd_daemon.voice.audio"):
        pcm, _ = _collect(p)
    assert [r.getMessage() for r in caplog.records] == [
        f"{p}: 110 samples are not finite (NaN or inf): read as silence"]
    assert np.max(np.abs(pcm)) < 0.6 * 32768  # no full-scale sample


def test_mutated_headers_read_or_fail_with_one_input_error(tmp_path, figures) -> None:
    """Seeded byte mutations of real headers (int16 mono, float32 stereo, uint8): each file
    is read or refused with an InputError, nothing else. Before this, 19 % of 3000 such files
    raised something else, and one with an odd rate was killed for memory."""
    rng = np.random.default_rng(7)
    bases = [_wav_bytes(), _wav_bytes(22050, (_tone(22050, 0.3)[:, None] * [0.5, 0.4]
                                              ).astype(np.float32)),
             _wav_bytes(8000, np.round(_tone(8000, 0.3) * 100 + 128).astype(np.uint8))]
    p = tmp_path / "x.wav"
    outcome = {"read": 0, "refused": 0}
    for _ in range(600):
        b = bytearray(bases[rng.integers(len(bases))])
        for _ in range(rng.integers(1, 5)):
            b[rng.integers(0, 64)] = rng.integers(256)
        if rng.random() < 0.2:
            b = b[: rng.integers(len(b))]
        p.write_bytes(bytes(b))
        try:
            list(wav_chunks(p, 0.0, 0.1))
            outcome["read"] += 1
        except InputError:
            outcome["refused"] += 1
    figures.record("mutated WAV headers read", outcome["read"])
    figures.record("mutated WAV headers refused (InputError)", outcome["refused"])
    assert outcome["read"] > 50 and outcome["refused"] > 50  # both paths exercised
