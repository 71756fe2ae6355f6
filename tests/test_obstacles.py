"""Tests for obstacles as β-agents (seed paper eq. (6)-(8); Olfati-Saber 2006 §VII; NOTES.md 5).

Families: hand-computed projections on circles and wall segments (the scalar kernels
``circle_beta_agent`` / ``wall_beta_agent``), clearance signs and the circles-first order of
``obstacle_clearance``, properties of the β-agent velocity (tangent to the obstacle, the time
derivative of the projection), validation of :class:`Obstacles`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.io.config import ScenarioError, load_scenario
from avtflock.model.obstacles import (
    Obstacles,
    circle_beta_agent,
    circle_beta_velocity,
    inside_obstacles,
    obstacle_clearance,
    wall_beta_agent,
    wall_beta_velocity,
)

# Wall along the x axis from (0, 0) to (2, 0).
WALL = (0.0, 0.0, 2.0, 0.0)

coords = st.floats(min_value=-5.0, max_value=5.0)


def _circle_point(
    q: np.ndarray, centre: tuple[float, float] = (0.0, 0.0), radius: float = 1.0
) -> np.ndarray:
    """The β-agent q̂ on the circle: q + z outside; inside, the kernel returns z flipped
    (so that the repulsion pushes the robot out), hence q̂ = q − z there."""
    zx, zy, _, _, _ = circle_beta_agent(q[0], q[1], centre[0], centre[1], radius)
    inside = (q[0] - centre[0]) ** 2 + (q[1] - centre[1]) ** 2 < radius**2
    return q - np.array([zx, zy]) if inside else q + np.array([zx, zy])


def _wall_point(q: np.ndarray, wall: tuple[float, float, float, float] = WALL) -> np.ndarray:
    zx, zy, _ = wall_beta_agent(q[0], q[1], *wall)
    return q + np.array([zx, zy])


def _circle_velocity(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """β-agent velocity on the unit circle at the origin (a, μ from circle_beta_agent)."""
    _, _, ax, ay, mu = circle_beta_agent(q[0], q[1], 0.0, 0.0, 1.0)
    return np.array(circle_beta_velocity(p[0], p[1], ax, ay, mu))


def _wall_velocity(q: np.ndarray, p: np.ndarray, wall=WALL) -> np.ndarray:
    _, _, t = wall_beta_agent(q[0], q[1], *wall)
    return np.array(wall_beta_velocity(p[0], p[1], *wall, t))


# ---------------------------------------------------------------------------
# Projections
# ---------------------------------------------------------------------------


def test_projection_on_circle_hand_value() -> None:
    # μ = R/‖q − y‖ = 1/2 ⇒ q̂ = ½(2, 0) + ½(0, 0) = (1, 0); z = q̂ − q = (−1, 0)
    zx, zy, ax, ay, mu = circle_beta_agent(2.0, 0.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose([zx, zy], [-1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose([ax, ay], [1.0, 0.0], atol=1e-15)  # outward normal
    assert mu == pytest.approx(0.5, rel=1e-15)
    np.testing.assert_allclose(_circle_point(np.array([2.0, 0.0])), [1.0, 0.0], atol=1e-15)


def test_projection_on_offset_circle() -> None:
    # centre (1, 1), R = 2, robot (4, 5): ‖q − y‖ = 5, μ = 2/5
    # q̂ = 0.4(4, 5) + 0.6(1, 1) = (1.6 + 0.6, 2 + 0.6) = (2.2, 2.6); a = (3, 4)/5
    _, _, ax, ay, mu = circle_beta_agent(4.0, 5.0, 1.0, 1.0, 2.0)
    np.testing.assert_allclose(_circle_point(np.array([4.0, 5.0]), (1.0, 1.0), 2.0), [2.2, 2.6])
    np.testing.assert_allclose([ax, ay, mu], [0.6, 0.8, 0.4], rtol=1e-15)


def test_projection_from_inside_circle_lands_on_surface() -> None:
    # robot at (0, 0.5) inside the unit circle: μ = 2 ⇒ q̂ = 2(0, 0.5) − (0, 0) = (0, 1)
    np.testing.assert_allclose(_circle_point(np.array([0.0, 0.5])), [0.0, 1.0], atol=1e-15)
    # the returned z is q̂ − q = (0, 0.5) flipped: it points away from the surface, so that
    # φ_β < 0 along it pushes the robot out (+y)
    zx, zy, ax, ay, mu = circle_beta_agent(0.0, 0.5, 0.0, 0.0, 1.0)
    np.testing.assert_allclose([zx, zy], [0.0, -0.5], atol=1e-15)
    np.testing.assert_allclose([ax, ay, mu], [0.0, 1.0, 2.0], atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords)
def test_circle_projection_on_surface_and_on_ray(x: float, y: float) -> None:
    q = np.array([x, y]) + np.array([3.0, 0.0])  # keep away from the centre (−1, 0)
    centre = np.array([-1.0, 0.0])
    if np.linalg.norm(q - centre) < 1e-3:
        return
    p = _circle_point(q, (-1.0, 0.0), 1.5)
    assert np.linalg.norm(p - centre) == pytest.approx(1.5, rel=1e-9)
    # q̂ − y is parallel to q − y with the same direction (closest point of the circle)
    a, b = p - centre, q - centre
    assert abs(a[0] * b[1] - a[1] * b[0]) < 1e-9 * np.linalg.norm(b) * 1.5
    assert a @ b > 0


@pytest.mark.parametrize(
    ("robot", "expected", "t"),
    [
        ((1.0, 1.0), (1.0, 0.0), 0.5),  # interior: foot of the perpendicular
        ((0.5, -3.0), (0.5, 0.0), 0.25),  # interior, other side
        ((3.0, 1.0), (2.0, 0.0), 1.5),  # beyond the end: clamped to (2, 0)
        ((-1.0, -1.0), (0.0, 0.0), -0.5),  # before the start: clamped to (0, 0)
        ((1.5, 0.0), (1.5, 0.0), 0.75),  # on the wall
    ],
)
def test_projection_on_wall(
    robot: tuple[float, float], expected: tuple[float, float], t: float
) -> None:
    _, _, t_out = wall_beta_agent(robot[0], robot[1], *WALL)
    assert t_out == pytest.approx(t, rel=1e-15)  # unclamped projection parameter
    np.testing.assert_allclose(_wall_point(np.array(robot)), expected, atol=1e-15)


def test_projection_on_slanted_wall() -> None:
    # wall (0, 0)–(2, 2), robot (2, 0): t = ((2, 0)·(2, 2))/8 = 0.5 ⇒ q̂ = (1, 1)
    wall = (0.0, 0.0, 2.0, 2.0)
    np.testing.assert_allclose(_wall_point(np.array([2.0, 0.0]), wall), [1.0, 1.0])
    assert wall_beta_agent(2.0, 0.0, *wall)[2] == 0.5


def test_projection_mixed_circles_and_walls() -> None:
    obs = Obstacles.from_arrays(
        circle_centers=[[0.0, 0.0], [10.0, 0.0]],
        circle_radii=[1.0, 2.0],
        wall_starts=[[0.0, 5.0]],
        wall_ends=[[4.0, 5.0]],
    )
    assert obs.count == 3
    wall = (0.0, 5.0, 4.0, 5.0)
    # robot (3, 0): circle 0 → (1, 0); circle 1 (centre (10,0), R 2) → (8, 0); wall → (3, 5)
    q0 = np.array([3.0, 0.0])
    np.testing.assert_allclose(_circle_point(q0), [1.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(_circle_point(q0, (10.0, 0.0), 2.0), [8.0, 0.0], atol=1e-14)
    np.testing.assert_allclose(_wall_point(q0, wall), [3.0, 5.0], atol=1e-14)
    # robot (6, 3) / circle 1: q − y = (−4, 3), ‖·‖ = 5 ⇒ y + 2·(−0.8, 0.6) = (8.4, 1.2);
    # wall → (4, 5)
    q1 = np.array([6.0, 3.0])
    np.testing.assert_allclose(_circle_point(q1, (10.0, 0.0), 2.0), [8.4, 1.2], atol=1e-14)
    np.testing.assert_allclose(_wall_point(q1, wall), [4.0, 5.0], atol=1e-14)
    # obstacle_clearance orders circles first, then walls:
    # robot 0: ‖(3, 0)‖ − 1 = 2, 7 − 2 = 5, wall 5; robot 1: √45 − 1, 5 − 2 = 3, ‖(2, 2)‖ = √8
    np.testing.assert_allclose(
        obstacle_clearance(obs, np.array([q0, q1])),
        [[2.0, 5.0, 5.0], [math.sqrt(45.0) - 1.0, 3.0, math.sqrt(8.0)]],
        atol=1e-14,
    )


def test_no_obstacles_gives_empty_arrays() -> None:
    obs = Obstacles()
    q = np.array([[1.0, 2.0], [3.0, 4.0]])
    assert obs.count == 0
    assert obstacle_clearance(obs, q).shape == (2, 0)
    assert inside_obstacles(obs, q).shape == (2, 0)


# ---------------------------------------------------------------------------
# Clearance, inside
# ---------------------------------------------------------------------------


def test_clearance_signs_and_values() -> None:
    obs = Obstacles.from_arrays(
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


def test_inside_obstacles_circles_only() -> None:
    obs = Obstacles.from_arrays(
        circle_centers=[[0.0, 0.0], [5.0, 0.0]],
        circle_radii=[1.0, 0.5],
        wall_starts=[[-2.0, 0.0]],
        wall_ends=[[2.0, 0.0]],
    )
    q = np.array([[0.0, 0.5], [5.2, 0.0], [1.5, 0.0], [0.0, 0.0]])
    # (0, 0.5) inside circle 0; (5.2, 0) inside circle 1; (1.5, 0) in neither (on the wall:
    # walls have no inside); the centre (0, 0) of circle 0 is inside it
    np.testing.assert_array_equal(
        inside_obstacles(obs, q),
        [[True, False, False], [False, True, False], [False, False, False], [True, False, False]],
    )
    # consistent with the sign of the clearance
    np.testing.assert_array_equal(
        inside_obstacles(obs, q)[:, :2], obstacle_clearance(obs, q)[:, :2] < 0
    )


# ---------------------------------------------------------------------------
# β-agent velocities
# ---------------------------------------------------------------------------


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords, vx=coords, vy=coords)
def test_circle_velocity_projection_is_tangent(x: float, y: float, vx: float, vy: float) -> None:
    q = np.array([x, y])
    if np.linalg.norm(q) < 1e-3:
        return
    p = _circle_velocity(q, np.array([vx, vy]))
    normal = q / np.linalg.norm(q)
    assert abs(p @ normal) <= 1e-9 * (1.0 + abs(vx) + abs(vy)) / min(1.0, np.linalg.norm(q))
    # p̂ = μ (I − aaᵀ) p: its length is μ × the tangential part of p
    tangential = np.array([vx, vy]) - (np.array([vx, vy]) @ normal) * normal
    mu = 1.0 / np.linalg.norm(q)
    np.testing.assert_allclose(p, mu * tangential, rtol=1e-9, atol=1e-12)


def test_circle_velocity_zero_for_motion_straight_at_circle() -> None:
    # robot at (3, 0) driving towards the centre, or at (0, −2) driving straight away
    np.testing.assert_allclose(
        _circle_velocity(np.array([3.0, 0.0]), np.array([-1.0, 0.0])), 0.0, atol=1e-15
    )
    np.testing.assert_allclose(
        _circle_velocity(np.array([0.0, -2.0]), np.array([0.0, -2.0])), 0.0, atol=1e-15
    )


def test_circle_velocity_hand_value() -> None:
    # robot (2, 0), velocity (0, 1) tangent: μ = 1/2 ⇒ p̂ = (0, 0.5)
    np.testing.assert_allclose(
        _circle_velocity(np.array([2.0, 0.0]), np.array([0.0, 1.0])), [0.0, 0.5], atol=1e-15
    )
    # the formula with a, μ given directly: μ(p − (a·p)a), a = (0.6, 0.8), μ = 2, p = (1, 0)
    # ⇒ 2·((1, 0) − 0.6·(0.6, 0.8)) = 2·(0.64, −0.48) = (1.28, −0.96)
    np.testing.assert_allclose(
        circle_beta_velocity(1.0, 0.0, 0.6, 0.8, 2.0), [1.28, -0.96], rtol=1e-14
    )


def test_wall_velocity_projection_is_tangent() -> None:
    wall = (0.0, 0.0, 2.0, 2.0)
    out = np.array(
        [
            _wall_velocity(np.array([2.0, 0.0]), np.array([3.0, 1.0]), wall),
            _wall_velocity(np.array([5.0, -1.0]), np.array([1.0, -1.0]), wall),
        ]
    )
    normal = np.array([1.0, -1.0]) / math.sqrt(2.0)
    np.testing.assert_allclose(out @ normal, 0.0, atol=1e-15)
    # (3, 1)·t with t = (1, 1)/√2 is 4/√2 ⇒ p̂ = 4/√2·t = (2, 2); (1, −1) ⊥ t ⇒ 0
    np.testing.assert_allclose(out, [[2.0, 2.0], [0.0, 0.0]], atol=1e-15)


def _fd_circle_velocity(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d q̂/dt along q̇ = p by central differences: the β-agent's velocity by definition."""
    h = 1e-6
    return (_circle_point(q + h * p) - _circle_point(q - h * p)) / (2 * h)


