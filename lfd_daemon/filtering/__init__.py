"""Filtering: the batched constant-velocity Kalman filter for hand landmarks."""
