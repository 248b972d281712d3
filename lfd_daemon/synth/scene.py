"""The static scene behind the hand: a table and a wall seen by a camera pitched down (pure).

Camera frame C (x right, y down, z forward). The camera is pitched down by `pitch_rad`, so
world up in C is (0, −cos θ, −sin θ). The table is the plane `height_m` below the camera, the
wall the plane `wall_m` ahead of it (horizontal distance); each pixel sees the nearer one. The
table's front lies within the depth clip and the wall beyond it, as in the source paper's
setup, so both sides of `max_depth` are exercised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lfd_daemon.messages import Intrinsics


@dataclass(frozen=True)
class Scene:
    pitch_rad: float
    height_m: float  # camera above the table plane
    wall_m: float  # horizontal distance camera → wall

    @property
    def up(self) -> np.ndarray:
        return np.array([0.0, -np.cos(self.pitch_rad), -np.sin(self.pitch_rad)])

    @property
    def forward(self) -> np.ndarray:
        """Horizontal forward (towards the wall) in C."""
        return np.array([0.0, -np.sin(self.pitch_rad), np.cos(self.pitch_rad)])


def make_scene(k: Intrinsics, pitch_rad: float, near_m: float, wall_center_m: float) -> Scene:
    """A scene whose table is `near_m` deep at the bottom image row and whose wall is
    `wall_center_m` deep at the image centre."""
    c, s = np.cos(pitch_rad), np.sin(pitch_rad)
    ry_bottom = (k.height - 1 - k.cy) / k.fy
    return Scene(pitch_rad, near_m * (c * ry_bottom + s), wall_center_m * c)


def rays(k: Intrinsics) -> np.ndarray:
    """(H, W, 3) pixel rays with z = 1."""
    u = (np.arange(k.width) - k.cx) / k.fx
    v = (np.arange(k.height) - k.cy) / k.fy
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv, np.ones_like(uu)], axis=-1)


def scene_depth(k: Intrinsics, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free depth z (H, W) metres of the scene, and a mask of the table pixels."""
    r = rays(k)
    c, s = np.cos(scene.pitch_rad), np.sin(scene.pitch_rad)
    down = c * r[..., 1] + s  # −up · r
    ahead = c - s * r[..., 1]  # forward · r
    with np.errstate(divide="ignore"):
        z_table = np.where(down > 1e-6, scene.height_m / down, np.inf)
        z_wall = np.where(ahead > 1e-6, scene.wall_m / ahead, np.inf)
    table = z_table < z_wall
    return np.where(table, z_table, z_wall).astype(np.float32), table


def surface_coords(k: Intrinsics, scene: Scene, z: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(H, W, 2) metric texture coordinates: (x, forward) on the table, (x, height) on the wall."""
    p = rays(k) * z[..., None]
    fwd = p @ scene.forward
    height = p @ scene.up + scene.height_m
    return np.stack([p[..., 0], np.where(table, fwd, height)], axis=-1)
