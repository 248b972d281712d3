"""Online MTM segmentation: hand states and keyword events → reach, grasp, move, position, release.

`OnlineSegmenter` is the state machine; `split` holds the move/position rule that the
synthetic ground truth shares; `smooth` the RTS smoothing of a segment's window.
"""

from lfd_daemon.segmentation.online import OnlineSegmenter
from lfd_daemon.segmentation.split import move_position_boundary, split_move_position

__all__ = ["OnlineSegmenter", "move_position_boundary", "split_move_position"]
