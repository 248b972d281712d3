"""The session core: one run of tracking → keyword gating → segmentation → skills → teleop
targets, with its run files and figures; `process` (offline.py) and `run` (daemon/) drive it."""

from lfd_daemon.session.core import MODES, Session, Tracked

__all__ = ["MODES", "Session", "Tracked"]
