"""Gaussian basis functions spread evenly in time, and the design matrix of the forcing term.

Centres sit at the phase of evenly spaced times, so each covers an equal share of the motion;
each width makes its Gaussian fall to `overlap` at the next centre (the last one copies its
neighbour's). The forcing term is f(z) = z * sum_i w_i psi_i(z) / sum_i psi_i(z).
"""

from __future__ import annotations

import math

import numpy as np

from lfd_daemon.skills._canonical import phase


def centers_widths(n_weights: int, alpha: float, overlap: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres (in phase) and widths of `n_weights` Gaussians evenly spaced in time."""
    if n_weights < 2:
        raise ValueError(f"need at least 2 basis functions, got {n_weights}")
    centers = phase(np.linspace(0.0, 1.0, n_weights), alpha)
    widths = np.empty(n_weights)
    widths[:-1] = -math.log(overlap) / np.diff(centers) ** 2
    widths[-1] = widths[-2]
    return centers, widths


def design_matrix(z: np.ndarray, centers: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """Phi (n, n_weights): row k is z_k times the normalised activations at phase z_k."""
    z = np.asarray(z, dtype=float)
    psi = np.exp(-widths * np.square(z[:, None] - centers))
    psi *= (z / psi.sum(axis=1))[:, None]
    return psi
