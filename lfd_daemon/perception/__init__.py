"""Perception: MediaPipe landmarks (hands.py, shell) → metric 3-D in camera frame C (pure)."""
