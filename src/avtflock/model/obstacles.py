"""Obstacles as β-agents: projection of each robot on each obstacle (paper eq. (6)-(8)).

A β-agent is the point of an obstacle closest to a robot, moving with the robot's velocity
projected on the obstacle's tangent. Scalar kernels compiled with numba (the step loop inlines
them); :func:`obstacle_clearance` and :func:`inside_obstacles` over arrays, for metrics.

References
----------
Seed paper §3.2, eq. (6)-(8); Olfati-Saber (2006) §VII (β-agents of circles and walls);
NOTES.md item 5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Annotated

import numpy as np
from annotated_types import Gt
from numpy.typing import ArrayLike, NDArray

from avtflock._jit import kernel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Circle:
    """A circular obstacle (a cylinder).

    Attributes
    ----------
    center : (x, y), m
    radius : float > 0, m
    """

    center: tuple[float, float]
    radius: Annotated[float, Gt(0)]


@dataclass(frozen=True)
class Wall:
    """A straight wall, the segment from ``start`` to ``end`` (a wall longer than the arena
    behaves as a line).

    Attributes
    ----------
    start, end : (x, y), m — two distinct end points.
    """

    start: tuple[float, float]
    end: tuple[float, float]

    def __post_init__(self) -> None:
        if tuple(self.start) == tuple(self.end):
            raise ValueError(f"end: a wall needs two distinct end points (got {self.start} twice)")


def _frozen(rows: list, width: int) -> FloatArray:
    arr = np.array(rows, dtype=float).reshape(-1, width) if width else np.array(rows, float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Obstacles:
    """A set of circular obstacles and straight walls (the ``[obstacles]`` of a scenario).

    Attributes
    ----------
    circles : tuple of Circle
    walls : tuple of Wall

    The kernels read them as read-only arrays: :attr:`circle_centers` (K, 2),
    :attr:`circle_radii` (K,), :attr:`wall_starts` and :attr:`wall_ends` (W, 2).
    """

    circles: tuple[Circle, ...] = ()
    walls: tuple[Wall, ...] = ()

    @classmethod
    def from_arrays(
        cls,
        circle_centers: ArrayLike = (),
        circle_radii: ArrayLike = (),
        wall_starts: ArrayLike = (),
        wall_ends: ArrayLike = (),
    ) -> Obstacles:
        """Obstacles from arrays of centers (K, 2) and radii (K,), wall starts and ends (W, 2)."""
        centers = np.asarray(circle_centers, dtype=float).reshape(-1, 2)
        starts = np.asarray(wall_starts, dtype=float).reshape(-1, 2)
        ends = np.asarray(wall_ends, dtype=float).reshape(-1, 2)
        radii = np.asarray(circle_radii, dtype=float).reshape(-1)
        if centers.shape[0] != radii.shape[0]:
            raise ValueError("circle_centers and circle_radii must have the same length")
        if starts.shape != ends.shape:
            raise ValueError("wall_starts and wall_ends must have the same shape")
        circles = zip(centers.tolist(), radii.tolist(), strict=True)
        walls = zip(starts.tolist(), ends.tolist(), strict=True)
        return cls(
            tuple(Circle(tuple(c), r) for c, r in circles),
            tuple(Wall(tuple(a), tuple(b)) for a, b in walls),
        )

    @cached_property
    def circle_centers(self) -> FloatArray:
        """Centers (K, 2), m."""
        return _frozen([c.center for c in self.circles], 2)

    @cached_property
    def circle_radii(self) -> FloatArray:
        """Radii (K,), m."""
        return _frozen([c.radius for c in self.circles], 0)

    @cached_property
    def wall_starts(self) -> FloatArray:
        """Start points of the walls (W, 2), m."""
        return _frozen([w.start for w in self.walls], 2)

    @cached_property
    def wall_ends(self) -> FloatArray:
        """End points of the walls (W, 2), m."""
        return _frozen([w.end for w in self.walls], 2)

    @property
    def count(self) -> int:
        """Number of obstacles K + W."""
        return len(self.circles) + len(self.walls)


@kernel(inline="always")
def circle_beta_agent(
    px: float, py: float, cx: float, cy: float, radius: float
) -> tuple[float, float, float, float, float]:
    """β-agent of a circle for a robot at (px, py) (paper eq. (6)-(7); Olfati-Saber 2006 §VII):
    q̂ = μ q + (1 − μ) y with μ = R/‖q − y‖.

    Returns (zx, zy, ax, ay, μ): z = q̂ − q (flipped when the robot is inside the circle, so
    that the repulsion pushes it out), a = (q − y)/‖q − y‖ the outward normal, and μ.
    """
    rx = px - cx
    ry = py - cy
    dist = max(math.sqrt(rx * rx + ry * ry), 1e-12)
    mu = radius / dist
    zx = mu * px + (1.0 - mu) * cx - px
    zy = mu * py + (1.0 - mu) * cy - py
    if rx * rx + ry * ry < radius * radius:
        zx, zy = -zx, -zy
    return zx, zy, rx / dist, ry / dist, mu


@kernel(inline="always")
def wall_beta_agent(
    px: float, py: float, sx: float, sy: float, ex: float, ey: float
) -> tuple[float, float, float]:
    """β-agent of a wall segment (start s, end e): the orthogonal projection of the robot on
    the segment, clamped to its end points (paper eq. (6)-(7)).

    Returns (zx, zy, t): z = q̂ − q and the unclamped projection parameter t (in (0, 1) when
    the β-agent is inside the segment).
    """
    dx = ex - sx
    dy = ey - sy
    t = ((px - sx) * dx + (py - sy) * dy) / (dx * dx + dy * dy)
    tc = min(max(t, 0.0), 1.0)
    return sx + tc * dx - px, sy + tc * dy - py, t


@kernel(inline="always")
def circle_beta_velocity(
    vx: float, vy: float, ax: float, ay: float, mu: float
) -> tuple[float, float]:
    """β-agent velocity of a circle p̂ = μ (I − a aᵀ) p (Olfati-Saber 2006 §VII; used by the
    double-integrator law, eq. (11)); a, μ from :func:`circle_beta_agent`."""
    pa = ax * vx + ay * vy
    return mu * (vx - pa * ax), mu * (vy - pa * ay)


@kernel(inline="always")
def wall_beta_velocity(
    vx: float, vy: float, sx: float, sy: float, ex: float, ey: float, t: float
) -> tuple[float, float]:
    """β-agent velocity of a wall: p projected on the wall's direction while the β-agent is
    inside the segment (0 < t < 1), zero when it is pinned to an end point."""
    dx = ex - sx
    dy = ey - sy
    length = math.sqrt(dx * dx + dy * dy)
    tx = dx / length
    ty = dy / length
    along = (1.0 if (t > 0.0 and t < 1.0) else 0.0) * (vx * tx + vy * ty)
    return along * tx, along * ty


@kernel
def _clearance(
    q: FloatArray, centers: FloatArray, radii: FloatArray, starts: FloatArray, ends: FloatArray
) -> FloatArray:
    out = np.empty((q.shape[0], radii.shape[0] + starts.shape[0]))
    for i in range(q.shape[0]):
        for k in range(radii.shape[0]):
            rx = q[i, 0] - centers[k, 0]
            ry = q[i, 1] - centers[k, 1]
            out[i, k] = math.sqrt(rx * rx + ry * ry) - radii[k]
        for w in range(starts.shape[0]):
            zx, zy, _ = wall_beta_agent(
                q[i, 0], q[i, 1], starts[w, 0], starts[w, 1], ends[w, 0], ends[w, 1]
            )
            out[i, radii.shape[0] + w] = math.sqrt(zx * zx + zy * zy)
    return out


def inside_obstacles(obstacles: Obstacles, positions: FloatArray) -> NDArray[np.bool_]:
    """Whether each robot is inside each obstacle (walls have no inside), (N, K + W) bool."""
    q = np.asarray(positions, dtype=float)
    rel = q[:, None, :] - obstacles.circle_centers[None, :, :]
    inside = np.einsum("nkj,nkj->nk", rel, rel) < obstacles.circle_radii[None, :] ** 2
    return np.concatenate([inside, np.zeros((q.shape[0], obstacles.wall_starts.shape[0]), bool)], 1)


def obstacle_clearance(obstacles: Obstacles, positions: FloatArray) -> FloatArray:
    """Signed clearance from each robot to each obstacle surface, m (negative inside a circle;
    walls: the distance to the segment), (N, K + W), circles first."""
    q = np.ascontiguousarray(np.asarray(positions, dtype=float).reshape(-1, 2))
    o = obstacles
    return _clearance(q, o.circle_centers, o.circle_radii, o.wall_starts, o.wall_ends)
