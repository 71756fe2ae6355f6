"""Tests for the flocking laws (seed paper eq. (9)-(12), (21)-(22); Olfati-Saber 2006; NOTES.md).

Families: equilibrium (α-gradient vanishes on exact α-lattices at spacing d), sign structure of
the pair force, Newton's third law (hypothesis), vectorised `alpha_gradient` == a plain double
loop written here from the formulas (hypothesis), the "unit" vs "sigma" repulsion, the PI law's
navigation saturation, integral clamp and obstacle push, the Olfati-Saber law's consensus term
and `flocking_command`'s speed limit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from avtflock.model.flocking import (
    ControllerState,
    FlockingParams,
    OlfatiSaberGains,
    PIGains,
    alpha_gradient,
    flocking_command,
    olfati_saber_control,
    pi_control,
)
from avtflock.model.obstacles import Obstacles

TABLE1 = FlockingParams()  # a = b = 1, ε = 0.1, h = 0.2, d = 0.41, r = 0.6, d′ = 0.45
NO_OBSTACLES = Obstacles()
ORIGIN = np.zeros(2)
D = 0.41


def _with_pi(params: FlockingParams = TABLE1, **kw: object) -> FlockingParams:
    return dataclasses.replace(params, pi=dataclasses.replace(params.pi, **kw))


def _with_os(params: FlockingParams = TABLE1, **kw: object) -> FlockingParams:
    return dataclasses.replace(
        params,
        controller="olfati-saber",
        olfati_saber=dataclasses.replace(params.olfati_saber, **kw),
    )


# ---------------------------------------------------------------------------
# Reference implementation: the formulas, scalar by scalar (eq. (1)-(5), O-S (2006) eq. (15)-(16))
# ---------------------------------------------------------------------------


def _sn(sq: float, eps: float) -> float:
    return (math.sqrt(1.0 + eps * sq) - 1.0) / eps  # ‖z‖_σ from ‖z‖²


def _rho(z: float, h: float) -> float:
    if 0.0 <= z < h:
        return 1.0
    if h <= z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


def _s1(z: float) -> float:
    return z / math.sqrt(1.0 + z * z)


def _phi_alpha(z: float, p: FlockingParams) -> float:
    r_a = _sn(p.r**2, p.epsilon)
    d_a = _sn(p.d**2, p.epsilon)
    c = abs(p.a - p.b) / math.sqrt(4.0 * p.a * p.b)
    phi = 0.5 * ((p.a + p.b) * _s1(z - d_a + c) + (p.a - p.b))
    return _rho(z / r_a, p.h) * phi


def _phi_beta(z: float, p: FlockingParams) -> float:
    d_b = _sn(p.d_obstacle**2, p.epsilon)
    return _rho(z / d_b, p.h) * (_s1(z - d_b) - 1.0)


def _loop_alpha_gradient(p: FlockingParams, q: np.ndarray, repulsion: str) -> np.ndarray:
    n = len(q)
    out = np.zeros((n, 2))
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            zx, zy = q[j, 0] - q[i, 0], q[j, 1] - q[i, 1]
            sq = zx * zx + zy * zy
            f = _phi_alpha(_sn(sq, p.epsilon), p)
            if repulsion == "unit" and f < 0.0:
                dist = math.sqrt(sq)
                nx, ny = (zx / dist, zy / dist) if dist > 0 else (0.0, 0.0)
            else:
                scale = math.sqrt(1.0 + p.epsilon * sq)
                nx, ny = zx / scale, zy / scale
            out[i, 0] += f * nx
            out[i, 1] += f * ny
    return out


def _hex_patch(spacing: float, rings: int) -> np.ndarray:
    """Triangular-lattice points i·e1 + j·e2 with |i|, |j|, |i + j| ≤ rings (1 + 3k(k+1) points)."""
    e1 = np.array([spacing, 0.0])
    e2 = np.array([spacing / 2, spacing * math.sqrt(3) / 2])
    pts = [
        i * e1 + j * e2
        for i in range(-rings, rings + 1)
        for j in range(-rings, rings + 1)
        if abs(i + j) <= rings
    ]
    return np.array(pts)


# ---------------------------------------------------------------------------
# Derived lengths
# ---------------------------------------------------------------------------


def test_table1_sigma_lengths() -> None:
    # r_α = 10(√(1 + 0.1·0.36) − 1) = 10(√1.036 − 1) ≈ 0.178409
    assert TABLE1.r_alpha == pytest.approx(10 * (math.sqrt(1.036) - 1), rel=1e-12)
    # d_α = 10(√1.01681 − 1) ≈ 0.083700
    assert TABLE1.d_alpha == pytest.approx(10 * (math.sqrt(1.01681) - 1), rel=1e-12)
    # d_β = 10(√1.02025 − 1) ≈ 0.100743
    assert TABLE1.d_beta == pytest.approx(10 * (math.sqrt(1.02025) - 1), rel=1e-12)
    assert TABLE1.pi.kp_gamma == 0.4  # NOTES.md item 4: K_p^γ, not K_p^α, in the saturation


# ---------------------------------------------------------------------------
# Equilibrium on exact lattices
# ---------------------------------------------------------------------------


def test_alpha_gradient_zero_for_pair_at_d() -> None:
    q = np.array([[0.0, 0.0], [D, 0.0]])
    assert np.max(np.abs(alpha_gradient(TABLE1, q))) <= 1e-12
    # rotated and translated
    c, s = math.cos(0.7), math.sin(0.7)
    q2 = np.array([[1.0, -2.0], [1.0 + D * c, -2.0 + D * s]])
    assert np.max(np.abs(alpha_gradient(TABLE1, q2))) <= 1e-12


def test_alpha_gradient_zero_for_equilateral_triangle() -> None:
    q = np.array([[0.0, 0.0], [D, 0.0], [D / 2, D * math.sqrt(3) / 2]])
    for repulsion in ("sigma", "unit"):
        assert np.max(np.abs(alpha_gradient(TABLE1, q, repulsion))) <= 1e-12


def test_alpha_gradient_zero_on_hexagonal_patch() -> None:
    q = _hex_patch(D, rings=2)  # 19 robots
    assert len(q) == 19
    dist = np.linalg.norm(q[:, None] - q[None, :], axis=-1)
    off = dist[~np.eye(len(q), dtype=bool)]
    # every pair is either a nearest neighbour (d) or beyond the range r:
    # next-nearest √3·d = 1.732·0.41 ≈ 0.710 > r = 0.6
    assert math.sqrt(3) * D > TABLE1.r
    near = np.isclose(off, D, atol=1e-12)
    assert np.all(off[~near] >= math.sqrt(3) * D - 1e-12)
    # the centre robot has 6 neighbours
    assert np.sum(np.isclose(dist[9], D, atol=1e-12)) == 6
    np.testing.assert_array_equal(q[9], [0.0, 0.0])
    assert np.max(np.abs(alpha_gradient(TABLE1, q))) <= 1e-12


def test_pi_command_zero_on_lattice_without_navigation() -> None:
    params = _with_pi(kp_gamma=0.0)
    q = _hex_patch(D, rings=1)
    u, integral = pi_control(params, NO_OBSTACLES, q, np.zeros_like(q), ORIGIN, 0.01)
    assert np.max(np.abs(u)) <= 1e-12
    assert np.max(np.abs(integral)) <= 1e-14


# ---------------------------------------------------------------------------
# Pair force: signs, hand value, Newton's third law
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("distance", "sign"),
    [(0.1, -1), (0.3, -1), (0.40, -1), (0.42, 1), (0.5, 1), (0.59, 1)],
)
def test_pair_force_signs(distance: float, sign: int) -> None:
    # robot 0 at the origin, robot 1 on +x. Repulsive (sign −1): robot 0 pushed to −x,
    # robot 1 to +x. Attractive (+1): robot 0 pulled to +x, robot 1 to −x.
    q = np.array([[0.0, 0.0], [distance, 0.0]])
    g = alpha_gradient(TABLE1, q)
    assert np.sign(g[0, 0]) == sign
    assert np.sign(g[1, 0]) == -sign
    np.testing.assert_array_equal(g[:, 1], 0.0)


@pytest.mark.parametrize("distance", [0.6, 0.61, 0.71, 3.0])
def test_pair_force_zero_beyond_range(distance: float) -> None:
    q = np.array([[0.0, 0.0], [distance, 0.0]])
    assert np.max(np.abs(alpha_gradient(TABLE1, q))) <= 1e-16


def test_pair_force_hand_value() -> None:
    # distance 0.5: σ = 10(√1.025 − 1) ≈ 0.124228; σ/r_α ≈ 0.124228/0.178409 ≈ 0.696314;
    # ρ = ½(1 + cos(π(0.696314 − 0.2)/0.8)) ≈ 0.315364; φ = σ₁(σ − d_α) = σ₁(0.040528) ≈ 0.040495;
    # n = 0.5/√1.025 ≈ 0.493865 ⇒ force on robot 0 ≈ 0.315364·0.040495·0.493865 ≈ 0.006307 (+x)
    sig = 10 * (math.sqrt(1.025) - 1)
    rho = 0.5 * (1 + math.cos(math.pi * (sig / TABLE1.r_alpha - 0.2) / 0.8))
    phi = _s1(sig - TABLE1.d_alpha)
    expected = rho * phi * 0.5 / math.sqrt(1.025)
    assert expected == pytest.approx(0.006307, abs=1e-6)
    g = alpha_gradient(TABLE1, np.array([[0.0, 0.0], [0.5, 0.0]]))
    np.testing.assert_allclose(g, [[expected, 0.0], [-expected, 0.0]], rtol=1e-12)


swarm = st.integers(min_value=2, max_value=12).flatmap(
    lambda n: arrays(np.float64, (n, 2), elements=st.floats(min_value=-1.0, max_value=1.0))
)
param_sets = st.sampled_from(
    [
        TABLE1,
        FlockingParams(a=5.0, b=5.0),
        FlockingParams(a=1.0, b=3.0, h=0.4, epsilon=0.3, d=0.5, r=0.9),
    ]
)


@settings(max_examples=150, deadline=None)
@given(q=swarm, params=param_sets, repulsion=st.sampled_from(["sigma", "unit"]))
def test_newtons_third_law(q: np.ndarray, params: FlockingParams, repulsion: str) -> None:
    g = alpha_gradient(params, q, repulsion)  # type: ignore[arg-type]
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g.sum(axis=0), 0.0, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(q=swarm, params=param_sets, repulsion=st.sampled_from(["sigma", "unit"]))
def test_alpha_gradient_equals_double_loop(
    q: np.ndarray, params: FlockingParams, repulsion: str
) -> None:
    np.testing.assert_allclose(
        alpha_gradient(params, q, repulsion),  # type: ignore[arg-type]
        _loop_alpha_gradient(params, q, repulsion),
        rtol=0,
        atol=1e-12,
    )


def test_alpha_gradient_permutation_equivariant() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.8, 0.8, size=(9, 2))
    perm = rng.permutation(9)
    np.testing.assert_allclose(
        alpha_gradient(TABLE1, q[perm]), alpha_gradient(TABLE1, q)[perm], atol=1e-15
    )


# ---------------------------------------------------------------------------
# "unit" vs "sigma" repulsion direction
# ---------------------------------------------------------------------------

# φ_α(≈0) = ρ_h(0)·σ₁(−d_α) = −d_α/√(1 + d_α²) ≈ −0.0834081 (Table 1): the largest repulsion.
MAX_REPULSION = TABLE1.d_alpha / math.sqrt(1.0 + TABLE1.d_alpha**2)


def test_unit_repulsion_does_not_vanish_at_contact() -> None:
    q = np.array([[0.0, 0.0], [1e-6, 0.0]])
    g = alpha_gradient(TABLE1, q, "unit")
    assert MAX_REPULSION == pytest.approx(0.0834081, abs=1e-7)
    # |φ_α(σ(1e-6))| · 1 ≈ 0.0834; robot 0 pushed to −x
    assert np.linalg.norm(g[0]) == pytest.approx(MAX_REPULSION, rel=1e-9)
    assert g[0, 0] < 0.0 < g[1, 0]
    # through the PI law, K_p^α = 5.5: ‖u‖ ≈ 5.5·0.0834 ≈ 0.459 > 0.1
    params = _with_pi(repulsion="unit", kp_gamma=0.0)
    u, _ = pi_control(params, NO_OBSTACLES, q, np.zeros_like(q), ORIGIN, 0.01)
    assert np.linalg.norm(u[0]) > 0.1


def test_sigma_repulsion_vanishes_at_contact() -> None:
    q = np.array([[0.0, 0.0], [1e-6, 0.0]])
    g = alpha_gradient(TABLE1, q, "sigma")
    # |φ_α|·‖n‖ ≈ 0.0834·1e-6
    assert np.linalg.norm(g[0]) == pytest.approx(MAX_REPULSION * 1e-6, rel=1e-6)
    assert np.linalg.norm(g[0]) < 1e-6
    params = _with_pi(repulsion="sigma", kp_gamma=0.0)
    u, _ = pi_control(params, NO_OBSTACLES, q, np.zeros_like(q), ORIGIN, 0.01)
    assert np.linalg.norm(u[0]) < 1e-5


def test_unit_and_sigma_agree_when_attractive() -> None:
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.25, 0.45]])  # all pairs in (d, r)
    np.testing.assert_array_equal(alpha_gradient(TABLE1, q, "unit"), alpha_gradient(TABLE1, q))


def test_coincident_robots_give_finite_force() -> None:
    q = np.array([[0.3, 0.3], [0.3, 0.3], [0.0, 0.0]])
    for repulsion in ("sigma", "unit"):
        assert np.all(np.isfinite(alpha_gradient(TABLE1, q, repulsion)))


# ---------------------------------------------------------------------------
# PI law (eq. (21)-(22))
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("kp_alpha", [5.5, 0.0, 100.0])
def test_navigation_saturates_per_axis(kp_alpha: float) -> None:
    params = _with_pi(kp_alpha=kp_alpha)
    q_ref = np.array([1.0, -2.0])
    q = q_ref[None, :] + np.array([[100.0, 100.0]])
    u, _ = pi_control(params, NO_OBSTACLES, q, np.zeros((1, 2)), q_ref, 0.01)
    # K_p^γ·100 = 40 > 1.75 on each axis ⇒ u = −(1.75, 1.75) exactly
    np.testing.assert_array_equal(u, [[-1.75, -1.75]])


def test_navigation_linear_inside_and_asymmetric_limits() -> None:
    params = _with_pi(nav_limit=(1.0, 2.0))
    q = np.array([[1.0, -2.0], [-100.0, 100.0], [200.0, 3.0]])
    u, _ = pi_control(params, NO_OBSTACLES, q, np.zeros((3, 2)), ORIGIN, 0.01)
    # robots far apart: no α term. Robot 0: −0.4·(1, −2) = (−0.4, 0.8), inside the limits.
    # Robot 1: −sat(−40, 40) = (1, −2). Robot 2: −sat(80, 1.2) = (−1, −1.2).
    np.testing.assert_allclose(u, [[-0.4, 0.8], [1.0, -2.0], [-1.0, -1.2]], rtol=1e-15)


def test_pi_integral_accumulates_and_enters_command() -> None:
    params = _with_pi(kp_gamma=0.0)
    q = np.array([[0.0, 0.0], [0.3, 0.0]])
    g = alpha_gradient(TABLE1, q)
    prev = np.array([[0.1, -0.2], [0.0, 0.3]])
    u, integral = pi_control(params, NO_OBSTACLES, q, prev, ORIGIN, 0.05)
    # ∫ ← ∫ + g·dt; u = K_p^α g + K_i^α ∫ = 5.5 g + 0.5 ∫
    np.testing.assert_allclose(integral, prev + 0.05 * g, rtol=1e-15)
    np.testing.assert_allclose(u, 5.5 * g + 0.5 * (prev + 0.05 * g), rtol=1e-14)


def test_integral_limit_clamps_norm() -> None:
    params = _with_pi(integral_limit=0.01, kp_gamma=0.0)
    q = np.array([[0.0, 0.0], [0.3, 0.0]])
    g = alpha_gradient(TABLE1, q)
    prev = np.array([[3.0, 4.0], [1e-4, 0.0]])  # robot 0 far above the bound, robot 1 below
    u, integral = pi_control(params, NO_OBSTACLES, q, prev, ORIGIN, 0.01)
    raw = prev + 0.01 * g
    # robot 0: clamped to norm 0.01 along raw's direction
    assert np.linalg.norm(integral[0]) == pytest.approx(0.01, rel=1e-12)
    np.testing.assert_allclose(integral[0], 0.01 * raw[0] / np.linalg.norm(raw[0]), rtol=1e-12)
    # robot 1: ‖1e-4 + 0.01·g‖ < 0.01 ⇒ untouched
    assert np.linalg.norm(raw[1]) < 0.01
    np.testing.assert_allclose(integral[1], raw[1], rtol=1e-15)
    # the command uses the clamped integral
    np.testing.assert_allclose(u, 5.5 * g + 0.5 * integral, rtol=1e-14)


def test_integral_unbounded_by_default() -> None:
    assert TABLE1.pi.integral_limit == math.inf
    q = np.array([[0.0, 0.0], [0.3, 0.0]])
    prev = np.array([[300.0, 400.0], [0.0, 0.0]])
    _, integral = pi_control(TABLE1, NO_OBSTACLES, q, prev, ORIGIN, 0.01)
    assert np.linalg.norm(integral[0]) > 499.0


CIRCLE = Obstacles(circle_centers=[[0.0, 0.0]], circle_radii=[1.0])


@pytest.mark.parametrize("repulsion", ["sigma", "unit"])
def test_pi_obstacle_pushes_robot_away_from_circle(repulsion: str) -> None:
    params = _with_pi(repulsion=repulsion)
    q = np.array([[1.3, 0.0]])  # 0.3 m from the surface, < d′ = 0.45
    u, _ = pi_control(params, CIRCLE, q, np.zeros((1, 2)), q[0], 0.01)  # q_ref = q: no γ
    # β-agent at (1, 0): z = (−0.3, 0), σ = 10(√1.009 − 1) ≈ 0.044899, σ/d_β ≈ 0.445683
    # ⇒ ρ_h ≈ ½(1 + cos(π·0.245683/0.8)) ≈ 0.784793, σ₁(σ − d_β) = σ₁(−0.055843) ≈ −0.055756
    # ⇒ φ_β ≈ 0.784793·(−1.055756) ≈ −0.828551 < 0
    # u = K_p^β φ_β n̂ with n̂ = (−0.3, 0)/√1.009 ("sigma") or (−1, 0) ("unit")
    sig = _sn(0.09, 0.1)
    fb = _phi_beta(sig, TABLE1)
    assert fb == pytest.approx(-0.828551, abs=1e-6)
    nx = -0.3 / math.sqrt(1.009) if repulsion == "sigma" else -1.0
    np.testing.assert_allclose(u, [[0.3 * fb * nx, 0.0]], rtol=1e-12, atol=1e-15)
    assert u[0, 0] > 0.0  # away from the obstacle (outward, +x)


def test_pi_obstacle_pushes_robot_away_from_wall() -> None:
    wall = Obstacles(wall_starts=[[-5.0, 0.0]], wall_ends=[[5.0, 0.0]])
    q = np.array([[0.5, -0.2]])  # 0.2 m below the wall
    u, _ = pi_control(TABLE1, wall, q, np.zeros((1, 2)), q[0], 0.01)
    assert u[0, 1] < 0.0
    assert abs(u[0, 0]) < 1e-15


def test_pi_obstacle_no_force_beyond_d_prime() -> None:
    q = np.array([[1.5, 0.0]])  # 0.5 m from the surface > d′ = 0.45
    u, _ = pi_control(TABLE1, CIRCLE, q, np.zeros((1, 2)), q[0], 0.01)
    np.testing.assert_array_equal(u, 0.0)


@pytest.mark.parametrize("repulsion", ["sigma", "unit"])
def test_pi_obstacle_pushes_robot_out_of_circle_it_penetrated(repulsion: str) -> None:
    params = _with_pi(repulsion=repulsion)
    q = np.array([[0.9, 0.0]])  # clearance −0.1 m
    u, _ = pi_control(params, CIRCLE, q, np.zeros((1, 2)), q[0], 0.01)
    assert u[0, 0] > 0.0


@pytest.mark.parametrize("share", [True, False])
def test_pi_shared_obstacle_terms(share: bool) -> None:
    # Robot 0 near the circle, robot 1 its neighbour (0.4 m away, < r) but far from the circle.
    params = _with_pi(kp_alpha=0.0, ki_alpha=0.0, kp_gamma=0.0, share_obstacle_terms=share)
    q = np.array([[1.3, 0.0], [1.7, 0.0]])
    u, _ = pi_control(params, CIRCLE, q, np.zeros((2, 2)), ORIGIN, 0.01)
    own0 = 0.3 * _phi_beta(_sn(0.09, 0.1), TABLE1) * (-0.3 / math.sqrt(1.009))
    # eq. (21): u_i^β = K_p^β(own_i + Σ_{j∈N_i^α} own_j); own_1 = 0 (0.7 m from the surface)
    np.testing.assert_allclose(u[0], [own0, 0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(u[1], [own0 if share else 0.0, 0.0], rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------
# Olfati-Saber law (eq. (9)-(12))
# ---------------------------------------------------------------------------


def test_olfati_saber_consensus_vanishes_for_equal_velocities() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(-0.5, 0.5, size=(6, 2))
    v0 = np.array([0.3, -0.2])
    vel = np.tile(v0, (6, 1))
    with_consensus = olfati_saber_control(TABLE1, NO_OBSTACLES, q, vel, ORIGIN, v0)
    without = olfati_saber_control(_with_os(c2_alpha=0.0), NO_OBSTACLES, q, vel, ORIGIN, v0)
    np.testing.assert_allclose(with_consensus, without, atol=1e-15)
    # and with v_ref = 0 the only velocity dependence is −c₂^γ v0
    at_rest = olfati_saber_control(TABLE1, NO_OBSTACLES, q, np.zeros((6, 2)), ORIGIN, ORIGIN)
    moving = olfati_saber_control(TABLE1, NO_OBSTACLES, q, vel, ORIGIN, ORIGIN)
    np.testing.assert_allclose(moving - at_rest, -2.0 * math.sqrt(0.4) * vel, atol=1e-14)


def test_olfati_saber_consensus_hand_value() -> None:
    # pair at d, velocities (1, 0) and (0, 0): gradient 0, a_01 = ρ_h(d_α/r_α);
    # u_0 = c₂^α a_01 (p_1 − p_0) = 2·a_01·(−1, 0), u_1 = 2·a_01·(1, 0)
    params = _with_os(c1_gamma=0.0, c2_gamma=0.0)
    q = np.array([[0.0, 0.0], [D, 0.0]])
    vel = np.array([[1.0, 0.0], [0.0, 0.0]])
    # d_α/r_α ≈ 0.083700/0.178409 ≈ 0.469146 ⇒ a = ½(1 + cos(π·0.269146/0.8)) ≈ 0.745772
    a01 = _rho(TABLE1.d_alpha / TABLE1.r_alpha, 0.2)
    assert a01 == pytest.approx(0.745772, abs=1e-6)
    u = olfati_saber_control(params, NO_OBSTACLES, q, vel, ORIGIN, ORIGIN)
    np.testing.assert_allclose(u, [[-2 * a01, 0.0], [2 * a01, 0.0]], atol=1e-12)


def test_olfati_saber_navigation_hand_value() -> None:
    q = np.array([[3.0, -1.0]])
    vel = np.array([[0.5, 0.0]])
    u = olfati_saber_control(TABLE1, NO_OBSTACLES, q, vel, np.array([1.0, 1.0]), ORIGIN)
    # −0.4·(2, −2) − 2√0.4·(0.5, 0) = (−0.8 − √0.4, 0.8)
    np.testing.assert_allclose(u, [[-0.8 - math.sqrt(0.4), 0.8]], rtol=1e-14)


def test_olfati_saber_obstacle_pushes_away() -> None:
    q = np.array([[1.3, 0.0]])
    u = olfati_saber_control(TABLE1, CIRCLE, q, np.zeros((1, 2)), q[0], ORIGIN)
    # at rest, on the reference: only c₁^β φ_β n̂ remains, outward
    own = _phi_beta(_sn(0.09, 0.1), TABLE1) * (-0.3 / math.sqrt(1.009))
    np.testing.assert_allclose(u, [[3.0 * own, 0.0]], rtol=1e-12, atol=1e-15)
    assert u[0, 0] > 0.0


def test_olfati_saber_obstacle_damps_normal_velocity() -> None:
    # robot at the reference, moving straight at the circle: β-agent velocity 0,
    # so c₂^β b_ik (0 − p_i) opposes the approach (adds +x on top of the repulsion)
    params = _with_os(c1_gamma=0.0, c2_gamma=0.0)
    q = np.array([[1.3, 0.0]])
    at_rest = olfati_saber_control(params, CIRCLE, q, np.zeros((1, 2)), q[0], ORIGIN)
    moving = olfati_saber_control(params, CIRCLE, q, np.array([[-1.0, 0.0]]), q[0], ORIGIN)
    # b = ρ_h(σ/d_β); extra = c₂^β·b·(0 − (−1)) = 2√3·b
    b = _rho(_sn(0.09, 0.1) / TABLE1.d_beta, 0.2)
    np.testing.assert_allclose(moving - at_rest, [[2 * math.sqrt(3) * b, 0.0]], rtol=1e-12)


# ---------------------------------------------------------------------------
# flocking_command
# ---------------------------------------------------------------------------


def test_flocking_command_olfati_saber_limits_speed() -> None:
    params = _with_os(speed_limit=1.0)
    q = np.array([[100.0, 0.0], [0.0, 100.0], [-50.0, -50.0]])
    state = ControllerState.zeros(3)
    for _ in range(5):
        u, state = flocking_command(params, NO_OBSTACLES, state, q, ORIGIN, ORIGIN, 0.1)
        speed = np.linalg.norm(u, axis=1)
        assert np.all(speed <= 1.0 + 1e-12)
        np.testing.assert_array_equal(state.velocity, u)
    # acc ≈ −0.4·100 = −40 m/s² ⇒ saturated at exactly the limit, pointing home
    np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(u[0], [-1.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(state.integral, 0.0)


def test_flocking_command_olfati_saber_integrates_acceleration() -> None:
    params = _with_os()
    q = np.array([[1.0, 0.0]])
    state = ControllerState(integral=np.zeros((1, 2)), velocity=np.array([[0.1, 0.0]]))
    u, new = flocking_command(params, NO_OBSTACLES, state, q, ORIGIN, ORIGIN, 0.1)
    # acc = −0.4·(1, 0) − 2√0.4·(0.1, 0) ⇒ v = 0.1 + 0.1·acc_x (below the 1 m/s limit)
    acc_x = -0.4 - 2 * math.sqrt(0.4) * 0.1
    np.testing.assert_allclose(u, [[0.1 + 0.1 * acc_x, 0.0]], rtol=1e-14)
    np.testing.assert_array_equal(new.velocity, u)


def test_flocking_command_pi_matches_pi_control() -> None:
    q = np.array([[0.0, 0.0], [0.3, 0.1], [5.0, 5.0]])
    state = ControllerState(integral=np.full((3, 2), 0.01), velocity=np.zeros((3, 2)))
    q_ref = np.array([1.0, 1.0])
    u, new = flocking_command(TABLE1, NO_OBSTACLES, state, q, q_ref, ORIGIN, 0.02)
    u_pi, integral = pi_control(TABLE1, NO_OBSTACLES, q, state.integral, q_ref, 0.02)
    np.testing.assert_array_equal(u, u_pi)
    np.testing.assert_array_equal(new.integral, integral)
    np.testing.assert_array_equal(new.velocity, u)


def test_controller_state_zeros() -> None:
    s = ControllerState.zeros(4)
    assert s.integral.shape == (4, 2) == s.velocity.shape
    assert not s.integral.any() and not s.velocity.any()


def test_gain_defaults_table1() -> None:
    g = PIGains()
    assert (g.kp_alpha, g.ki_alpha, g.kp_beta, g.kp_gamma) == (5.5, 0.5, 0.3, 0.4)
    assert g.nav_limit == (1.75, 1.75)
    assert OlfatiSaberGains().speed_limit > 0
