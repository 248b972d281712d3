"""Semi-implicit Euler steps of the DMP transformation system, in block closed form.

Both DMP variants are, per dimension, the same linear second-order system driven by an input
that does not depend on the state:

    v[k+1] = v[k] + h (u[k] - a y[k] - c v[k]),   y[k+1] = y[k] + h v[k+1],

with a = alpha_y beta_y / tau^2 and c = alpha_y / tau (movement_primitives' Euler order:
velocity first, then position with the new velocity). Stepping that in a Python loop costs
tens of milliseconds per rollout; here the steps are taken L at a time: inside a block the
state is a matrix power applied to the block's first state plus a convolution of the inputs
with the impulse response (one matrix product for all blocks), and only the block boundaries
are propagated one after another. The result equals step-by-step Euler to rounding.
"""

from __future__ import annotations

import numpy as np

BLOCK = 64


def _system(h: float, a: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """One step as x[k+1] = M x[k] + b u[k] with x = (y, v)."""
    M = np.array([[1.0 - h * h * a, h * (1.0 - h * c)], [-h * a, 1.0 - h * c]])
    return M, np.array([h * h, h])


def euler_linear(
    y0: np.ndarray, v0: np.ndarray, u: np.ndarray, h: float, a: float, c: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (n+1, D) after n steps of size h driven by inputs u (n, D)."""
    y0 = np.asarray(y0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    n, dims = u.shape
    M, b = _system(h, a, c)
    powers = np.empty((BLOCK + 1, 2, 2))
    powers[0] = np.eye(2)
    for i in range(1, BLOCK + 1):
        powers[i] = M @ powers[i - 1]
    impulse = powers[:BLOCK] @ b  # (L, 2): response i steps after a unit input
    lag = np.arange(BLOCK)[:, None] - np.arange(BLOCK)[None, :]
    G = np.where((lag >= 0)[..., None], impulse[np.clip(lag, 0, None)], 0.0)  # (L, L, 2)

    n_blocks = -(-n // BLOCK)
    padded = np.zeros((n_blocks * BLOCK, dims))
    padded[:n] = u
    blocks = padded.reshape(n_blocks, BLOCK, dims).transpose(0, 2, 1)  # (K, D, L)
    forced = blocks @ G.transpose(1, 0, 2).reshape(BLOCK, 2 * BLOCK)  # (K, D, 2L)
    forced = forced.reshape(n_blocks, dims, BLOCK, 2)

    starts = np.empty((n_blocks, dims, 2))
    x = np.stack([y0, v0], axis=-1)  # (D, 2)
    ML = powers[BLOCK]
    for k in range(n_blocks):
        starts[k] = x
        x = x @ ML.T + forced[k, :, -1]
    free = np.einsum("kds,its->kdit", starts, powers[1:])  # (K, D, L, 2)
    states = (free + forced).transpose(0, 2, 1, 3).reshape(n_blocks * BLOCK, dims, 2)[:n]
    y = np.concatenate([y0[None], states[:, :, 0]])
    v = np.concatenate([v0[None], states[:, :, 1]])
    return y, v
