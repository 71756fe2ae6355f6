"""Tests for obstacles as β-agents (seed paper eq. (6)-(8); Olfati-Saber 2006 §VII; NOTES.md 5).

Families: hand-computed projections on circles and wall segments, clearance signs, properties of
the β-agent velocity (tangent to the obstacle), validation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.model.obstacles import (
    Obstacles,
    obstacle_clearance,
    project_on_obstacles,
    project_velocity_on_obstacles,
)

UNIT_CIRCLE = Obstacles(circle_centers=[[0.0, 0.0]], circle_radii=[1.0])
# Wall along the x axis from (0, 0) to (2, 0).
WALL = Obstacles(wall_starts=[[0.0, 0.0]], wall_ends=[[2.0, 0.0]])

coords = st.floats(min_value=-5.0, max_value=5.0)


# ---------------------------------------------------------------------------
# Projections
# ---------------------------------------------------------------------------


def test_projection_on_circle_hand_value() -> None:
    # μ = R/‖q − y‖ = 1/2 ⇒ q̂ = ½(2, 0) + ½(0, 0) = (1, 0)
    out = project_on_obstacles(UNIT_CIRCLE, np.array([[2.0, 0.0]]))
    assert out.shape == (1, 1, 2)
    np.testing.assert_allclose(out[0, 0], [1.0, 0.0], atol=1e-15)


def test_projection_on_offset_circle() -> None:
    # centre (1, 1), R = 2, robot (4, 5): ‖q − y‖ = 5, μ = 2/5
    # q̂ = 0.4(4, 5) + 0.6(1, 1) = (1.6 + 0.6, 2 + 0.6) = (2.2, 2.6)
    obs = Obstacles(circle_centers=[[1.0, 1.0]], circle_radii=[2.0])
    np.testing.assert_allclose(project_on_obstacles(obs, np.array([[4.0, 5.0]]))[0, 0], [2.2, 2.6])


def test_projection_from_inside_circle_lands_on_surface() -> None:
    # robot at (0, 0.5) inside the unit circle: μ = 2 ⇒ q̂ = 2(0, 0.5) − (0, 0) = (0, 1)
    out = project_on_obstacles(UNIT_CIRCLE, np.array([[0.0, 0.5]]))
    np.testing.assert_allclose(out[0, 0], [0.0, 1.0], atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords)
def test_circle_projection_on_surface_and_on_ray(x: float, y: float) -> None:
    q = np.array([x, y]) + np.array([3.0, 0.0])  # keep away from the centre (−1, 0)
    obs = Obstacles(circle_centers=[[-1.0, 0.0]], circle_radii=[1.5])
    centre = np.array([-1.0, 0.0])
    if np.linalg.norm(q - centre) < 1e-3:
        return
    p = project_on_obstacles(obs, q[None, :])[0, 0]
    assert np.linalg.norm(p - centre) == pytest.approx(1.5, rel=1e-9)
    # q̂ − y is parallel to q − y with the same direction (closest point of the circle)
    a, b = p - centre, q - centre
    assert abs(a[0] * b[1] - a[1] * b[0]) < 1e-9 * np.linalg.norm(b) * 1.5
    assert a @ b > 0


@pytest.mark.parametrize(
    ("robot", "expected"),
    [
        ((1.0, 1.0), (1.0, 0.0)),  # interior: foot of the perpendicular
        ((0.5, -3.0), (0.5, 0.0)),  # interior, other side
        ((3.0, 1.0), (2.0, 0.0)),  # beyond the end: clamped to (2, 0)
        ((-1.0, -1.0), (0.0, 0.0)),  # before the start: clamped to (0, 0)
        ((1.5, 0.0), (1.5, 0.0)),  # on the wall
    ],
)
def test_projection_on_wall(robot: tuple[float, float], expected: tuple[float, float]) -> None:
    out = project_on_obstacles(WALL, np.array([robot]))
    assert out.shape == (1, 1, 2)
    np.testing.assert_allclose(out[0, 0], expected, atol=1e-15)


def test_projection_on_slanted_wall() -> None:
    # wall (0, 0)–(2, 2), robot (2, 0): t = ((2, 0)·(2, 2))/8 = 0.5 ⇒ q̂ = (1, 1)
    obs = Obstacles(wall_starts=[[0.0, 0.0]], wall_ends=[[2.0, 2.0]])
    np.testing.assert_allclose(project_on_obstacles(obs, np.array([[2.0, 0.0]]))[0, 0], [1.0, 1.0])


def test_projection_mixed_circles_first_then_walls() -> None:
    obs = Obstacles(
        circle_centers=[[0.0, 0.0], [10.0, 0.0]],
        circle_radii=[1.0, 2.0],
        wall_starts=[[0.0, 5.0]],
        wall_ends=[[4.0, 5.0]],
    )
    assert obs.count == 3
    q = np.array([[3.0, 0.0], [6.0, 3.0]])
    out = project_on_obstacles(obs, q)
    assert out.shape == (2, 3, 2)
    # robot 0: circle 0 → (1, 0); circle 1 (centre (10,0), R 2) → (8, 0); wall → (3, 5)
    np.testing.assert_allclose(out[0], [[1.0, 0.0], [8.0, 0.0], [3.0, 5.0]], atol=1e-14)
    # robot 1 / circle 1: q − y = (−4, 3), ‖·‖ = 5 ⇒ y + 2·(−0.8, 0.6) = (8.4, 1.2); wall → (4, 5)
    np.testing.assert_allclose(out[1, 1:], [[8.4, 1.2], [4.0, 5.0]], atol=1e-14)


def test_no_obstacles_gives_empty_arrays() -> None:
    obs = Obstacles()
    q = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert obs.count == 0
    assert project_on_obstacles(obs, q).shape == (2, 0, 2)
    assert project_velocity_on_obstacles(obs, q, q).shape == (2, 0, 2)
    assert obstacle_clearance(obs, q).shape == (2, 0)


# ---------------------------------------------------------------------------
# Clearance
# ---------------------------------------------------------------------------


def test_clearance_signs_and_values() -> None:
    obs = Obstacles(
        circle_centers=[[0.0, 0.0]],
        circle_radii=[1.0],
        wall_starts=[[0.0, 0.0]],
        wall_ends=[[2.0, 0.0]],
    )
    q = np.array([[2.0, 0.0], [0.0, 0.5], [0.6, 0.8], [3.0, 4.0]])
    out = obstacle_clearance(obs, q)
    assert out.shape == (4, 2)
    # circle: ‖q‖ − 1 = 1, −0.5 (inside), 0 (on surface), 4
    np.testing.assert_allclose(out[:, 0], [1.0, -0.5, 0.0, 4.0], atol=1e-15)
    # wall: 0 (on it), 0.5, 0.8, and to end point (2, 0): √(1 + 16) = √17
    np.testing.assert_allclose(out[:, 1], [0.0, 0.5, 0.8, math.sqrt(17.0)], atol=1e-15)
    assert np.all(out[:, 1] >= 0.0)


# ---------------------------------------------------------------------------
# β-agent velocities
# ---------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords, vx=coords, vy=coords)
def test_circle_velocity_projection_is_tangent(x: float, y: float, vx: float, vy: float) -> None:
    q = np.array([[x, y]])
    if np.linalg.norm(q) < 1e-3:
        return
    p = project_velocity_on_obstacles(UNIT_CIRCLE, q, np.array([[vx, vy]]))[0, 0]
    normal = q[0] / np.linalg.norm(q[0])
    assert abs(p @ normal) <= 1e-9 * (1.0 + abs(vx) + abs(vy)) / min(1.0, np.linalg.norm(q))
    # p̂ = μ (I − aaᵀ) p: its length is μ × the tangential part of p
    tangential = np.array([vx, vy]) - (np.array([vx, vy]) @ normal) * normal
    mu = 1.0 / np.linalg.norm(q[0])
    np.testing.assert_allclose(p, mu * tangential, rtol=1e-9, atol=1e-12)


def test_circle_velocity_zero_for_motion_straight_at_circle() -> None:
    # robot at (3, 0) driving towards the centre (−1, 0), or straight away (2, 0)
    q = np.array([[3.0, 0.0], [0.0, -2.0]])
    p = np.array([[-1.0, 0.0], [0.0, -2.0]])
    out = project_velocity_on_obstacles(UNIT_CIRCLE, q, p)
    np.testing.assert_allclose(out[:, 0], 0.0, atol=1e-15)


def test_circle_velocity_hand_value() -> None:
    # robot (2, 0), velocity (0, 1) tangent: μ = 1/2 ⇒ p̂ = (0, 0.5)
    out = project_velocity_on_obstacles(UNIT_CIRCLE, np.array([[2.0, 0.0]]), np.array([[0.0, 1.0]]))
    np.testing.assert_allclose(out[0, 0], [0.0, 0.5], atol=1e-15)


def test_wall_velocity_projection_is_tangent() -> None:
    obs = Obstacles(wall_starts=[[0.0, 0.0]], wall_ends=[[2.0, 2.0]])
    q = np.array([[2.0, 0.0], [5.0, -1.0]])
    p = np.array([[3.0, 1.0], [1.0, -1.0]])
    out = project_velocity_on_obstacles(obs, q, p)[:, 0]
    normal = np.array([1.0, -1.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(out @ normal, 0.0, atol=1e-15)
    # (3, 1)·t with t = (1, 1)/√2 is 4/√2 ⇒ p̂ = 4/√2·t = (2, 2); (1, −1) ⊥ t ⇒ 0
    np.testing.assert_allclose(out, [[2.0, 2.0], [0.0, 0.0]], atol=1e-15)


def _fd_projection_velocity(obs: Obstacles, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d q̂/dt along q̇ = p by central differences: the β-agent's velocity by definition."""
    h = 1e-6
    return (project_on_obstacles(obs, q + h * p) - project_on_obstacles(obs, q - h * p)) / (2 * h)


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords, vx=coords, vy=coords)
def test_circle_velocity_is_derivative_of_projection(
    x: float, y: float, vx: float, vy: float
) -> None:
    q = np.array([[x, y]])
    if np.linalg.norm(q) < 0.1:
        return
    p = np.array([[vx, vy]])
    np.testing.assert_allclose(
        project_velocity_on_obstacles(UNIT_CIRCLE, q, p),
        _fd_projection_velocity(UNIT_CIRCLE, q, p),
        atol=1e-5,
    )


