"""lfd-daemon: learning pick-and-place skills from one hand, a camera and two words.

Data flow (DESIGN.md): sources → perception → filtering → segmentation → skills →
transport → robot, with every stage logged to Rerun. Pure stages take and return arrays.
"""

import os as _os

__version__ = "0.1.0"

# OpenCV warns on every 16-bit FFV1 open (bundle depth) that only GRAY16 was "tested"; it reads
# the level once, at its first log line, and the headless wheel has no setter. Errors still show.
_os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
# numpy's OpenBLAS starts a thread per core for a 50×50 solve. Beside MediaPipe on two busy
# cores those threads wait for each other: a ridge solve took 11 ms (p99 55 ms) instead of
# 31 µs (p99 0.15 ms) on one thread. Every matrix here is small; read when numpy loads.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
