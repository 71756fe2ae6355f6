"""Reference trajectory q_d(t), v_d(t) for the navigation term γ (paper eq. (12), (21), §5).

A reference is a list of segments, each active from its start time until the next one starts:
a circle traversed at constant angular speed, a fixed point (the paper's goal switch), or
waypoints visited at constant speed.

References
----------
Seed paper §5.1: circular reference of 4 m radius, goal (−4, 4) m from t = 850 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Literal

import numpy as np
from annotated_types import Gt, MinLen
from numpy.typing import ArrayLike, NDArray

from avtflock.model.limits import TaggedBy

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CircleSegment:
    """q_d(t) = c + R [cos φ, sin φ], φ(t) = φ₀ + 2π (t − start)/period.

    Attributes
    ----------
    kind : "circle"
    start : float, s — when the segment becomes active.
    center : (x, y), m
    radius : float > 0, m
    period : float ≠ 0, s — one turn (negative: clockwise).
    phase : float, rad — φ₀.
    """

    kind: Literal["circle"] = field(default="circle", kw_only=True)
    start: float = 0.0
    center: tuple[float, float] = (0.0, 0.0)
    radius: Annotated[float, Gt(0)] = 4.0
    period: float = 400.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        if self.period == 0:
            raise ValueError("period: must be non-zero (negative: clockwise)")

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray]:
        w = 2.0 * np.pi / self.period
        ang = self.phase + w * (t - self.start)
        c, s = np.cos(ang), np.sin(ang)
        q = np.array(self.center) + self.radius * np.array([c, s])
        v = self.radius * w * np.array([-s, c])
        return q, v

    def evaluate_many(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``evaluate`` at every time of ``t`` (K,): positions and velocities (K, 2)."""
        w = 2.0 * np.pi / self.period
        ang = self.phase + w * (t - self.start)
        c, s = np.cos(ang), np.sin(ang)
        q = np.asarray(self.center) + self.radius * np.column_stack([c, s])
        v = self.radius * w * np.column_stack([-s, c])
        return q, v


@dataclass(frozen=True)
class PointSegment:
    """q_d(t) = position, v_d = 0 (the paper's final goal).

    Attributes
    ----------
    kind : "point"
    start : float, s
    position : (x, y), m
    """

    kind: Literal["point"] = field(default="point", kw_only=True)
    start: float = 0.0
    position: tuple[float, float] = (0.0, 0.0)

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray]:
        return np.array(self.position, dtype=float), np.zeros(2)

    def evaluate_many(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``evaluate`` at every time of ``t`` (K,)."""
        q = np.broadcast_to(np.asarray(self.position, dtype=float), (t.size, 2)).copy()
        return q, np.zeros((t.size, 2))


@dataclass(frozen=True, kw_only=True)
class WaypointSegment:
    """Piecewise-linear path through ``points`` at constant ``speed``; holds the last point.

    Attributes
    ----------
    kind : "waypoints"
    start : float, s
    points : one or more (x, y), m
    speed : float > 0, m/s
    """

    kind: Literal["waypoints"] = "waypoints"
    start: float = 0.0
    points: Annotated[tuple[tuple[float, float], ...], MinLen(1)]
    speed: Annotated[float, Gt(0)] = 0.1

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray]:
        pts = np.asarray(self.points, dtype=float)
        legs = np.diff(pts, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        s = self.speed * (t - self.start)
        if s < 0.0:  # before the segment starts: wait at the first point
            return pts[0].copy(), np.zeros(2)
        if s >= cum[-1] or len(legs) == 0:
            return pts[-1].copy(), np.zeros(2)
        k = int(np.searchsorted(cum, s, side="right") - 1)
        direction = legs[k] / lengths[k]
        return pts[k] + (s - cum[k]) * direction, self.speed * direction

    def evaluate_many(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``evaluate`` at every time of ``t`` (K,)."""
        pts = np.asarray(self.points, dtype=float)
        q = np.broadcast_to(pts[-1], (t.size, 2)).copy()
        v = np.zeros((t.size, 2))
        legs = np.diff(pts, axis=0)
        if len(legs) == 0:
            return q, v
        lengths = np.linalg.norm(legs, axis=1)
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        s = self.speed * (t - self.start)
        moving = (s >= 0.0) & (s < cum[-1])
        k = np.searchsorted(cum, s[moving], side="right") - 1
        direction = legs[k] / lengths[k][:, None]
        q[moving] = pts[k] + (s[moving] - cum[k])[:, None] * direction
        v[moving] = self.speed * direction
        q[s < 0.0] = pts[0]
        return q, v


#: One segment of a reference; a scenario file tells them apart by their ``kind``.
Segment = Annotated[CircleSegment | PointSegment | WaypointSegment, TaggedBy("kind")]


@dataclass(frozen=True)
class Reference:
    """The ``[reference]`` of a scenario.

    Attributes
    ----------
    segments : tuple of segments (at least one), sorted by start time; the first starts at
        t ≤ 0.
    """

    segments: Annotated[tuple[Segment, ...], MinLen(1)]

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("segments: a reference needs at least one segment")
        starts = [s.start for s in self.segments]
        if starts != sorted(starts):
            raise ValueError(f"segments: start times must increase (got {starts})")
        if starts[0] > 0:
            raise ValueError(f"segments: the first segment must start at 0 (got {starts[0]})")

    def evaluate(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Reference position q_d (2,) m and velocity v_d (2,) m/s at time t."""
        active = self.segments[0]
        for seg in self.segments[1:]:
            if seg.start <= t:
                active = seg
            else:
                break
        return active.evaluate(t)

    def evaluate_many(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``evaluate`` at every time of ``t`` (K,): q_d (K, 2) m and v_d (K, 2) m/s.

        Same numbers as a loop of :meth:`evaluate`, one segment at a time (tested).
        """
        t = np.asarray(t, dtype=float).reshape(-1)
        starts = np.array([s.start for s in self.segments])
        # the active segment is the last one with start <= t (the first one before it starts)
        active = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, None)
        q = np.empty((t.size, 2))
        v = np.empty((t.size, 2))
        for k, seg in enumerate(self.segments):
            sel = active == k
            if sel.any():
                q[sel], v[sel] = seg.evaluate_many(t[sel])
        return q, v

    def final_position(self, duration: float) -> FloatArray:
        """q_d at the end of a run of the given duration (the goal of `final_goal_error_m`)."""
        return self.evaluate(duration)[0]
