"""lfd-daemon: learning pick-and-place skills from one hand, a camera and two words.

Data flow (DESIGN.md): sources → perception → filtering → segmentation → skills →
transport → robot, with every stage logged to Rerun. Pure stages take and return arrays.
"""

import os as _os

__version__ = "0.1.0"

# OpenCV warns on every 16-bit FFV1 open (bundle depth) that only GRAY16 was "tested"; it reads
# the level once, at its first log line, and the headless wheel has no setter. Errors still show.
_os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
