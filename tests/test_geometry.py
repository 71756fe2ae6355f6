"""Tests for the geometry kernels (seed paper §3.2 eq. (1)-(5), (10)-(11); NOTES.md 1-2, 5).

Families: paper reference values (σ-norm check value, bump values, φ(0) = 0), properties with
hypothesis (σ-gradient == finite differences, φ(0) = 0 for all 0 < a ≤ b, oddness and bounds
of σ₁, sign structure of φ_α for any admissible parameters), sign structure of φ_α and φ_β
with Table 1 values, saturation. The kernels are scalar; sweeps go through ``np.vectorize``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from avtflock.model.geometry import (
    bump,
    clip,
    phi,
    phi_alpha,
    phi_beta,
    sigma_1,
    sigma_gradient_scale,
    sigma_norm_of_length,
    sigma_norm_sq,
)

# Table 1: a = b = 1, ε = 0.1, h = 0.2, d = 0.41 m, r = 0.6 m, d′ = 0.45 m.
A = B = 1.0
EPS = 0.1
H = 0.2
D = 0.41
R = 0.6
D_PRIME = 0.45
# d_α = (√(1 + 0.1·0.41²) − 1)/0.1 = 10(√1.01681 − 1) ≈ 0.0836997
D_ALPHA = 10.0 * (math.sqrt(1.01681) - 1.0)
# r_α = 10(√(1 + 0.1·0.36) − 1) = 10(√1.036 − 1) ≈ 0.1784085
R_ALPHA = 10.0 * (math.sqrt(1.036) - 1.0)
# d_β = 10(√(1 + 0.1·0.2025) − 1) = 10(√1.02025 − 1) ≈ 0.1007425
D_BETA = 10.0 * (math.sqrt(1.02025) - 1.0)

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)
epsilons = st.floats(min_value=0.01, max_value=1.0)

bump_v = np.vectorize(bump, otypes=[float])
phi_v = np.vectorize(phi, otypes=[float])
sigma_1_v = np.vectorize(sigma_1, otypes=[float])
phi_beta_v = np.vectorize(phi_beta, otypes=[float])
clip_v = np.vectorize(clip, otypes=[float])


def _phi_alpha(z: np.ndarray | float) -> np.ndarray:
    # d_α and r_α as the library computes them (checked against the hand values above)
    d_alpha = float(sigma_norm_of_length(D, EPS))
    r_alpha = float(sigma_norm_of_length(R, EPS))
    return np.vectorize(phi_alpha, otypes=[float])(z, r_alpha, d_alpha, H, A, B)


def _sigma_norm(x: float, y: float, eps: float) -> float:
    return float(sigma_norm_sq(x * x + y * y, eps))


# ---------------------------------------------------------------------------
# σ-norm and its gradient
# ---------------------------------------------------------------------------


def test_sigma_norm_check_value() -> None:
    # NOTES.md item 2: ε = 0.1, ‖z‖ = 1 → (√(1 + 0.1) − 1)/0.1 = 10(√1.1 − 1) ≈ 0.488088
    expected = 10.0 * (math.sqrt(1.1) - 1.0)
    assert expected == pytest.approx(0.488088, abs=1e-6)
    assert _sigma_norm(1.0, 0.0, EPS) == pytest.approx(expected, rel=1e-14)
    # same length, other direction: (0.6, 0.8) has ‖z‖ = 1
    assert _sigma_norm(0.6, 0.8, EPS) == pytest.approx(expected, rel=1e-14)
    assert sigma_norm_of_length(1.0, EPS) == pytest.approx(expected, rel=1e-14)
    assert sigma_norm_sq(1.0, EPS) == pytest.approx(expected, rel=1e-14)


def test_sigma_norm_table1_lengths() -> None:
    assert sigma_norm_of_length(D, EPS) == pytest.approx(D_ALPHA, rel=1e-12)
    assert sigma_norm_of_length(R, EPS) == pytest.approx(R_ALPHA, rel=1e-12)
    assert sigma_norm_of_length(D_PRIME, EPS) == pytest.approx(D_BETA, rel=1e-12)


def test_sigma_norm_hand_value_and_zero() -> None:
    z = np.zeros((3, 4, 2))
    z[1, 2] = [3.0, 4.0]  # ‖z‖ = 5 → 10(√(1 + 2.5) − 1) = 10(√3.5 − 1) ≈ 8.708287
    out = np.vectorize(_sigma_norm, otypes=[float])(z[..., 0], z[..., 1], EPS)
    assert out[1, 2] == pytest.approx(10.0 * (math.sqrt(3.5) - 1.0), rel=1e-14)
    assert sigma_norm_of_length(5.0, EPS) == pytest.approx(10.0 * (math.sqrt(3.5) - 1.0), rel=1e-14)
    assert np.count_nonzero(out) == 1  # ‖0‖_σ = 0 exactly
    assert sigma_norm_sq(0.0, EPS) == 0.0


def test_sigma_norm_small_argument_no_cancellation() -> None:
    # For ‖z‖ = 1e-9: ‖z‖_σ = s/(√(1+εs)+1) ≈ s/2 = 5e-19 (the naive (√…−1)/ε gives 0).
    assert _sigma_norm(1e-9, 0.0, EPS) == pytest.approx(5e-19, rel=1e-9)
    assert sigma_norm_of_length(1e-9, EPS) == pytest.approx(5e-19, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(x=finite, y=finite, eps=epsilons)
def test_sigma_gradient_matches_finite_difference(x: float, y: float, eps: float) -> None:
    # σ_ε(z) = z/√(1 + ε‖z‖²), √(1 + ε‖z‖²) being sigma_gradient_scale(‖z‖², ε)
    scale = sigma_gradient_scale(x * x + y * y, eps)
    grad = np.array([x, y]) / scale
    step = 1e-6
    fd = np.array(
        [
            (_sigma_norm(x + step, y, eps) - _sigma_norm(x - step, y, eps)) / (2 * step),
            (_sigma_norm(x, y + step, eps) - _sigma_norm(x, y - step, eps)) / (2 * step),
        ]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-7)


def test_sigma_gradient_hand_value() -> None:
    # z = (3, 4), ε = 0.1: z/√(1 + 0.1·25) = (3, 4)/√3.5
    assert sigma_gradient_scale(25.0, EPS) == pytest.approx(math.sqrt(3.5), rel=1e-15)
    np.testing.assert_allclose(
        np.array([3.0, 4.0]) / sigma_gradient_scale(25.0, EPS),
        np.array([3.0, 4.0]) / math.sqrt(3.5),
    )


# ---------------------------------------------------------------------------
# Bump function ρ_h (eq. (5))
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("z", "expected"),
    [
        (0.0, 1.0),  # plateau
        (H / 2, 1.0),  # plateau
        (1.0, 0.0),  # ½(1 + cos π) = 0
        ((1 + H) / 2, 0.5),  # (z − h)/(1 − h) = ½ → ½(1 + cos(π/2)) = ½
        (1.5, 0.0),  # "otherwise"
        (-0.1, 0.0),  # "otherwise": z < 0
        # z = 0.4: (0.4 − 0.2)/0.8 = 0.25 → ½(1 + cos(π/4)) = ½ + √2/4 ≈ 0.853553
        (0.4, 0.5 + math.sqrt(2) / 4),
    ],
)
def test_bump_values(z: float, expected: float) -> None:
    assert bump(z, H) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize("point", [H, 1.0])
def test_bump_continuous_at_breakpoints(point: float) -> None:
    delta = 1e-9
    left, mid, right = bump_v(np.array([point - delta, point, point + delta]), H)
    assert abs(left - mid) < 1e-8
    assert abs(right - mid) < 1e-8


def test_bump_monotone_non_increasing_on_unit_interval() -> None:
    z = np.linspace(0.0, 1.0, 10001)
    values = bump_v(z, H)
    assert np.all(np.diff(values) <= 0.0)
    assert values[0] == 1.0
    assert values[-1] == pytest.approx(0.0, abs=1e-15)
    # strictly decreasing inside (h, 1)
    inner = values[(z > H) & (z < 1.0)]
    assert np.all(np.diff(inner) < 0.0)


@settings(max_examples=100, deadline=None)
@given(z=st.floats(min_value=-100.0, max_value=100.0), h=st.floats(min_value=0.01, max_value=0.99))
def test_bump_in_unit_interval(z: float, h: float) -> None:
    value = float(bump(z, h))
    assert 0.0 <= value <= 1.0
    if z < 0 or z > 1:
        assert value == 0.0
    if 0 <= z < h:
        assert value == 1.0


# ---------------------------------------------------------------------------
# σ₁, φ
# ---------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(z=st.floats(min_value=-1e6, max_value=1e6))
def test_sigma_1_odd_and_bounded(z: float) -> None:
    value = float(sigma_1(z))
    assert float(sigma_1(-z)) == -value
    assert -1.0 <= value <= 1.0
    assert abs(value) <= abs(z)  # |z|/√(1 + z²) ≤ |z|


def test_sigma_1_hand_values() -> None:
    assert sigma_1(0.0) == 0.0
    assert sigma_1(1.0) == pytest.approx(1.0 / math.sqrt(2.0))  # 1/√2
    assert sigma_1(-3.0) == pytest.approx(-3.0 / math.sqrt(10.0))  # −3/√10
    assert 1.0 - sigma_1(1e4) < 1e-8  # tends to 1


@settings(max_examples=200, deadline=None)
@given(
    a=st.floats(min_value=0.01, max_value=100.0), ratio=st.floats(min_value=1.0, max_value=100.0)
)
def test_phi_zero_at_zero(a: float, ratio: float) -> None:
    b = a * ratio  # 0 < a ≤ b
    # c = |a−b|/√(4ab) ⇒ σ₁(c) = |a−b|/(a+b) ⇒ φ(0) = ½[(b−a) + (a−b)] = 0
    assert abs(float(phi(0.0, a, b))) <= 1e-12 * (a + b)


def test_phi_asymptotes_uneven() -> None:
    # φ → ½[(a+b) + (a−b)] = a for z → +∞ and ½[−(a+b) + (a−b)] = −b for z → −∞.
    a, b = 2.0, 5.0
    assert phi(1e8, a, b) == pytest.approx(a, rel=1e-9)
    assert phi(-1e8, a, b) == pytest.approx(-b, rel=1e-9)


def test_phi_equals_sigma_1_when_a_equals_b() -> None:
    z = np.linspace(-5.0, 5.0, 101)
    np.testing.assert_allclose(phi_v(z, 1.0, 1.0), sigma_1_v(z), rtol=0, atol=1e-15)
    # and σ₁ by hand: z/√(1 + z²)
    np.testing.assert_allclose(phi_v(z, 1.0, 1.0), z / np.sqrt(1.0 + z * z), rtol=1e-15)


# ---------------------------------------------------------------------------
# φ_α, φ_β with Table 1 values
# ---------------------------------------------------------------------------


def test_phi_alpha_zero_at_d_alpha() -> None:
    # exact zero when z is the library's own d_α: φ(0) = σ₁(0) = 0
    assert _phi_alpha(sigma_norm_of_length(D, EPS)) == 0.0
    # the hand value differs from the library's by rounding only
    assert abs(_phi_alpha(D_ALPHA)) < 1e-14


def test_phi_alpha_sign_structure() -> None:
    below = np.linspace(0.0, D_ALPHA, 200, endpoint=False)
    between = np.linspace(D_ALPHA, R_ALPHA, 202)[1:-1]
    beyond = np.linspace(R_ALPHA, 10.0, 200)
    assert np.all(_phi_alpha(below) < 0.0)
    assert np.all(_phi_alpha(between) > 0.0)
    np.testing.assert_allclose(_phi_alpha(beyond), 0.0, atol=1e-16)
    # Range r_α: the bump argument z/r_α hits 1 exactly at z = r_α.
    assert _phi_alpha(R_ALPHA) == pytest.approx(0.0, abs=1e-16)


@settings(max_examples=200, deadline=None)
@given(
    a=st.floats(min_value=0.1, max_value=10.0),
    ratio=st.floats(min_value=1.0, max_value=10.0),
    eps=epsilons,
    h=st.floats(min_value=0.05, max_value=0.9),
    r=st.floats(min_value=0.1, max_value=5.0),
    d_frac=st.floats(min_value=0.1, max_value=0.9),
    t=st.floats(min_value=0.01, max_value=0.99),
)
def test_phi_alpha_sign_structure_any_parameters(
    a: float, ratio: float, eps: float, h: float, r: float, d_frac: float, t: float
) -> None:
    # 0 < a ≤ b, 0 < d < r: φ_α(d_α) = 0, φ_α < 0 on [0, d_α), > 0 on (d_α, r_α), 0 beyond r_α
    b = a * ratio
    r_alpha = float(sigma_norm_of_length(r, eps))
    d_alpha = float(sigma_norm_of_length(d_frac * r, eps))
    assert 0.0 < d_alpha < r_alpha
    assert abs(phi_alpha(d_alpha, r_alpha, d_alpha, h, a, b)) <= 1e-12 * (a + b)
    assert phi_alpha(t * d_alpha, r_alpha, d_alpha, h, a, b) < 0.0
    between = d_alpha + t * (r_alpha - d_alpha)
    assume(between < r_alpha)
    assert phi_alpha(between, r_alpha, d_alpha, h, a, b) > 0.0
    assert phi_alpha(r_alpha * (1.0 + t), r_alpha, d_alpha, h, a, b) == 0.0
    assert phi_alpha(r_alpha, r_alpha, d_alpha, h, a, b) == 0.0


def test_phi_alpha_hand_value_at_zero() -> None:
    # φ_α(0) = ρ_h(0)·σ₁(0 − d_α) = −d_α/√(1 + d_α²) ≈ −0.0834081
    expected = -D_ALPHA / math.sqrt(1.0 + D_ALPHA**2)
    assert expected == pytest.approx(-0.0834081, abs=1e-7)
    assert _phi_alpha(0.0) == pytest.approx(expected, rel=1e-14)


def test_phi_alpha_seed_form_would_only_attract() -> None:
    # Guard against the seed's misprinted eq. (10) form (NOTES.md item 1): repulsion exists.
    assert _phi_alpha(0.5 * D_ALPHA) < 0.0


def test_phi_beta_non_positive_and_zero_beyond_d_beta() -> None:
    z = np.linspace(0.0, 5.0, 5001)
    values = phi_beta_v(z, D_BETA, H)
    assert np.all(values <= 0.0)
    assert np.all(values[z < D_BETA] < 0.0)
    np.testing.assert_allclose(values[z >= D_BETA], 0.0, atol=1e-16)
    # φ_β(0) = ρ_h(0)·(σ₁(−d_β) − 1) = −d_β/√(1 + d_β²) − 1 ≈ −1.100241
    assert values[0] == pytest.approx(-D_BETA / math.sqrt(1 + D_BETA**2) - 1.0, rel=1e-14)


# ---------------------------------------------------------------------------
# Saturation (eq. (22))
# ---------------------------------------------------------------------------


def test_clip_componentwise() -> None:
    z = np.array([[3.0, -0.5], [-4.0, 2.0], [0.1, -0.2]])
    out = clip_v(z, np.array([-1.75, -1.0]), np.array([1.75, 1.0]))
    np.testing.assert_array_equal(out, [[1.75, -0.5], [-1.75, 1.0], [0.1, -0.2]])


@settings(max_examples=100, deadline=None)
@given(z=finite, lo=st.floats(min_value=-5.0, max_value=0.0), hi=st.floats(0.0, 5.0))
def test_clip_property(z: float, lo: float, hi: float) -> None:
    out = float(clip(z, lo, hi))
    assert lo <= out <= hi
    if lo < z < hi:
        assert out == z
