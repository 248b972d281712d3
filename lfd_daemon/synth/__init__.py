"""Synthetic RGB-D + audio recordings with ground truth (`lfd-daemon synth`): a real hand
photo composited along a pick-and-place path, with the depth artefacts of a stereo camera."""
