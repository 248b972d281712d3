"""MediaPipe's solutions load without matplotlib, and matplotlib still loads for real after
(a fresh interpreter: this one may have imported either already)."""

from __future__ import annotations

import subprocess
import sys

PROBE = """
import sys
from lfd_daemon.perception.mediapipe_solutions import solutions
hands = solutions().hands.Hands
loaded = sorted(m for m in sys.modules if m.split(".")[0] == "matplotlib")
import matplotlib.pyplot as plt
print(hands.__name__, loaded, callable(plt.figure), plt.__file__ is not None)
"""


def test_mediapipe_loads_without_matplotlib_and_leaves_the_real_one_importable():
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    assert out == ["Hands", "[]", "True", "True"]
