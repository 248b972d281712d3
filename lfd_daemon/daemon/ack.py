"""Feedback to the person teaching (issue 10): every accepted grasp or release acknowledged at
once, so a missed word is noticed and repeated: a line on stderr and, with `[voice]
acknowledge = "beep"`, a short earcon on the default audio output.

The earcon is best effort: without PortAudio or an output device the daemon warns once and
stays silent (the line is always written); sounddevice is imported only when beeping.
"""

from __future__ import annotations

import logging
import sys
from typing import Any, TextIO

import numpy as np

log = logging.getLogger(__name__)

EARCON_FS_HZ = 22050
EARCON_S = 0.09
EARCON_HZ = {"grasp": 880.0, "release": 587.0}  # rising for take, lower for let go
EARCON_GAIN = 0.3


def ack_line(word: str, t: float, source: str) -> str:
    return f"lfd-daemon: {word} at t={t:.2f} s ({source})"


def earcon(word: str) -> np.ndarray:
    """A short float32 tone per word, 10 ms fades so it does not click; a motion-completed event
    sounds the same (the line says which)."""
    n = int(EARCON_S * EARCON_FS_HZ)
    t = np.arange(n) / EARCON_FS_HZ
    fade = np.minimum(1.0, np.minimum(t, t[::-1]) / 0.01)
    return (EARCON_GAIN * fade * np.sin(2 * np.pi * EARCON_HZ.get(word, 700.0) * t)).astype(
        np.float32)


class Acknowledger:
    """The session's `acknowledge` callback in `run`."""

    def __init__(self, mode: str, stream: TextIO | None = None) -> None:
        self._stream = stream
        self._sd: Any = _output() if mode == "beep" else None

    def __call__(self, word: str, t: float, source: str) -> None:
        print(ack_line(word, t, source), file=self._stream or sys.stderr, flush=True)
        if self._sd is None:
            return
        try:
            self._sd.play(earcon(word), EARCON_FS_HZ, blocking=False)
        except Exception as e:  # noqa: BLE001 (PortAudio's errors: no earcon, the run goes on)
            log.warning("acknowledge: earcon failed (%s); no more earcons this run", e)
            self._sd = None


def _output() -> Any:
    """sounddevice when there is an output device, else None (one warning)."""
    try:
        import sounddevice as sd

        sd.query_devices(kind="output")
    except Exception as e:  # noqa: BLE001 (OSError: no PortAudio; PortAudioError: no device)
        log.warning("acknowledge = \"beep\": no audio output (%s); acknowledging on stderr only",
                    e)
        return None
    return sd
