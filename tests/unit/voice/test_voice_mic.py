"""The microphone path without a microphone: PortAudio's callback fed from a WAV file.

Blocks arrive in another thread, late by the input latency plus jitter, exactly as
sounddevice delivers them; the spotter consumes the queue as it would live.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy.io import wavfile
from scipy.signal import resample_poly

from lfd_daemon.config import Config
from lfd_daemon.voice.audio import MicSource, wav_chunks
from lfd_daemon.voice.dsp import FS_HZ, add_noise
from lfd_daemon.voice.speech import splice, synthesize
from lfd_daemon.voice.stream import make_spotter, spot

T0 = 1000.0  # monotonic time of the stream's first sample
LATENCY = 0.03


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> tuple[str, tuple[float, ...]]:
    """'release' and 'grasp' in sentences, saved as 44.1 kHz stereo like a sound card."""
    pieces = [synthesize(t, "en-us", 150) for t in ("okay", "release", "it now",
                                                     "please", "grasp", "the cup")]
    sp = splice(pieces, [0.08, 0.08, 1.2, 0.08, 0.08], lead_s=0.8)
    pcm = add_noise(np.concatenate([sp.pcm, np.zeros(FS_HZ, np.int16)]), 25.0,
                    np.random.default_rng(3))
    hi = np.round(resample_poly(pcm.astype(float), 441, 160)).astype(np.int16)
    path = tmp_path_factory.mktemp("mic") / "mic.wav"
    wavfile.write(path, 44100, np.stack([hi, hi // 2], axis=1))
    return str(path), (sp.starts_s[1], sp.starts_s[4])


def test_callback_thread_to_events(recording) -> None:
    path, (t_release, t_grasp) = recording
    mic = MicSource(None, 0.1, latency_s=LATENCY, queue_blocks=10000)
    rng = np.random.default_rng(0)

    def portaudio() -> None:
        n = 0
        for pcm, _ in wav_chunks(path, 0.0, 0.1):
            n += len(pcm)
            arrival = T0 + n / FS_HZ + LATENCY + rng.exponential(0.003)
            mic.callback(pcm.reshape(-1, 1), len(pcm), None, None, arrival_s=arrival)
        mic.close()

    feeder = threading.Thread(target=portaudio)
    feeder.start()
    events = list(spot(make_spotter(Config().voice, "pocketsphinx"), mic))
    feeder.join()
    assert [e.word for e in events] == ["release", "grasp"]
    assert abs(events[0].t - (T0 + t_release)) <= 0.25
    assert abs(events[1].t - (T0 + t_grasp)) <= 0.25
    assert mic.dropped == 0


def test_full_queue_drops_and_counts() -> None:
    mic = MicSource(None, 0.1, latency_s=0.0, queue_blocks=2)
    block = np.zeros((1600, 1), np.int16)
    for k in range(5):
        mic.callback(block, 1600, None, "input overflow" if k == 4 else None,
                     arrival_s=1.0 + 0.1 * k)
    assert mic.dropped == 3
    mic.close()
    assert [round(t, 3) for _, t in mic] == [0.9, 1.0]  # stamped t0 of each queued block
