"""lfd-daemon: learning pick-and-place skills from one hand, a camera and two words.

Data flow (DESIGN.md): sources → perception → filtering → segmentation → skills →
transport → robot, with every stage logged to Rerun. Pure stages take and return arrays.
"""

__version__ = "0.1.0"
