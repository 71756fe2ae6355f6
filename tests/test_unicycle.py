"""Tests for the unicycle and its offset point (seed paper §4.1, eq. (13)-(17)).

Families: hand values (offset point, kinematics), property (Λ(θ)Λ⁻¹(θ)u = u without
saturation), saturation of ``offset_inputs``, convergence order of Euler and RK4 on an exact
circle (``integrate_row``), parameter validation and the compiled record.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from avtflock.io.config import ScenarioError, load_config
from avtflock.model.unicycle import (
    UnicycleParams,
    UnicycleRecord,
    integrate_row,
    offset_inputs,
    offset_point,
    offset_velocity,
    unicycle_rhs,
)


def _unsaturated(offset: float) -> UnicycleRecord:
    return UnicycleRecord(offset=offset, omega_max=math.inf, speed_max=math.inf, rk4=False)


def _step(pose: np.ndarray, inputs: np.ndarray, dt: float, integrator: str) -> np.ndarray:
    """One step of every robot (a copy; integrate_row works in place, row by row)."""
    out = np.array(pose, dtype=float)
    inp = np.ascontiguousarray(inputs, dtype=float)
    for i in range(out.shape[0]):
        integrate_row(out, inp, i, dt, integrator == "rk4")
    return out


def _offset_points(pose: np.ndarray, offset: float) -> np.ndarray:
    return np.array([offset_point(x, y, th, offset) for x, y, th in pose])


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
    out = _offset_points(poses, 0.01)
    assert out.shape == (4, 2)
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-15)


def test_offset_point_negative_offset_is_behind() -> None:
    # l = −0.5, θ = 0: the point is 0.5 m behind the axle
    np.testing.assert_allclose(offset_point(2.0, 3.0, 0.0, -0.5), [1.5, 3.0])


def test_unicycle_rhs_hand_values() -> None:
    # θ = π/2: [2·0, 2·1, −0.3]; θ = π/3: [cos π/3, sin π/3, 0.7] = [0.5, √3/2, 0.7]
    np.testing.assert_allclose(unicycle_rhs(math.pi / 2, 2.0, -0.3), [0.0, 2.0, -0.3], atol=1e-15)
    np.testing.assert_allclose(
        unicycle_rhs(math.pi / 3, 1.0, 0.7), [0.5, math.sqrt(3) / 2, 0.7], atol=1e-15
    )


def test_offset_velocity_hand_value() -> None:
    # θ = 0, v = 1, ω = 2, l = 0.1: Λ(0) = [[1, 0], [0, 0.1]] ⇒ q̇_l = (1, 0.2)
    np.testing.assert_allclose(offset_velocity(0.0, 1.0, 2.0, 0.1), [1.0, 0.2])


def test_offset_velocity_is_derivative_of_offset_point() -> None:
    # d/dt q_l along eq. (13) == Λ(θ)[v, ω] (eq. (15)), by central differences in time
    pose = np.array([[0.3, -0.2, 0.9], [1.0, 1.0, -2.5]])
    inputs = np.array([[0.7, 1.3], [-0.4, 0.2]])
    dt = 1e-6
    forward = _step(pose, inputs, dt, "rk4")
    backward = _step(pose, inputs, -dt, "rk4")
    fd = (_offset_points(forward, 0.2) - _offset_points(backward, 0.2)) / (2 * dt)
    analytic = np.array(
        [offset_velocity(p[2], u[0], u[1], 0.2) for p, u in zip(pose, inputs, strict=True)]
    )
    np.testing.assert_allclose(analytic, fd, atol=1e-8)


def test_offset_inputs_hand_value() -> None:
    # θ = π/2, u = (1, 0), l = 0.01: v = cos·1 + sin·0 = 0, ω = (cos·0 − sin·1)/0.01 = −100
    np.testing.assert_allclose(
        offset_inputs(math.pi / 2, 1.0, 0.0, _unsaturated(0.01)), [0.0, -100.0], atol=1e-12
    )
    # with Table 1's ω_max = π the turn rate saturates
    v, w = offset_inputs(math.pi / 2, 1.0, 0.0, UnicycleParams().record())
    assert v == pytest.approx(0.0, abs=1e-12)
    assert w == -math.pi


angles = st.floats(min_value=-10.0, max_value=10.0)
speeds = st.floats(min_value=-5.0, max_value=5.0)
offsets = st.one_of(st.floats(min_value=0.001, max_value=2.0), st.floats(-2.0, -0.001))


@settings(max_examples=200, deadline=None)
@given(theta=angles, ux=speeds, uy=speeds, offset=offsets)
def test_lambda_inverse_round_trip(theta: float, ux: float, uy: float, offset: float) -> None:
    ur = _unsaturated(offset)
    v, w = offset_inputs(theta, ux, uy, ur)
    # Λ(θ)Λ⁻¹(θ)u = u
    np.testing.assert_allclose(offset_velocity(theta, v, w, offset), [ux, uy], rtol=1e-9, atol=1e-9)
    # and Λ⁻¹(θ)Λ(θ)[v, ω] = [v, ω]
    back = offset_inputs(theta, *offset_velocity(theta, ux, uy, offset), ur)
    np.testing.assert_allclose(back, [ux, uy], rtol=1e-9, atol=1e-9)


# ---------------------------------------------------------------------------
# Saturation (offset_inputs)
# ---------------------------------------------------------------------------
# At θ = 0 and l = 1, Λ⁻¹(0) = I: offset_inputs returns u itself, saturated.


def test_offset_inputs_clamp_omega() -> None:
    ur = UnicycleParams(offset=1.0, omega_max=math.pi).record()
    inputs = [(0.5, 100.0), (0.5, -100.0), (0.5, 1.0), (-7.0, -math.pi)]
    out = np.array([offset_inputs(0.0, v, w, ur) for v, w in inputs])
    np.testing.assert_array_equal(out[:, 1], [math.pi, -math.pi, 1.0, -math.pi])
    # v untouched without a speed limit (default inf)
    np.testing.assert_array_equal(out[:, 0], [v for v, _ in inputs])


def test_offset_inputs_clamp_speed() -> None:
    ur = UnicycleParams(offset=1.0, omega_max=1.0, speed_max=0.3).record()
    inputs = [(2.0, 0.5), (-2.0, -2.0), (0.1, 0.0)]
    out = np.array([offset_inputs(0.0, v, w, ur) for v, w in inputs])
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
        integrate_row(pose, inputs, 0, dt, integrator == "rk4")
    return float(np.linalg.norm(pose[0, :2] - _exact_circle(T_END)[:2]))


def test_circle_radius_is_two() -> None:
    # RK4 at a fine step stays on the circle of centre (0, 2) and radius v/ω = 2.
    pose = np.zeros((1, 3))
    radii = []
    for _ in range(200):
        integrate_row(pose, np.array([[V, OMEGA]]), 0, 0.05, True)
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
    for rk4 in (False, True):
        pose = np.zeros((1, 3))
        for _ in range(40):
            integrate_row(pose, np.array([[V, OMEGA]]), 0, 0.1, rk4)
        assert pose[0, 2] == pytest.approx(OMEGA * T_END, abs=1e-12)  # 0.5·4 = 2 rad


def test_euler_step_hand_value() -> None:
    # (0, 0, π/2), v = 2, ω = 1, dt = 0.1: x += 0.1·2·cos(π/2) = 0, y += 0.2, θ += 0.1
    pose = np.array([[0.0, 0.0, math.pi / 2]])
    integrate_row(pose, np.array([[2.0, 1.0]]), 0, 0.1, False)
    np.testing.assert_allclose(pose, [[0.0, 0.2, math.pi / 2 + 0.1]], atol=1e-15)


def test_integrate_row_moves_only_robot_i() -> None:
    pose = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.5], [-1.0, 3.0, 2.0]])
    inputs = np.array([[1.0, 1.0], [2.0, -1.0], [0.5, 0.3]])
    before = pose.copy()
    for rk4 in (False, True):
        integrate_row(pose, inputs, 1, 0.1, rk4)
        np.testing.assert_array_equal(pose[[0, 2]], before[[0, 2]])
        np.testing.assert_array_equal(inputs, [[1.0, 1.0], [2.0, -1.0], [0.5, 0.3]])
    assert not np.array_equal(pose[1], before[1])


# ---------------------------------------------------------------------------
# Parameter validation and record
# ---------------------------------------------------------------------------


def test_params_defaults_table1() -> None:
    p = UnicycleParams()
    assert p.offset == 0.01
    assert p.omega_max == math.pi
    assert p.speed_max == math.inf
    assert p.integrator == "euler"


def test_record_carries_params_and_integrator_flag() -> None:
    assert UnicycleParams().record() == (0.01, math.pi, math.inf, False)
    rec = UnicycleParams(offset=-0.05, omega_max=2.0, speed_max=0.7, integrator="rk4").record()
    assert isinstance(rec, UnicycleRecord)
    assert (rec.offset, rec.omega_max, rec.speed_max, rec.rk4) == (-0.05, 2.0, 0.7, True)


@pytest.mark.parametrize(
    ("field", "bad"),
    [
        ("offset", 0.0),
        ("offset", -0.05),
        ("offset", math.inf),
        ("offset", math.nan),
        ("omega_max", 0.0),
        ("omega_max", -1.0),
        ("omega_max", math.nan),
        ("speed_max", 0.0),
        ("speed_max", math.nan),
        ("integrator", "rk45"),
        ("integrator", "Euler"),
    ],
)
def test_params_limits_are_checked_at_load(field: str, bad: object) -> None:
    """The ``robots.*`` keys are the fields of UnicycleParams; their limits are checked when a
    scenario is loaded (one line naming the key)."""
    with pytest.raises(ScenarioError, match=rf"^robots\.{field}: "):
        load_config("paper", {f"robots.{field}": bad})


def test_params_objects_built_in_python_take_a_negative_offset_and_rk4() -> None:
    # (the kernels work with a point behind the axle; scenario files keep offset > 0)
    p = UnicycleParams(offset=-0.05, integrator="rk4")
    assert (p.offset, p.integrator) == (-0.05, "rk4")
