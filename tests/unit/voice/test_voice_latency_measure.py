"""The benchmark's keyword latency is counted in samples, so a float subtraction cannot push
a latency of exactly 0.4 s over the 0.4 s limit (issue 10 measured 0.40000000000000013)."""

from __future__ import annotations

import numpy as np

from lfd_daemon.bench.spotting import measure
from lfd_daemon.messages import VoiceEvent
from lfd_daemon.voice.corpus import Corpus, Instance
from lfd_daemon.voice.dsp import FS_HZ


class _EmitAt:
    """Emits one "grasp" in the chunk that ends at `at_s` (a stand-in engine)."""

    def __init__(self, at_s: float) -> None:
        self.at_s = at_s

    def feed(self, pcm: np.ndarray, t0_s: float) -> list[VoiceEvent]:
        end = t0_s + len(pcm) / FS_HZ
        if abs(end - self.at_s) < 0.5 / FS_HZ:
            return [VoiceEvent("grasp", 1.3, 1.7, 1.3, 1.0, "stub", "grasp")]
        return []

    def flush(self) -> list[VoiceEvent]:
        return []


def test_a_latency_of_whole_samples_is_exact() -> None:
    # the word ends at sample 27200 (1.7 s); the event comes with the chunk ending at 2.1 s
    corpus = Corpus(np.zeros(3 * FS_HZ, np.int16),
                    (Instance("grasp", "grasp", 1.3, 1.7, "en-us", 150),), ("grasp",))
    assert 2.1 - 1.7 > 0.4  # what the float subtraction alone gives
    out = measure(_EmitAt(2.1), corpus, chunk_s=0.1)  # type: ignore[arg-type]
    assert out["found_frac"] == 1.0
    assert out["latency_p95_s"] == out["latency_max_s"] == 0.4