def _fd_wall_velocity(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    h = 1e-6
    return (_wall_point(q + h * p) - _wall_point(q - h * p)) / (2 * h)


@settings(max_examples=100, deadline=None)
@given(x=coords, y=coords, vx=coords, vy=coords)
def test_circle_velocity_is_derivative_of_projection(
    x: float, y: float, vx: float, vy: float
) -> None:
    q = np.array([x, y])
    if np.linalg.norm(q) < 0.1:
        return
    p = np.array([vx, vy])
    np.testing.assert_allclose(_circle_velocity(q, p), _fd_circle_velocity(q, p), atol=1e-5)


def test_wall_velocity_is_derivative_of_projection_in_interior() -> None:
    # feet of the perpendicular inside the segment
    for q, p in (([1.0, 1.0], [0.3, -0.7]), ([0.5, -2.0], [-1.0, 2.0])):
        q, p = np.array(q), np.array(p)
        np.testing.assert_allclose(_wall_velocity(q, p), _fd_wall_velocity(q, p), atol=1e-8)


def test_wall_velocity_zero_where_projection_is_clamped() -> None:
    q = np.array([3.0, 1.0])
    p = np.array([1.0, 0.0])
    np.testing.assert_allclose(_fd_wall_velocity(q, p), 0.0, atol=1e-12)
    np.testing.assert_allclose(_wall_velocity(q, p), 0.0, atol=1e-12)


# ---------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("radius", [0.0, -1.0])
def test_nonpositive_radius_is_refused_at_load(radius: float) -> None:
    circles = [{"center": [0.0, 0.0], "radius": radius}]
    with pytest.raises(ScenarioError, match=r"^obstacles\.circles\.0\.radius: Input should be"):
        load_scenario("paper", {"obstacles.circles": circles})


def test_zero_length_wall_raises() -> None:
    with pytest.raises(ValueError):
        Obstacles.from_arrays(wall_starts=[[1.0, 1.0]], wall_ends=[[1.0, 1.0]])
    with pytest.raises(ScenarioError, match=r"^obstacles\.walls\.0\.end: a wall needs two"):
        load_scenario("paper", {"obstacles.walls": [{"start": [1, 1], "end": [1, 1]}]})


def test_mismatched_lengths_raise() -> None:
    with pytest.raises(ValueError):
        Obstacles.from_arrays(circle_centers=[[0.0, 0.0], [1.0, 1.0]], circle_radii=[1.0])
    with pytest.raises(ValueError):
        Obstacles.from_arrays(wall_starts=[[0.0, 0.0], [1.0, 0.0]], wall_ends=[[1.0, 1.0]])


def test_arrays_are_read_only() -> None:
    obs = Obstacles.from_arrays(circle_centers=[[0.0, 0.0]], circle_radii=[1.0])
    with pytest.raises(ValueError):
        obs.circle_radii[0] = 2.0