def test_wall_velocity_is_derivative_of_projection_in_interior() -> None:
    q = np.array([[1.0, 1.0], [0.5, -2.0]])  # feet of the perpendicular inside the segment
    p = np.array([[0.3, -0.7], [-1.0, 2.0]])
    np.testing.assert_allclose(
        project_velocity_on_obstacles(WALL, q, p), _fd_projection_velocity(WALL, q, p), atol=1e-8
    )


def test_wall_velocity_zero_where_projection_is_clamped() -> None:
    q = np.array([[3.0, 1.0]])
    p = np.array([[1.0, 0.0]])
    np.testing.assert_allclose(_fd_projection_velocity(WALL, q, p), 0.0, atol=1e-12)
    np.testing.assert_allclose(project_velocity_on_obstacles(WALL, q, p), 0.0, atol=1e-12)


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [0.0, -1.0])
def test_nonpositive_radius_raises(radius: float) -> None:
    with pytest.raises(ValueError):
        Obstacles(circle_centers=[[0.0, 0.0]], circle_radii=[radius])


def test_zero_length_wall_raises() -> None:
    with pytest.raises(ValueError):
        Obstacles(wall_starts=[[1.0, 1.0]], wall_ends=[[1.0, 1.0]])


def test_mismatched_lengths_raise() -> None:
    with pytest.raises(ValueError):
        Obstacles(circle_centers=[[0.0, 0.0], [1.0, 1.0]], circle_radii=[1.0])
    with pytest.raises(ValueError):
        Obstacles(wall_starts=[[0.0, 0.0], [1.0, 0.0]], wall_ends=[[1.0, 1.0]])


def test_arrays_are_read_only() -> None:
    obs = Obstacles(circle_centers=[[0.0, 0.0]], circle_radii=[1.0])
    with pytest.raises(ValueError):
        obs.circle_radii[0] = 2.0
