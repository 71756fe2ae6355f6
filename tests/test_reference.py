"""Tests for the reference trajectory q_d(t), v_d(t) (seed paper eq. (12), (21), §5.1).

Families: hand values of circle / point / waypoint segments, segment switching (the paper's goal
switch at t = 850 s), a velocity == time derivative property, validation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.model.reference import CircleSegment, PointSegment, Reference, WaypointSegment

# Paper §5.1: circle of radius 4 m. Period 100 s is our choice (not given in the paper).
R, PERIOD = 4.0, 100.0
W = 2.0 * math.pi / PERIOD  # ω = 2π/100 ≈ 0.0628 rad/s, |v| = Rω ≈ 0.2513 m/s


# ---------------------------------------------------------------------------
# Circle
# ---------------------------------------------------------------------------


def test_circle_at_start() -> None:
    seg = CircleSegment(start=0.0, center=(1.0, -2.0), radius=R, period=PERIOD)
    q, v = seg.evaluate(0.0)
    # φ = 0: q = (1 + 4, −2), v = Rω(−sin 0, cos 0) = (0, Rω)
    np.testing.assert_allclose(q, [5.0, -2.0], atol=1e-15)
    np.testing.assert_allclose(v, [0.0, R * W], atol=1e-15)


def test_circle_at_quarter_period() -> None:
    seg = CircleSegment(start=10.0, center=(0.0, 0.0), radius=R, period=PERIOD)
    q, v = seg.evaluate(10.0 + PERIOD / 4)
    # φ = π/2: q = (0, 4), v = Rω(−1, 0), speed Rω = 4·2π/100 ≈ 0.251327
    np.testing.assert_allclose(q, [0.0, R], atol=1e-12)
    np.testing.assert_allclose(v, [-R * W, 0.0], atol=1e-12)
    assert np.linalg.norm(v) == pytest.approx(0.251327, abs=1e-6)
    # velocity tangent: ⟂ to q − c
    assert q @ v == pytest.approx(0.0, abs=1e-12)


def test_circle_clockwise_with_negative_period() -> None:
    seg = CircleSegment(start=0.0, center=(0.0, 0.0), radius=R, period=-PERIOD)
    q, v = seg.evaluate(PERIOD / 4)
    # φ = −π/2: q = (0, −4); moving clockwise at the bottom means moving in −x: v = (−Rω, 0)
    np.testing.assert_allclose(q, [0.0, -R], atol=1e-12)
    np.testing.assert_allclose(v, [-R * W, 0.0], atol=1e-12)
    # angular momentum (q × v) is negative for clockwise motion
    assert q[0] * v[1] - q[1] * v[0] < 0


def test_circle_phase() -> None:
    seg = CircleSegment(start=0.0, center=(0.0, 0.0), radius=2.0, period=8.0, phase=math.pi)
    q, v = seg.evaluate(2.0)
    # φ = π + 2π·2/8 = 3π/2: q = (0, −2), v = 2·(π/4)·(−sin, cos)(3π/2) = (π/2, 0)
    np.testing.assert_allclose(q, [0.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(v, [math.pi / 2, 0.0], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(t=st.floats(min_value=0.0, max_value=500.0), period=st.sampled_from([37.0, -53.0, 100.0]))
def test_circle_velocity_is_time_derivative(t: float, period: float) -> None:
    seg = CircleSegment(start=3.0, center=(1.0, 2.0), radius=R, period=period, phase=0.3)
    h = 1e-5
    fd = (seg.evaluate(t + h)[0] - seg.evaluate(t - h)[0]) / (2 * h)
    np.testing.assert_allclose(seg.evaluate(t)[1], fd, atol=1e-7)
    assert np.linalg.norm(seg.evaluate(t)[0] - [1.0, 2.0]) == pytest.approx(R)


# ---------------------------------------------------------------------------
# Point and waypoints
# ---------------------------------------------------------------------------


def test_point_segment() -> None:
    seg = PointSegment(start=850.0, position=(-4.0, 4.0))
    for t in (850.0, 900.0, 1e6):
        q, v = seg.evaluate(t)
        np.testing.assert_array_equal(q, [-4.0, 4.0])
        np.testing.assert_array_equal(v, [0.0, 0.0])


WAYPOINTS = WaypointSegment(start=2.0, points=((0.0, 0.0), (3.0, 0.0), (3.0, 4.0)), speed=1.0)


@pytest.mark.parametrize(
    ("t", "q_expected", "v_expected"),
    [
        (2.0, (0.0, 0.0), (1.0, 0.0)),  # s = 0: first point, first leg direction
        (3.5, (1.5, 0.0), (1.0, 0.0)),  # s = 1.5 on leg 1 (length 3)
        (5.0, (3.0, 0.0), (0.0, 1.0)),  # s = 3: the corner, now on leg 2
        (7.0, (3.0, 2.0), (0.0, 1.0)),  # s = 5 = 3 + 2 on leg 2 (length 4)
        (9.0, (3.0, 4.0), (0.0, 0.0)),  # s = 7 = total length: hold the last point
        (100.0, (3.0, 4.0), (0.0, 0.0)),  # long after: still holding
    ],
)
def test_waypoints_constant_speed(
    t: float, q_expected: tuple[float, float], v_expected: tuple[float, float]
) -> None:
    q, v = WAYPOINTS.evaluate(t)
    np.testing.assert_allclose(q, q_expected, atol=1e-12)
    np.testing.assert_allclose(v, v_expected, atol=1e-12)


def test_waypoints_speed_scales_time() -> None:
    seg = WaypointSegment(start=0.0, points=((0.0, 0.0), (0.0, -10.0)), speed=2.5)
    q, v = seg.evaluate(2.0)
    # s = 2.5·2 = 5 ⇒ (0, −5), v = 2.5·(0, −1)
    np.testing.assert_allclose(q, [0.0, -5.0])
    np.testing.assert_allclose(v, [0.0, -2.5])


def test_waypoints_single_point_holds() -> None:
    seg = WaypointSegment(start=0.0, points=((1.0, 2.0),), speed=1.0)
    q, v = seg.evaluate(5.0)
    np.testing.assert_array_equal(q, [1.0, 2.0])
    np.testing.assert_array_equal(v, [0.0, 0.0])


def test_waypoints_returned_point_is_a_copy() -> None:
    q, _ = WAYPOINTS.evaluate(100.0)
    q[0] = 99.0
    np.testing.assert_array_equal(WAYPOINTS.evaluate(100.0)[0], [3.0, 4.0])


def test_waypoints_before_start_hold_first_point() -> None:
    q, v = WAYPOINTS.evaluate(1.0)  # one second before start = 2 s
    np.testing.assert_allclose(q, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(v, [0.0, 0.0], atol=1e-12)


# ---------------------------------------------------------------------------
# Reference: segment switching and validation
# ---------------------------------------------------------------------------


def _paper_reference() -> Reference:
    # §5.1: circle of radius 4 m, then the fixed goal (−4, 4) m from t = 850 s
    return Reference(
        segments=(
            CircleSegment(start=0.0, center=(0.0, 0.0), radius=R, period=PERIOD),
            PointSegment(start=850.0, position=(-4.0, 4.0)),
        )
    )


def test_goal_switch_at_850_s() -> None:
    ref = _paper_reference()
    # just before: still on the circle, at φ = 2π·849.9/100 = 2π·8.499 (moving)
    q_before, v_before = ref.evaluate(849.9)
    assert np.linalg.norm(q_before) == pytest.approx(R)
    assert np.linalg.norm(v_before) == pytest.approx(R * W)
    # at exactly 850 s the goal segment is active (start ≤ t)
    q_at, v_at = ref.evaluate(850.0)
    np.testing.assert_array_equal(q_at, [-4.0, 4.0])
    np.testing.assert_array_equal(v_at, [0.0, 0.0])
    np.testing.assert_array_equal(ref.final_position(1200.0), [-4.0, 4.0])


def test_circle_segment_before_switch_matches_segment() -> None:
    ref = _paper_reference()
    circle = ref.segments[0]
    for t in (0.0, 25.0, 412.3):
        np.testing.assert_allclose(ref.evaluate(t)[0], circle.evaluate(t)[0])
    # t = 25 = quarter period: (0, 4)
    np.testing.assert_allclose(ref.evaluate(25.0)[0], [0.0, R], atol=1e-12)


def test_three_segments_switch_in_order() -> None:
    ref = Reference(
        segments=(
            PointSegment(start=0.0, position=(1.0, 1.0)),
            PointSegment(start=10.0, position=(2.0, 2.0)),
            WaypointSegment(start=20.0, points=((2.0, 2.0), (2.0, 12.0)), speed=0.5),
        )
    )
    np.testing.assert_array_equal(ref.evaluate(9.999)[0], [1.0, 1.0])
    np.testing.assert_array_equal(ref.evaluate(10.0)[0], [2.0, 2.0])
    # t = 24: waypoint segment active for 4 s at 0.5 m/s ⇒ s = 2 ⇒ (2, 4)
    np.testing.assert_allclose(ref.evaluate(24.0)[0], [2.0, 4.0])
    np.testing.assert_allclose(ref.evaluate(24.0)[1], [0.0, 0.5])


def test_unsorted_segments_raise() -> None:
    with pytest.raises(ValueError):
        Reference(
            segments=(
                PointSegment(start=850.0, position=(-4.0, 4.0)),
                CircleSegment(start=0.0, center=(0.0, 0.0), radius=R, period=PERIOD),
            )
        )


def test_first_segment_starting_after_zero_raises() -> None:
    with pytest.raises(ValueError):
        Reference(segments=(WAYPOINTS,))  # WAYPOINTS starts at t = 2 s


def test_empty_reference_raises() -> None:
    with pytest.raises(ValueError):
        Reference(segments=())


@pytest.mark.parametrize(
    "segments",
    [
        (
            CircleSegment(start=0.0, center=(1.0, -1.0), radius=4.0, period=400.0, phase=0.3),
            PointSegment(start=850.0, position=(-4.0, 4.0)),
        ),
        (
            WaypointSegment(start=0.0, points=((0.0, 0.0), (3.0, 0.0), (3.0, 4.0)), speed=0.5),
            CircleSegment(start=20.0, center=(0.0, 0.0), radius=2.0, period=-50.0),
            WaypointSegment(start=40.0, points=((5.0, 5.0),), speed=1.0),
        ),
    ],
)
def test_evaluate_many_equals_loop(segments) -> None:
    ref = Reference(segments=segments)
    t = np.concatenate([np.linspace(-5.0, 1000.0, 2001), [0.0, 20.0, 40.0, 850.0, 14.0]])
    q, v = ref.evaluate_many(t)
    for k, tk in enumerate(t):
        qk, vk = ref.evaluate(float(tk))
        np.testing.assert_allclose(q[k], qk, rtol=0, atol=1e-12)
        np.testing.assert_allclose(v[k], vk, rtol=0, atol=1e-12)
