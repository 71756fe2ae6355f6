"""Tests for the unicycle and its offset point (seed paper §4.1, eq. (13)-(17)).

Families: hand values (offset point, kinematics), property (Λ(θ)Λ⁻¹(θ)u = u), saturation,
convergence order of Euler and RK4 on an exact circle, parameter validation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.model.unicycle import (
    UnicycleParams,
    integrate_pose,
    inverse_offset_map,
    offset_point,
    offset_velocity,
    saturate_inputs,
    unicycle_rhs,
)

# ---------------------------------------------------------------------------
# Offset point and kinematics
# ---------------------------------------------------------------------------


def test_offset_point_hand_values() -> None:
    poses = np.array(
        [
            [0.0, 0.0, 0.0],  # (0 + 0.01·1, 0 + 0.01·0) = (0.01, 0)
            [1.0, 2.0, math.pi / 2],  # (1 + 0.01·0, 2 + 0.01·1) = (1, 2.01)
            [-1.0, 0.5, math.pi],  # (−1 − 0.01, 0.5) = (−1.01, 0.5)
            [0.0, 0.0, math.pi / 4],  # 0.01·(√2/2, √2/2)
        ]
    )
    expected = np.array(
        [
            [0.01, 0.0],
            [1.0, 2.01],
            [-1.01, 0.5],
            [0.01 * math.sqrt(2) / 2, 0.01 * math.sqrt(2) / 2],
        ]
    )
    out = offset_point(poses, 0.01)
    assert out.shape == (4, 2)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)
    # the input pose is not modified
    assert poses[0, 0] == 0.0


def test_offset_point_negative_offset_is_behind() -> None:
    # l = −0.5, θ = 0: the point is 0.5 m behind the axle
    np.testing.assert_allclose(offset_point(np.array([[2.0, 3.0, 0.0]]), -0.5), [[1.5, 3.0]])


def test_unicycle_rhs_hand_values() -> None:
    pose = np.array([[5.0, -1.0, math.pi / 2], [0.0, 0.0, math.pi / 3]])
    inputs = np.array([[2.0, -0.3], [1.0, 0.7]])
    # θ = π/2: [2·0, 2·1, −0.3]; θ = π/3: [cos π/3, sin π/3, 0.7] = [0.5, √3/2, 0.7]
    expected = np.array([[0.0, 2.0, -0.3], [0.5, math.sqrt(3) / 2, 0.7]])
    np.testing.assert_allclose(unicycle_rhs(pose, inputs), expected, atol=1e-15)


def test_offset_velocity_hand_value() -> None:
    # θ = 0, v = 1, ω = 2, l = 0.1: Λ(0) = [[1, 0], [0, 0.1]] ⇒ q̇_l = (1, 0.2)
    out = offset_velocity(np.array([0.0]), np.array([[1.0, 2.0]]), 0.1)
    np.testing.assert_allclose(out, [[1.0, 0.2]])


def test_offset_velocity_is_derivative_of_offset_point() -> None:
    # d/dt q_l along eq. (13) == Λ(θ)[v, ω] (eq. (15)), by central differences in time
    pose = np.array([[0.3, -0.2, 0.9], [1.0, 1.0, -2.5]])
    inputs = np.array([[0.7, 1.3], [-0.4, 0.2]])
    dt = 1e-6
    forward = integrate_pose(pose, inputs, dt, "rk4")
    backward = integrate_pose(pose, inputs, -dt, "rk4")
    fd = (offset_point(forward, 0.2) - offset_point(backward, 0.2)) / (2 * dt)
    np.testing.assert_allclose(offset_velocity(pose[:, 2], inputs, 0.2), fd, atol=1e-8)


def test_inverse_offset_map_hand_value() -> None:
    # θ = π/2, u = (1, 0), l = 0.01: v = cos·1 + sin·0 = 0, ω = (cos·0 − sin·1)/0.01 = −100
    out = inverse_offset_map(np.array([math.pi / 2]), np.array([[1.0, 0.0]]), 0.01)
    np.testing.assert_allclose(out, [[0.0, -100.0]], atol=1e-12)


angles = st.floats(min_value=-10.0, max_value=10.0)
speeds = st.floats(min_value=-5.0, max_value=5.0)
offsets = st.one_of(st.floats(min_value=0.001, max_value=2.0), st.floats(-2.0, -0.001))


@settings(max_examples=200, deadline=None)
@given(theta=angles, ux=speeds, uy=speeds, offset=offsets)
def test_lambda_inverse_round_trip(theta: float, ux: float, uy: float, offset: float) -> None:
    th = np.array([theta])
    u = np.array([[ux, uy]])
    inputs = inverse_offset_map(th, u, offset)
    # Λ(θ)Λ⁻¹(θ)u = u
    np.testing.assert_allclose(offset_velocity(th, inputs, offset), u, rtol=1e-9, atol=1e-9)
    # and Λ⁻¹(θ)Λ(θ)[v, ω] = [v, ω]
    vw = np.array([[ux, uy]])
    back = inverse_offset_map(th, offset_velocity(th, vw, offset), offset)
    np.testing.assert_allclose(back, vw, rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------
# Saturation
# ---------------------------------------------------------------------------


def test_saturate_inputs_clamps_omega() -> None:
    params = UnicycleParams(omega_max=math.pi)
    inputs = np.array([[0.5, 100.0], [0.5, -100.0], [0.5, 1.0], [-7.0, -math.pi]])
    out = saturate_inputs(inputs, params)
    np.testing.assert_array_equal(out[:, 1], [math.pi, -math.pi, 1.0, -math.pi])
    # v untouched without a speed limit (default inf)
    np.testing.assert_array_equal(out[:, 0], inputs[:, 0])


def test_saturate_inputs_clamps_speed() -> None:
    params = UnicycleParams(omega_max=1.0, speed_max=0.3)
    out = saturate_inputs(np.array([[2.0, 0.5], [-2.0, -2.0], [0.1, 0.0]]), params)
    np.testing.assert_array_equal(out, [[0.3, 0.5], [-0.3, -1.0], [0.1, 0.0]])


# ---------------------------------------------------------------------------
# Integrators on an exact circle
# ---------------------------------------------------------------------------

V, OMEGA, T_END = 1.0, 0.5, 4.0  # radius v/ω = 2 m


def _exact_circle(t: float) -> np.ndarray:
    # From (0, 0, 0): x = (v/ω) sin ωt, y = (v/ω)(1 − cos ωt), θ = ωt
    rad = V / OMEGA
    return np.array([rad * math.sin(OMEGA * t), rad * (1.0 - math.cos(OMEGA * t)), OMEGA * t])


def _circle_error(dt: float, integrator: str) -> float:
    pose = np.zeros((1, 3))
    inputs = np.array([[V, OMEGA]])
    steps = round(T_END / dt)
    assert steps * dt == pytest.approx(T_END)
    for _ in range(steps):
        pose = integrate_pose(pose, inputs, dt, integrator)  # type: ignore[arg-type]
    return float(np.linalg.norm(pose[0, :2] - _exact_circle(T_END)[:2]))


def test_circle_radius_is_two() -> None:
    # RK4 at a fine step stays on the circle of centre (0, 2) and radius v/ω = 2.
    pose = np.zeros((1, 3))
    radii = []
    for _ in range(200):
        pose = integrate_pose(pose, np.array([[V, OMEGA]]), 0.05, "rk4")
        radii.append(math.hypot(pose[0, 0], pose[0, 1] - 2.0))
    np.testing.assert_allclose(radii, 2.0, atol=1e-7)


def test_rk4_much_more_accurate_than_euler() -> None:
    euler = _circle_error(0.1, "euler")
    rk4 = _circle_error(0.1, "rk4")
    assert euler > 1e-3  # Euler drifts outward visibly
    assert rk4 < 1e-5 * euler


@pytest.mark.parametrize(("integrator", "order"), [("euler", 1.0), ("rk4", 4.0)])
def test_convergence_order(integrator: str, order: float) -> None:
    dts = np.array([0.2, 0.1, 0.05, 0.025])
    errors = np.array([_circle_error(dt, integrator) for dt in dts])
    assert np.all(errors > 1e-13)  # well above round-off, so the slope is meaningful
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    assert slope == pytest.approx(order, abs=0.3)


def test_heading_integrated_exactly_with_constant_omega() -> None:
    # θ̇ = ω is constant, so both schemes give θ = ωT exactly (up to rounding).
    for integrator in ("euler", "rk4"):
        pose = np.zeros((1, 3))
        for _ in range(40):
            pose = integrate_pose(pose, np.array([[V, OMEGA]]), 0.1, integrator)  # type: ignore[arg-type]
        assert pose[0, 2] == pytest.approx(OMEGA * T_END, abs=1e-12)  # 0.5·4 = 2 rad


def test_euler_step_hand_value() -> None:
    # (0, 0, π/2), v = 2, ω = 1, dt = 0.1: x += 0.1·2·cos(π/2) = 0, y += 0.2, θ += 0.1
    out = integrate_pose(np.array([[0.0, 0.0, math.pi / 2]]), np.array([[2.0, 1.0]]), 0.1, "euler")
    np.testing.assert_allclose(out, [[0.0, 0.2, math.pi / 2 + 0.1]], atol=1e-15)


def test_integrate_pose_rejects_unknown_integrator() -> None:
    with pytest.raises(ValueError):
        integrate_pose(np.zeros((1, 3)), np.array([[1.0, 0.5]]), 0.1, "Euler")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------
# Parameter validation
# ---------------------------------------------------------------------------


def test_params_defaults_table1() -> None:
    p = UnicycleParams()
    assert p.offset == 0.01
    assert p.omega_max == math.pi
    assert p.speed_max == math.inf
    assert p.integrator == "euler"


@pytest.mark.parametrize(
    "kwargs",
    [
        {"offset": 0.0},
        {"offset": math.inf},
        {"offset": math.nan},
        {"omega_max": 0.0},
        {"omega_max": -1.0},
        {"omega_max": math.nan},
        {"speed_max": 0.0},
        {"integrator": "rk45"},
        {"integrator": "Euler"},
    ],
)
def test_params_validation(kwargs: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        UnicycleParams(**kwargs)  # type: ignore[arg-type]


def test_params_accepts_negative_offset_and_rk4() -> None:
    p = UnicycleParams(offset=-0.05, integrator="rk4")
    assert (p.offset, p.integrator) == (-0.05, "rk4")
