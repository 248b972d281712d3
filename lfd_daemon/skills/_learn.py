"""Learning as a visible pipeline, in least-squares sufficient statistics.

demonstration (W) -> canonical frame -> target forces -> design matrix Phi ->
A += Phi^T Phi, b += Phi^T F -> weights = (A + ridge I)^-1 b.

A and b are sums over demonstrations, so absorbing one more never revisits the old ones and
gives the same weights as one fit on all of them stacked; the ridge term is added once, at the
solve, not once per demonstration.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from lfd_daemon.config import DmpConfig
from lfd_daemon.skills._basis import centers_widths, design_matrix
from lfd_daemon.skills._canonical import alpha_z, phase
from lfd_daemon.skills._frame import CanonicalFrame, canonical_frame
from lfd_daemon.skills._resample import Demo
from lfd_daemon.skills._transform import Variant, target_forces


@dataclass(frozen=True)
class DmpParams(DmpConfig):
    """The configured DMP constants (`config.DmpConfig`, the DMP part of `[skills]`, whose
    fields and defaults these are) plus the two the basis fixes; alpha_y, beta_y are the
    source paper's D and K / D (DESIGN.md)."""

    final_phase: float = 0.01  # phase at the end of the motion, as movement_primitives
    overlap: float = 0.8  # a Gaussian's value at its neighbour's centre, as movement_primitives

    @classmethod
    def from_config(cls, c: DmpConfig) -> DmpParams:
        return cls(**{f.name: getattr(c, f.name) for f in dataclasses.fields(DmpConfig)})

    @property
    def alpha_z(self) -> float:
        return alpha_z(self.final_phase)

    def basis(self) -> tuple[np.ndarray, np.ndarray]:
        return centers_widths(self.n_weights, self.alpha_z, self.overlap)

    def design(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phase and design matrix at normalised times s = t / tau."""
        z = phase(s, self.alpha_z)
        return z, design_matrix(z, *self.basis())


@dataclass(frozen=True, eq=False)
class Statistics:
    """Sums of Phi^T Phi (n_weights, n_weights) and Phi^T F (n_weights, 3) over demonstrations."""

    A: np.ndarray
    b: np.ndarray
    count: int

    @classmethod
    def empty(cls, n_weights: int) -> Statistics:
        return cls(np.zeros((n_weights, n_weights)), np.zeros((n_weights, 3)), 0)

    def plus(self, A: np.ndarray, b: np.ndarray) -> Statistics:
        return Statistics(self.A + A, self.b + b, self.count + 1)


def to_canonical(demo: Demo) -> tuple[CanonicalFrame, np.ndarray, np.ndarray, np.ndarray]:
    """The demonstration's own frame and its position, velocity, acceleration in it."""
    frame = canonical_frame(demo.pos[0], demo.pos[-1])
    return frame, frame.point_to(demo.pos), frame.vector_to(demo.vel), frame.vector_to(demo.acc)


def demo_statistics(
    demo: Demo, variant: Variant, params: DmpParams
) -> tuple[np.ndarray, np.ndarray]:
    """(Phi^T Phi, Phi^T F) of one demonstration, in its canonical frame."""
    _, y, yd, ydd = to_canonical(demo)
    z, Phi = params.design(demo.t_s / demo.duration_s)
    F = target_forces(variant, demo.t_s, y, yd, ydd, z, params.alpha_y, params.beta_y)
    return Phi.T @ Phi, Phi.T @ F


def ridge_weights(stats: Statistics, ridge: float) -> np.ndarray:
    """Weights (n_weights, 3) of the forcing term in the canonical frame."""
    n = stats.A.shape[0]
    return np.linalg.solve(stats.A + ridge * np.eye(n), stats.b)
