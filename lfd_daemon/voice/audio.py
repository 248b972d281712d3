"""Audio sources: 16 kHz mono int16 chunks with their run-clock t0, from a WAV file or a mic.

A WAV file of any rate, channel count and sample format is converted while it streams
(memory-mapped, block by block: nothing loads a whole recording). The microphone runs in
PortAudio's callback thread; `MicSource.callback` stamps each block (DESIGN.md, Frames and
time) and queues it, so the spotter consumes exactly what a file would give it.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import struct
import threading
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.io import wavfile

from lfd_daemon.errors import DeviceError, InputError
from lfd_daemon.voice.clock import MicClock
from lfd_daemon.voice.dsp import FS_HZ

log = logging.getLogger(__name__)

Chunk = tuple[np.ndarray, float]  # (int16 samples at 16 kHz, run time of the first one)
_BLOCK_S = 10.0  # conversion block of a WAV file


@dataclass(frozen=True)
class WavInfo:
    path: Path
    rate_hz: int
    channels: int
    dtype: str
    n_frames: int


# a WAV outside these cannot be speech on its clock: telephone speech to the fastest audio
# interfaces; 16 kHz/rate in lowest terms bounds the resampler's filter (every standard rate
# has both terms at most 441: 44.1 kHz is 160/441); 44101 Hz (16000/44101) asked for a
# filter of 1.4 million taps and 16000 times the samples, which took all memory
MIN_RATE_HZ, MAX_RATE_HZ = 8_000, 768_000
MAX_RATIO_TERM = 1_000
MAX_CHANNELS = 64
# what scipy's parser raises on a damaged header besides ValueError (a zero channel count or
# sample size, a truncated chunk, a data chunk before its format, a sample size numpy lacks)
_MALFORMED = (ZeroDivisionError, struct.error, TypeError, UnboundLocalError, EOFError,
              IndexError, OverflowError)


def _read(path: Path, mmap: bool) -> tuple[int, np.ndarray]:
    try:
        return wavfile.read(path, mmap=mmap)
    except FileNotFoundError:
        raise InputError(f"audio file not found: {path}") from None
    except OSError as e:
        raise InputError(f"cannot read {path}: {e}") from None
    except ValueError as e:
        # 24-bit PCM, and a file cut off, cannot be memory-mapped: read it whole
        if mmap and "mmap" in str(e):
            return _read(path, mmap=False)
        raise InputError(f"{path} is not a readable WAV file: {e}") from None
    except MemoryError:
        raise InputError(f"{path} is not a readable WAV file: its header asks for more "
                         f"memory than there is") from None
    except _MALFORMED as e:
        raise InputError(f"{path} is not a readable WAV file: its header is damaged "
                         f"({type(e).__name__}: {e})") from None


def _open_wav(path: Path) -> tuple[WavInfo, np.ndarray]:
    # scipy warns of unknown chunks (LIST, ...: skipped, fine) and of a file that ends before
    # its header says (a recording cut off: its samples are still on the right clock)
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always", wavfile.WavFileWarning)
        rate, data = _read(path, mmap=True)
    if any("EOF prematurely" in str(w.message) for w in said) and rate > 0 and data.size:
        log.warning("%s ends before its header says (cut off?): using the %.2f s it holds",
                    path, len(data) / rate)
    if data.ndim == 1:
        data = data[:, None]
    if rate <= 0 or data.shape[1] == 0:
        raise InputError(f"{path}: no audio (rate {rate} Hz, {data.shape[1]} channels)")
    g = int(np.gcd(FS_HZ, rate))
    if not MIN_RATE_HZ <= rate <= MAX_RATE_HZ or max(FS_HZ // g, rate // g) > MAX_RATIO_TERM:
        raise InputError(f"{path}: sample rate {rate} Hz is not one audio is recorded at "
                         f"(from {MIN_RATE_HZ} to {MAX_RATE_HZ} Hz, a standard rate such as "
                         f"16000, 44100 or 48000)")
    if data.shape[1] > MAX_CHANNELS:
        raise InputError(f"{path}: {data.shape[1]} channels (at most {MAX_CHANNELS})")
    return WavInfo(path, int(rate), int(data.shape[1]), str(data.dtype), len(data)), data


def to_float(block: np.ndarray) -> np.ndarray:
    """Samples of any WAV sample type → float64 mono in int16 units."""
    x = np.asarray(block)
    if x.dtype == np.uint8:
        y = (x.astype(np.float64) - 128.0) * 256.0
    elif x.dtype.kind == "f":
        y = x.astype(np.float64) * 32768.0
    elif x.dtype.kind == "i":
        y = x.astype(np.float64) / float(2 ** (8 * x.dtype.itemsize - 16))
    else:
        raise InputError(f"unsupported WAV sample type {x.dtype}")
    return y.mean(axis=1) if y.ndim == 2 else y


def to_int16(x: np.ndarray) -> np.ndarray:
    return np.clip(np.round(x), -32768, 32767).astype(np.int16)


class Resampler:
    """Rational resampling to 16 kHz in blocks, equal to `resample_poly` on the whole signal.

    Each block is resampled with `context` input samples of its neighbours on both sides and
    trimmed, and blocks start at multiples of `down`, so every output sample sees the same
    input samples as it would in one call.
    """

    def __init__(self, rate_hz: int, block: int) -> None:
        g = int(np.gcd(FS_HZ, rate_hz))
        self.up, self.down = FS_HZ // g, rate_hz // g
        half = 10 * max(self.up, self.down)  # resample_poly's filter half-length (upsampled)
        self.context = self.down * (half // self.up // self.down + 2)
        self.block = max(block // self.down, 1) * self.down

    def blocks(self, x: np.ndarray) -> Iterator[np.ndarray]:
        """Resampled float64 of mono `x` (indexable, e.g. a memory map), block by block."""
        n = len(x)
        if self.up == self.down:
            for a in range(0, n, self.block):
                yield np.asarray(x[a : a + self.block], dtype=np.float64)
            return
        from scipy.signal import resample_poly  # here, not at import: it adds 0.5-0.8 s

        n_out = -(-n * self.up // self.down)
        done = 0
        for a in range(0, n, self.block):
            lo, hi = max(a - self.context, 0), min(a + self.block + self.context, n)
            y = resample_poly(np.asarray(x[lo:hi], np.float64), self.up, self.down)
            first = (a - lo) * self.up // self.down
            want = min(self.block * self.up // self.down, n_out - done)
            yield y[first : first + want]
            done += want


def wav_chunks(path: str | Path, t0_s: float, chunk_s: float) -> Iterator[Chunk]:
    """A WAV file as 16 kHz mono int16 chunks of `chunk_s`; sample 0 is at run time `t0_s`."""
    info, data = _open_wav(Path(path))
    if info.rate_hz != FS_HZ or info.channels != 1 or info.dtype != "int16":
        log.info("audio %s: %d Hz, %d channel(s), %s → %d Hz mono int16", info.path,
                 info.rate_hz, info.channels, info.dtype, FS_HZ)
    n_chunk = max(int(round(chunk_s * FS_HZ)), 1)
    rs = Resampler(info.rate_hz, int(_BLOCK_S * info.rate_hz))
    mono = _MonoView(data)
    pending = np.zeros(0, np.int16)
    n = 0
    for y in rs.blocks(mono):
        pending = np.concatenate([pending, to_int16(y)])
        while len(pending) >= n_chunk:
            yield pending[:n_chunk], t0_s + n / FS_HZ
            n += n_chunk
            pending = pending[n_chunk:]
    if len(pending):
        yield pending, t0_s + n / FS_HZ
    if mono.nonfinite:
        log.warning("%s: %d samples are not finite (NaN or inf): read as silence", info.path,
                    mono.nonfinite)


class _MonoView:
    """Mono float view of a (frames, channels) array, converted only where it is sliced.

    A sample that is not finite (a float WAV's NaN or inf) is read as silence and counted once
    (the resampler's slices overlap): cast to int16 it was -32768, a click at full scale.
    """

    def __init__(self, data: np.ndarray) -> None:
        self.data = data
        self.nonfinite = 0
        self._counted = 0  # samples before this index are counted

    def __len__(self) -> int:
        return len(self.data)

    def __getitem__(self, s: slice) -> np.ndarray:
        y = to_float(self.data[s])
        if self.data.dtype.kind == "f":
            bad = ~np.isfinite(y)
            a = s.start or 0
            self.nonfinite += int(np.count_nonzero(bad[max(self._counted - a, 0):]))
            self._counted = max(self._counted, a + len(y))
            y[bad] = 0.0
        return y


class MicSource:
    """Live microphone, 16 kHz mono int16, via sounddevice (imported only here).

    `callback` is what PortAudio calls in its own thread: it copies the block, stamps it on
    the monotonic clock and queues it (a full queue drops the block and counts it).
    Iterating yields chunks until `close()`.
    """

    def __init__(self, device: str | int | None, chunk_s: float, latency_s: float = -1.0,
                 queue_blocks: int = 50) -> None:
        self.device = device
        self.block = max(int(round(chunk_s * FS_HZ)), 1)
        self.latency_s = latency_s
        self.clock = MicClock(FS_HZ)
        self.dropped = 0
        self._q: queue.Queue[Chunk | None] = queue.Queue(maxsize=queue_blocks)
        self._stream = None
        self._closed = threading.Event()

    def callback(self, indata: np.ndarray, frames: int, time_info: object, status: object,
                 arrival_s: float | None = None) -> None:
        """PortAudio's block callback; `arrival_s` defaults to time.monotonic() now."""
        arrival = time.monotonic() if arrival_s is None else arrival_s
        if status:
            log.warning("microphone: %s", status)
        t0 = self.clock.stamp(frames, arrival, max(self.latency_s, 0.0))
        pcm = np.array(indata, dtype=np.int16).reshape(frames, -1)[:, 0]
        try:
            self._q.put_nowait((pcm, t0))
        except queue.Full:
            self.dropped += 1
            if self.dropped in (1, 10, 100) or self.dropped % 1000 == 0:
                log.warning("microphone: spotter too slow, %d blocks dropped", self.dropped)

    def start(self) -> MicSource:
        try:
            import sounddevice as sd
        except OSError as e:  # the PortAudio library itself is missing
            raise DeviceError(f"no microphone support: {e} (apt install libportaudio2)") from None
        dev: str | int | None = self.device
        if isinstance(dev, str) and dev.isdigit():
            dev = int(dev)
        try:
            self._stream = sd.InputStream(samplerate=FS_HZ, channels=1, dtype="int16",
                                          blocksize=self.block, device=dev,
                                          callback=self.callback)
            if self.latency_s < 0:
                self.latency_s = float(self._stream.latency)
            self._stream.start()
        except (sd.PortAudioError, ValueError) as e:
            raise DeviceError(f"cannot open microphone {self.device or 'default'}: {e}") from None
        log.info("microphone %s: %d Hz mono, %d-sample blocks, input latency %.3f s",
                 self.device or "default", FS_HZ, self.block, self.latency_s)
        return self

    def close(self) -> None:
        self._closed.set()
        if self._stream is not None:
            self._stream.stop()
            self._stream.close()
            self._stream = None
        with contextlib.suppress(queue.Full):
            self._q.put_nowait(None)

    def __iter__(self) -> Iterator[Chunk]:
        while not self._closed.is_set() or not self._q.empty():
            try:
                item = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if item is None:
                return
            yield item
