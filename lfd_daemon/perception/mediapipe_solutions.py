"""MediaPipe's legacy solutions, imported without matplotlib.

`import mediapipe` (0.10.21) loads `solutions/drawing_utils.py`, which imports
`matplotlib.pyplot` for `plot_landmarks` alone: 0.3-0.45 s of a 0.55-0.7 s import, a fifth
of the daemon's startup to its first frame. Nothing here plots, so placeholders stand in for
matplotlib while MediaPipe loads and are removed after; a later `import matplotlib.pyplot`
(`lfd-daemon report`) gets the real one.
"""

from __future__ import annotations

import sys
import types

_PLACEHOLDERS = ("matplotlib", "matplotlib.pyplot")


def solutions() -> types.ModuleType:
    """`mediapipe.solutions`."""
    if "mediapipe" not in sys.modules:
        placed = [name for name in _PLACEHOLDERS if name not in sys.modules]
        for name in placed:
            sys.modules[name] = types.ModuleType(name)
        try:
            import mediapipe  # noqa: F401
        finally:
            for name in placed:
                del sys.modules[name]
    return sys.modules["mediapipe"].solutions
