"""Obstacles as β-agents: projection of each robot on each obstacle (paper eq. (6)-(8)).

A β-agent is the point of an obstacle closest to a robot, moving with the robot's velocity
projected on the obstacle's tangent. Pure kernels over arrays.

References
----------
Seed paper §3.2, eq. (6)-(8); Olfati-Saber (2006) §VII (β-agents of circles and walls);
NOTES.md item 5.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Obstacles:
    """A set of circular obstacles and straight walls (segments).

    Attributes
    ----------
    circle_centers : array (K, 2), m
    circle_radii : array (K,), m, > 0
    wall_starts, wall_ends : arrays (W, 2), m
        End points of each wall segment (a wall longer than the arena behaves as a line).
    """

    circle_centers: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    circle_radii: FloatArray = field(default_factory=lambda: np.zeros(0))
    wall_starts: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    wall_ends: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        for name in ("circle_centers", "circle_radii", "wall_starts", "wall_ends"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.circle_centers.reshape(-1, 2).shape[0] != self.circle_radii.shape[0]:
            raise ValueError("circle_centers and circle_radii must have the same length")
        object.__setattr__(self, "circle_centers", self.circle_centers.reshape(-1, 2))
        object.__setattr__(self, "wall_starts", self.wall_starts.reshape(-1, 2))
        object.__setattr__(self, "wall_ends", self.wall_ends.reshape(-1, 2))
        if np.any(self.circle_radii <= 0):
            raise ValueError("circle radius must be > 0")
        if self.wall_starts.shape != self.wall_ends.shape:
            raise ValueError("wall_starts and wall_ends must have the same shape")
        if np.any(np.linalg.norm(self.wall_ends - self.wall_starts, axis=1) == 0):
            raise ValueError("a wall must have two distinct end points")

    @property
    def count(self) -> int:
        """Number of obstacles K + W."""
        return self.circle_radii.shape[0] + self.wall_starts.shape[0]


def project_on_obstacles(obstacles: Obstacles, positions: FloatArray) -> FloatArray:
    """β-agent positions q̂_{i,k}: the closest point of obstacle k to robot i (paper eq. (6)-(7)).

    Circles: q̂ = μ q_i + (1 − μ) y_k with μ = R_k/‖q_i − y_k‖ (Olfati-Saber 2006 §VII).
    Walls: orthogonal projection on the segment, clamped to its end points.

    Parameters
    ----------
    obstacles : Obstacles
    positions : array (N, 2), m

    Returns
    -------
    array (N, K + W, 2), m — circles first, then walls.
    """
    q = np.asarray(positions, dtype=float)
    c = obstacles.circle_centers
    rel = q[:, None, :] - c[None, :, :]
    dist = np.sqrt(np.einsum("nkj,nkj->nk", rel, rel))
    mu = obstacles.circle_radii[None, :] / np.maximum(dist, 1e-12)
    circ = mu[..., None] * q[:, None, :] + (1.0 - mu[..., None]) * c[None, :, :]
    if obstacles.wall_starts.shape[0] == 0:
        return circ
    s, e = obstacles.wall_starts, obstacles.wall_ends
    seg = e - s
    t = np.einsum("nwk,wk->nw", q[:, None, :] - s[None, :, :], seg) / np.einsum(
        "wk,wk->w", seg, seg
    )
    wall = s[None, :, :] + np.clip(t, 0.0, 1.0)[..., None] * seg[None, :, :]
    return np.concatenate([circ, wall], axis=1)


def project_velocity_on_obstacles(
    obstacles: Obstacles, positions: FloatArray, velocities: FloatArray
) -> FloatArray:
    """β-agent velocities p̂_{i,k}: robot velocity projected on the obstacle tangent.

    Circles: p̂ = μ (I − a aᵀ) p_i with a = (q_i − y_k)/‖q_i − y_k‖; walls: (I − n nᵀ) p_i with n
    the wall normal (Olfati-Saber 2006 §VII, used by the double-integrator controller, eq. (11)).

    Returns
    -------
    array (N, K + W, 2), m/s
    """
    q = np.asarray(positions, dtype=float)
    p = np.asarray(velocities, dtype=float)
    rel = q[:, None, :] - obstacles.circle_centers[None, :, :]
    dist = np.maximum(np.linalg.norm(rel, axis=-1), 1e-12)
    a = rel / dist[..., None]
    mu = obstacles.circle_radii[None, :] / dist
    pa = np.einsum("nkj,nj->nk", a, p)
    circ = mu[..., None] * (p[:, None, :] - pa[..., None] * a)
    s = obstacles.wall_starts
    seg = obstacles.wall_ends - s
    tang = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    # Beyond an end point the β-agent is pinned to that end point and does not move.
    t = np.einsum("nwk,wk->nw", q[:, None, :] - s[None, :, :], seg) / np.einsum(
        "wk,wk->w", seg, seg
    )
    interior = ((t > 0.0) & (t < 1.0)).astype(float)
    wall = (interior * np.einsum("nj,wj->nw", p, tang))[..., None] * tang[None, :, :]
    return np.concatenate([circ, wall], axis=1)


def inside_obstacles(obstacles: Obstacles, positions: FloatArray) -> NDArray[np.bool_]:
    """Whether each robot is inside each obstacle (walls have no inside), (N, K + W) bool."""
    q = np.asarray(positions, dtype=float)
    rel = q[:, None, :] - obstacles.circle_centers[None, :, :]
    inside = np.einsum("nkj,nkj->nk", rel, rel) < obstacles.circle_radii[None, :] ** 2
    return np.concatenate([inside, np.zeros((q.shape[0], obstacles.wall_starts.shape[0]), bool)], 1)


def obstacle_clearance(obstacles: Obstacles, positions: FloatArray) -> FloatArray:
    """Signed clearance from each robot to each obstacle surface, m (negative inside a circle).

    Returns
    -------
    array (N, K + W)
    """
    q = np.asarray(positions, dtype=float)
    circ = (
        np.linalg.norm(q[:, None, :] - obstacles.circle_centers[None, :, :], axis=-1)
        - obstacles.circle_radii[None, :]
    )
    proj = project_on_obstacles(obstacles, q)[:, obstacles.circle_radii.shape[0] :, :]
    wall = np.linalg.norm(proj - q[:, None, :], axis=-1)
    return np.concatenate([circ, wall], axis=1)
