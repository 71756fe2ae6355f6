"""Tests for the flocking laws (seed paper eq. (9)-(12), (21)-(22); Olfati-Saber 2006; NOTES.md).

The laws are row kernels (robot i and its neighbour list): ``alpha_row`` (α gradient and
velocity consensus), ``pi_alpha_command`` (PI α term and its integral), ``obstacle_row`` and
``shared_obstacle_row`` (β terms), ``navigation`` (saturated γ term), ``olfati_saber_row``
(Olfati-Saber's law, integrated into a speed-limited velocity). Families: equilibrium
(α-gradient vanishes on exact α-lattices at spacing d), sign structure and a hand value of
the pair force, Newton's third law (hypothesis), the kernel == a plain double loop written here
from the formulas (hypothesis), neighbour lists, the "unit" vs "sigma" repulsion, the PI law's
navigation saturation, integral clamp and obstacle push, the Olfati-Saber law's consensus,
obstacle and navigation terms and its speed limit.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from avtflock.model.flocking import (
    FlockingParams,
    FlockingRecord,
    OlfatiSaberGains,
    PIGains,
    alpha_row,
    alpha_sums_pairwise,
    navigation,
    obstacle_row,
    olfati_saber_row,
    pi_alpha_command,
    shared_obstacle_row,
)
from avtflock.model.obstacles import Obstacles

TABLE1 = FlockingParams()  # a = b = 1, ε = 0.1, h = 0.2, d = 0.41, r = 0.6, d′ = 0.45
NO_OBSTACLES = Obstacles()
CIRCLE = Obstacles.from_arrays(circle_centers=[[0.0, 0.0]], circle_radii=[1.0])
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
# Calling the row kernels for every robot
# ---------------------------------------------------------------------------


def _arrays(obstacles: Obstacles) -> tuple[np.ndarray, ...]:
    o = obstacles
    return o.circle_centers, o.circle_radii, o.wall_starts, o.wall_ends


def _others(n: int, i: int) -> np.ndarray:
    return np.array([j for j in range(n) if j != i], dtype=np.int64)


def _alpha(
    params: FlockingParams,
    q: np.ndarray,
    i: int,
    velocity: np.ndarray | None = None,
    neighbours: list[int] | None = None,
) -> tuple[float, float, float, float]:
    """alpha_row of robot i over ``neighbours`` (default: every other robot)."""
    q = np.ascontiguousarray(q, dtype=float)
    vel = np.zeros_like(q) if velocity is None else np.ascontiguousarray(velocity, dtype=float)
    nb = _others(len(q), i) if neighbours is None else np.array(neighbours, dtype=np.int64)
    return alpha_row(q, vel, i, nb, 0, len(nb), params.record())


def _gradients(params: FlockingParams, q: np.ndarray) -> np.ndarray:
    """(N, 2) α gradients Σ_j φ_α n_ij of every robot (all others as neighbours)."""
    return np.array([_alpha(params, q, i)[:2] for i in range(len(q))])


def _own_terms(params: FlockingParams, obstacles: Obstacles, q: np.ndarray) -> np.ndarray:
    q = np.ascontiguousarray(q, dtype=float)
    fr = params.record()
    return np.array([obstacle_row(q, i, *_arrays(obstacles), fr) for i in range(len(q))])


def _pi_command(
    params: FlockingParams,
    obstacles: Obstacles,
    q: np.ndarray,
    integral: np.ndarray,
    q_ref: np.ndarray,
    dt: float,
) -> np.ndarray:
    """Eq. (21) from its kernels: u_i = u^α_i + K_p^β u^β_i − sat(K_p^γ (q_i − q_d)), every
    other robot a neighbour. ``integral`` is updated in place."""
    q = np.ascontiguousarray(q, dtype=float)
    fr = params.record()
    own = _own_terms(params, obstacles, q)
    u = np.zeros_like(q)
    for i in range(len(q)):
        nb = _others(len(q), i)
        gx, gy, _, _ = alpha_row(q, np.zeros_like(q), i, nb, 0, len(nb), fr)
        ax, ay = pi_alpha_command(gx, gy, integral, i, dt, fr)
        bx, by = shared_obstacle_row(own, q, i, nb, 0, len(nb), fr)
        nx, ny = navigation(q[i, 0], q[i, 1], q_ref[0], q_ref[1], fr)
        u[i] = (ax + fr.kp_beta * bx - nx, ay + fr.kp_beta * by - ny)
    return u


def _os_velocity(
    params: FlockingParams,
    q: np.ndarray,
    vel: np.ndarray,
    i: int,
    q_ref: np.ndarray = ORIGIN,
    v_ref: np.ndarray = ORIGIN,
    dt: float = 0.1,
    obstacles: Obstacles = NO_OBSTACLES,
) -> np.ndarray:
    """Robot i's commanded velocity under Olfati-Saber's law, its α acceleration
    c₁^α Σ_j φ_α n_ij + c₂^α Σ_j a_ij (p_j − p_i) (eq. (10)) from alpha_row."""
    q = np.ascontiguousarray(q, dtype=float)
    vel = np.ascontiguousarray(vel, dtype=float)
    fr = params.record()
    gx, gy, cx, cy = _alpha(params, q, i, vel)
    ax = fr.c1_alpha * gx + fr.c2_alpha * cx
    ay = fr.c1_alpha * gy + fr.c2_alpha * cy
    return np.array(
        olfati_saber_row(
            q, vel, i, ax, ay, *_arrays(obstacles), q_ref[0], q_ref[1], v_ref[0], v_ref[1], dt, fr
        )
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


def _pair_force(p: FlockingParams, qi, qj, repulsion: str) -> tuple[float, float]:
    """φ_α(‖q_j − q_i‖_σ) n_ij on robot i from robot j."""
    zx, zy = qj[0] - qi[0], qj[1] - qi[1]
    sq = zx * zx + zy * zy
    f = _phi_alpha(_sn(sq, p.epsilon), p)
    if repulsion == "unit" and f < 0.0:
        dist = math.sqrt(sq)
        nx, ny = (zx / dist, zy / dist) if dist > 0 else (0.0, 0.0)
    else:
        scale = math.sqrt(1.0 + p.epsilon * sq)
        nx, ny = zx / scale, zy / scale
    return f * nx, f * ny


def _loop_alpha_gradient(p: FlockingParams, q: np.ndarray, repulsion: str) -> np.ndarray:
    n = len(q)
    out = np.zeros((n, 2))
    for i in range(n):
        for j in range(n):
            if i != j:
                out[i] += _pair_force(p, q[i], q[j], repulsion)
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
# Derived lengths and the compiled record
# ---------------------------------------------------------------------------


def test_table1_sigma_lengths() -> None:
    # r_α = 10(√(1 + 0.1·0.36) − 1) = 10(√1.036 − 1) ≈ 0.178409
    assert TABLE1.r_alpha == pytest.approx(10 * (math.sqrt(1.036) - 1), rel=1e-12)
    # d_α = 10(√1.01681 − 1) ≈ 0.083700
    assert TABLE1.d_alpha == pytest.approx(10 * (math.sqrt(1.01681) - 1), rel=1e-12)
    # d_β = 10(√1.02025 − 1) ≈ 0.100743
    assert TABLE1.d_beta == pytest.approx(10 * (math.sqrt(1.02025) - 1), rel=1e-12)
    assert TABLE1.pi.kp_gamma == 0.4  # NOTES.md item 4: K_p^γ, not K_p^α, in the saturation
    fr = TABLE1.record()
    assert (fr.r_alpha, fr.d_alpha, fr.d_beta) == (TABLE1.r_alpha, TABLE1.d_alpha, TABLE1.d_beta)


def test_record_flattens_params_and_flags() -> None:
    params = FlockingParams(
        controller="olfati-saber",
        r_obstacle=0.7,
        pi=PIGains(repulsion="unit", share_obstacle_terms=False, nav_limit=(1.0, 2.0)),
        olfati_saber=OlfatiSaberGains(speed_limit=0.5),
    )
    fr = params.record()
    assert isinstance(fr, FlockingRecord)
    assert (fr.pi_law, fr.unit_repulsion, fr.share_obstacle_terms) == (False, True, False)
    assert (fr.nav_x, fr.nav_y, fr.integral_limit) == (1.0, 2.0, math.inf)
    assert (fr.r, fr.r_obstacle, fr.speed_limit) == (0.6, 0.7, 0.5)
    assert (fr.kp_alpha, fr.ki_alpha, fr.kp_beta, fr.kp_gamma) == (5.5, 0.5, 0.3, 0.4)
    assert (fr.c1_alpha, fr.c2_alpha, fr.c1_beta, fr.c1_gamma) == (1.0, 2.0, 3.0, 0.4)
    assert fr.c2_beta == pytest.approx(2 * math.sqrt(3), rel=1e-15)
    assert fr.c2_gamma == pytest.approx(2 * math.sqrt(0.4), rel=1e-15)
    default = TABLE1.record()
    assert default.pi_law and not default.unit_repulsion and default.share_obstacle_terms


# ---------------------------------------------------------------------------
# Equilibrium on exact lattices
# ---------------------------------------------------------------------------


def test_alpha_gradient_zero_for_pair_at_d() -> None:
    q = np.array([[0.0, 0.0], [D, 0.0]])
    assert np.max(np.abs(_gradients(TABLE1, q))) <= 1e-12
    # rotated and translated
    c, s = math.cos(0.7), math.sin(0.7)
    q2 = np.array([[1.0, -2.0], [1.0 + D * c, -2.0 + D * s]])
    assert np.max(np.abs(_gradients(TABLE1, q2))) <= 1e-12


def test_alpha_gradient_zero_for_equilateral_triangle() -> None:
    q = np.array([[0.0, 0.0], [D, 0.0], [D / 2, D * math.sqrt(3) / 2]])
    for repulsion in ("sigma", "unit"):
        assert np.max(np.abs(_gradients(_with_pi(repulsion=repulsion), q))) <= 1e-12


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
    assert np.max(np.abs(_gradients(TABLE1, q))) <= 1e-12


def test_pi_command_zero_on_lattice_without_navigation() -> None:
    params = _with_pi(kp_gamma=0.0)
    q = _hex_patch(D, rings=1)
    integral = np.zeros_like(q)
    u = _pi_command(params, NO_OBSTACLES, q, integral, ORIGIN, 0.01)
    assert np.max(np.abs(u)) <= 1e-12
    assert np.max(np.abs(integral)) <= 1e-14


# ---------------------------------------------------------------------------
# Pair force: signs, hand value, Newton's third law, neighbour lists
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("distance", "sign"),
    [(0.1, -1), (0.3, -1), (0.40, -1), (0.42, 1), (0.5, 1), (0.59, 1)],
)
def test_pair_force_signs(distance: float, sign: int) -> None:
    # robot 0 at the origin, robot 1 on +x. Repulsive (sign −1): robot 0 pushed to −x,
    # robot 1 to +x. Attractive (+1): robot 0 pulled to +x, robot 1 to −x.
    q = np.array([[0.0, 0.0], [distance, 0.0]])
    g = _gradients(TABLE1, q)
    assert np.sign(g[0, 0]) == sign
    assert np.sign(g[1, 0]) == -sign
    np.testing.assert_array_equal(g[:, 1], 0.0)


@pytest.mark.parametrize("distance", [0.6, 0.61, 0.71, 3.0])
def test_pair_force_zero_beyond_range(distance: float) -> None:
    q = np.array([[0.0, 0.0], [distance, 0.0]])
    assert np.max(np.abs(_gradients(TABLE1, q))) <= 1e-16


def test_pair_force_hand_value() -> None:
    # distance 0.5: σ = 10(√1.025 − 1) ≈ 0.124228; σ/r_α ≈ 0.124228/0.178409 ≈ 0.696314;
    # ρ = ½(1 + cos(π(0.696314 − 0.2)/0.8)) ≈ 0.315364; φ = σ₁(σ − d_α) = σ₁(0.040528) ≈ 0.040495;
    # n = 0.5/√1.025 ≈ 0.493865 ⇒ force on robot 0 ≈ 0.315364·0.040495·0.493865 ≈ 0.006307 (+x)
    sig = 10 * (math.sqrt(1.025) - 1)
    rho = 0.5 * (1 + math.cos(math.pi * (sig / TABLE1.r_alpha - 0.2) / 0.8))
    phi = _s1(sig - TABLE1.d_alpha)
    expected = rho * phi * 0.5 / math.sqrt(1.025)
    assert expected == pytest.approx(0.006307, abs=1e-6)
    g = _gradients(TABLE1, np.array([[0.0, 0.0], [0.5, 0.0]]))
    np.testing.assert_allclose(g, [[expected, 0.0], [-expected, 0.0]], rtol=1e-12)


def test_alpha_row_sums_only_the_listed_neighbours() -> None:
    q = np.ascontiguousarray([[0.0, 0.0], [0.5, 0.0], [0.0, -0.3]])
    f01 = _pair_force(TABLE1, q[0], q[1], "sigma")  # attraction along +x
    f02 = _pair_force(TABLE1, q[0], q[2], "sigma")  # repulsion along +y
    assert f01[0] > 0.0 and f02[1] > 0.0
    np.testing.assert_allclose(_alpha(TABLE1, q, 0)[:2], np.add(f01, f02), rtol=1e-12)
    np.testing.assert_allclose(_alpha(TABLE1, q, 0, neighbours=[2])[:2], f02, rtol=1e-12)
    # the slice [start, stop) of a longer list
    fr = TABLE1.record()
    nb = np.array([2, 1, 2], dtype=np.int64)
    out = alpha_row(q, np.zeros_like(q), 0, nb, 1, 2, fr)
    np.testing.assert_allclose(out[:2], f01, rtol=1e-12)
    assert alpha_row(q, np.zeros_like(q), 0, nb, 1, 1, fr) == (0.0, 0.0, 0.0, 0.0)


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
    g = _gradients(_with_pi(params, repulsion=repulsion), q)
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g.sum(axis=0), 0.0, atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(q=swarm, params=param_sets, repulsion=st.sampled_from(["sigma", "unit"]))
def test_alpha_gradient_equals_double_loop(
    q: np.ndarray, params: FlockingParams, repulsion: str
) -> None:
    np.testing.assert_allclose(
        _gradients(_with_pi(params, repulsion=repulsion), q),
        _loop_alpha_gradient(params, q, repulsion),
        rtol=0,
        atol=1e-12,
    )


def _symmetric_lists(q: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Each robot's neighbours within ``radius`` (all others if inf), increasing index."""
    n = len(q)
    d2 = ((q[None, :, :] - q[:, None, :]) ** 2).sum(axis=2)
    rows = [[j for j in range(n) if j != i and d2[i, j] <= radius * radius] for i in range(n)]
    starts = np.cumsum([0] + [len(r) for r in rows]).astype(np.int64)
    flat = np.array([j for r in rows for j in r], dtype=np.int64)
    return flat, starts


@settings(max_examples=150, deadline=None)
@given(
    q=swarm,
    params=param_sets,
    law=st.sampled_from(["pi", "olfati-saber"]),
    repulsion=st.sampled_from(["sigma", "unit"]),
    radius=st.sampled_from([math.inf, 0.6, 0.3]),
    seed=st.integers(0, 2**16),
)
def test_pairwise_alpha_sums_equal_rows_bit_for_bit(
    q: np.ndarray, params: FlockingParams, law: str, repulsion: str, radius: float, seed: int
) -> None:
    """alpha_sums_pairwise over any block of robots (each pair inside it once, the negated
    terms to the other robot) gives each of its robots exactly alpha_row's four sums — not
    to a tolerance: the loop's results must not depend on how robots are split into blocks
    (threads)."""
    p = dataclasses.replace(
        params, controller=law, pi=dataclasses.replace(params.pi, repulsion=repulsion)
    )
    fr = p.record()
    q = np.ascontiguousarray(q)
    vel = np.random.default_rng(seed).normal(size=q.shape)
    nb, starts = _symmetric_lists(q, radius)
    rows = np.array([alpha_row(q, vel, i, nb, starts[i], starts[i + 1], fr) for i in range(len(q))])
    n = len(q)
    cut = np.random.default_rng(seed + 1).integers(0, n + 1, size=2)
    for lo, hi in [
        (0, n),
        (0, int(cut.min())),
        (int(cut.min()), int(cut.max())),
        (int(cut.max()), n),
    ]:
        out = np.full((n, 4), 7.0)  # (every entry of the block is written: 7.0 is no sum)
        alpha_sums_pairwise(q, vel, nb, starts, out, lo, hi, fr)  # one block of robots
        assert np.array_equal(out[lo:hi], rows[lo:hi])  # bit for bit
        assert (out[:lo] == 7.0).all() and (out[hi:] == 7.0).all()  # only its own rows


def test_alpha_gradient_permutation_equivariant() -> None:
    rng = np.random.default_rng(3)
    q = rng.uniform(-0.8, 0.8, size=(9, 2))
    perm = rng.permutation(9)
    np.testing.assert_allclose(_gradients(TABLE1, q[perm]), _gradients(TABLE1, q)[perm], atol=1e-15)


# ---------------------------------------------------------------------------
# "unit" vs "sigma" repulsion direction
# ---------------------------------------------------------------------------

# φ_α(≈0) = ρ_h(0)·σ₁(−d_α) = −d_α/√(1 + d_α²) ≈ −0.0834081 (Table 1): the largest repulsion.
MAX_REPULSION = TABLE1.d_alpha / math.sqrt(1.0 + TABLE1.d_alpha**2)
CONTACT = np.array([[0.0, 0.0], [1e-6, 0.0]])


def test_unit_repulsion_does_not_vanish_at_contact() -> None:
    params = _with_pi(repulsion="unit", kp_gamma=0.0)
    g = _gradients(params, CONTACT)
    assert MAX_REPULSION == pytest.approx(0.0834081, abs=1e-7)
    # |φ_α(σ(1e-6))| · 1 ≈ 0.0834; robot 0 pushed to −x
    assert np.linalg.norm(g[0]) == pytest.approx(MAX_REPULSION, rel=1e-9)
    assert g[0, 0] < 0.0 < g[1, 0]
    # through the PI law, K_p^α = 5.5: ‖u‖ ≈ 5.5·0.0834 ≈ 0.459 > 0.1
    u = _pi_command(params, NO_OBSTACLES, CONTACT, np.zeros((2, 2)), ORIGIN, 0.01)
    assert np.linalg.norm(u[0]) > 0.1


def test_sigma_repulsion_vanishes_at_contact() -> None:
    params = _with_pi(repulsion="sigma", kp_gamma=0.0)
    g = _gradients(params, CONTACT)
    # |φ_α|·‖n‖ ≈ 0.0834·1e-6
    assert np.linalg.norm(g[0]) == pytest.approx(MAX_REPULSION * 1e-6, rel=1e-6)
    assert np.linalg.norm(g[0]) < 1e-6
    u = _pi_command(params, NO_OBSTACLES, CONTACT, np.zeros((2, 2)), ORIGIN, 0.01)
    assert np.linalg.norm(u[0]) < 1e-5


def test_olfati_saber_law_always_uses_sigma_gradient() -> None:
    # unit repulsion is a PI-law option: Olfati-Saber's α term keeps the σ-gradient
    params = _with_os(_with_pi(repulsion="unit"))
    g = _gradients(params, CONTACT)
    assert np.linalg.norm(g[0]) == pytest.approx(MAX_REPULSION * 1e-6, rel=1e-6)


def test_unit_and_sigma_agree_when_attractive() -> None:
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.25, 0.45]])  # all pairs in (d, r)
    np.testing.assert_array_equal(_gradients(_with_pi(repulsion="unit"), q), _gradients(TABLE1, q))


def test_coincident_robots_give_finite_force() -> None:
    q = np.array([[0.3, 0.3], [0.3, 0.3], [0.0, 0.0]])
    for repulsion in ("sigma", "unit"):
        assert np.all(np.isfinite(_gradients(_with_pi(repulsion=repulsion), q)))


# ---------------------------------------------------------------------------
# PI law (eq. (21)-(22))
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("offset", "expected"),
    [
        ((100.0, 100.0), (1.75, 1.75)),
        ((-100.0, -100.0), (-1.75, -1.75)),
        ((100.0, -5.0), (1.75, -1.75)),
    ],
)
def test_navigation_saturates_per_axis(
    offset: tuple[float, float], expected: tuple[float, float]
) -> None:
    # K_p^γ·100 = 40 and K_p^γ·5 = 2 exceed 1.75 on each axis ⇒ saturated at exactly ±1.75
    q_ref = (1.0, -2.0)
    b = (q_ref[0] + offset[0], q_ref[1] + offset[1])
    assert navigation(b[0], b[1], q_ref[0], q_ref[1], TABLE1.record()) == expected


def test_navigation_linear_inside_and_asymmetric_limits() -> None:
    fr = _with_pi(nav_limit=(1.0, 2.0)).record()
    q = [(1.0, -2.0), (-100.0, 100.0), (200.0, 3.0)]
    u = [tuple(-c for c in navigation(x, y, 0.0, 0.0, fr)) for x, y in q]
    # robots far apart: no α term. Robot 0: −0.4·(1, −2) = (−0.4, 0.8), inside the limits.
    # Robot 1: −sat(−40, 40) = (1, −2). Robot 2: −sat(80, 1.2) = (−1, −1.2).
    np.testing.assert_allclose(u, [[-0.4, 0.8], [1.0, -2.0], [-1.0, -1.2]], rtol=1e-15)


def test_pi_integral_accumulates_and_enters_command() -> None:
    fr = TABLE1.record()
    q = np.array([[0.0, 0.0], [0.3, 0.0]])
    g = _gradients(TABLE1, q)
    prev = np.array([[0.1, -0.2], [0.0, 0.3]])
    integral = prev.copy()
    u = np.array([pi_alpha_command(g[i, 0], g[i, 1], integral, i, 0.05, fr) for i in range(2)])
    # ∫ ← ∫ + g·dt (in place); u = K_p^α g + K_i^α ∫ = 5.5 g + 0.5 ∫
    np.testing.assert_allclose(integral, prev + 0.05 * g, rtol=1e-15)
    np.testing.assert_allclose(u, 5.5 * g + 0.5 * (prev + 0.05 * g), rtol=1e-14)


def test_pi_alpha_command_updates_only_robot_i() -> None:
    fr = TABLE1.record()
    integral = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    pi_alpha_command(10.0, -10.0, integral, 1, 0.1, fr)
    np.testing.assert_array_equal(integral, [[1.0, 2.0], [4.0, 3.0], [5.0, 6.0]])


def test_integral_limit_clamps_norm() -> None:
    fr = _with_pi(integral_limit=0.01, kp_gamma=0.0).record()
    q = np.array([[0.0, 0.0], [0.3, 0.0]])
    g = _gradients(TABLE1, q)
    prev = np.array([[3.0, 4.0], [1e-4, 0.0]])  # robot 0 far above the bound, robot 1 below
    integral = prev.copy()
    u = np.array([pi_alpha_command(g[i, 0], g[i, 1], integral, i, 0.01, fr) for i in range(2)])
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
    integral = np.array([[300.0, 400.0], [0.0, 0.0]])
    g = _gradients(TABLE1, np.array([[0.0, 0.0], [0.3, 0.0]]))
    pi_alpha_command(g[0, 0], g[0, 1], integral, 0, 0.01, TABLE1.record())
    assert np.linalg.norm(integral[0]) > 499.0


@pytest.mark.parametrize("repulsion", ["sigma", "unit"])
def test_pi_obstacle_pushes_robot_away_from_circle(repulsion: str) -> None:
    params = _with_pi(repulsion=repulsion)
    q = np.array([[1.3, 0.0]])  # 0.3 m from the surface, < d′ = 0.45
    # β-agent at (1, 0): z = (−0.3, 0), σ = 10(√1.009 − 1) ≈ 0.044899, σ/d_β ≈ 0.445683
    # ⇒ ρ_h ≈ ½(1 + cos(π·0.245683/0.8)) ≈ 0.784793, σ₁(σ − d_β) = σ₁(−0.055843) ≈ −0.055756
    # ⇒ φ_β ≈ 0.784793·(−1.055756) ≈ −0.828551 < 0
    # u = K_p^β φ_β n̂ with n̂ = (−0.3, 0)/√1.009 ("sigma") or (−1, 0) ("unit")
    sig = _sn(0.09, 0.1)
    fb = _phi_beta(sig, TABLE1)
    assert fb == pytest.approx(-0.828551, abs=1e-6)
    nx = -0.3 / math.sqrt(1.009) if repulsion == "sigma" else -1.0
    u = params.pi.kp_beta * _own_terms(params, CIRCLE, q)
    np.testing.assert_allclose(u, [[0.3 * fb * nx, 0.0]], rtol=1e-12, atol=1e-15)
    assert u[0, 0] > 0.0  # away from the obstacle (outward, +x)
    # and through eq. (21), with q_ref = q (no γ term) and no neighbours: the same command
    u21 = _pi_command(params, CIRCLE, q, np.zeros((1, 2)), q[0], 0.01)
    np.testing.assert_allclose(u21, [[0.3 * fb * nx, 0.0]], rtol=1e-12, atol=1e-15)


def test_pi_obstacle_pushes_robot_away_from_wall() -> None:
    wall = Obstacles.from_arrays(wall_starts=[[-5.0, 0.0]], wall_ends=[[5.0, 0.0]])
    own = _own_terms(TABLE1, wall, np.array([[0.5, -0.2]]))  # 0.2 m below the wall
    assert own[0, 1] < 0.0
    assert abs(own[0, 0]) < 1e-15
    # hand value: z = (0, 0.2), σ = 10(√1.004 − 1); "sigma" direction z/√1.004
    expected = _phi_beta(_sn(0.04, 0.1), TABLE1) * 0.2 / math.sqrt(1.004)
    assert own[0, 1] == pytest.approx(expected, rel=1e-12)


def test_pi_obstacle_no_force_beyond_d_prime() -> None:
    own = _own_terms(TABLE1, CIRCLE, np.array([[1.5, 0.0]]))  # 0.5 m from the surface > d′
    np.testing.assert_array_equal(own, 0.0)


@pytest.mark.parametrize("repulsion", ["sigma", "unit"])
def test_pi_obstacle_pushes_robot_out_of_circle_it_penetrated(repulsion: str) -> None:
    own = _own_terms(_with_pi(repulsion=repulsion), CIRCLE, np.array([[0.9, 0.0]]))
    # clearance −0.1 m: the β-agent (1, 0) is ahead of the robot, the push points out (+x)
    assert own[0, 0] > 0.0
    assert own[0, 1] == 0.0


@settings(max_examples=150, deadline=None)
@given(
    x=st.floats(-2.0, 2.0),
    y=st.floats(-2.0, 2.0),
    repulsion=st.sampled_from(["sigma", "unit"]),
)
def test_obstacle_term_points_out_of_the_obstacle(x: float, y: float, repulsion: str) -> None:
    # φ_β ≤ 0 times the direction into the obstacle: the term is ≥ 0 along the outward normal
    # (the robot minus the closest point of the obstacle, or minus the centre of a circle),
    # parallel to it, and 0 once the robot is d′ or more from the surface.
    # circle_beta_agent clamps ‖q − y‖ at 1e-12 m (no division by 0): closer to the centre
    # the β-agent is not on the circle, so keep away from it
    assume(math.hypot(x, y) > 1e-9)
    params = _with_pi(repulsion=repulsion)
    q = np.array([[x, y]])
    gx, gy = _own_terms(params, CIRCLE, q)[0]
    assert gx * x + gy * y >= 0.0
    assert abs(gx * y - gy * x) <= 1e-12 * (1.0 + math.hypot(gx, gy))
    if abs(math.hypot(x, y) - 1.0) > TABLE1.d_obstacle + 1e-9:
        assert (gx, gy) == (0.0, 0.0)
    wall = Obstacles.from_arrays(wall_starts=[[-1.0, 0.5]], wall_ends=[[1.0, 0.5]])
    fx = min(max(x, -1.0), 1.0)  # closest point of the wall: (clamped x, 0.5)
    wx, wy = _own_terms(params, wall, q)[0]
    assert wx * (x - fx) + wy * (y - 0.5) >= 0.0
    assert abs(wx * (y - 0.5) - wy * (x - fx)) <= 1e-12 * (1.0 + math.hypot(wx, wy))
    if math.hypot(x - fx, y - 0.5) > TABLE1.d_obstacle + 1e-9:
        assert (wx, wy) == (0.0, 0.0)


@pytest.mark.parametrize("share", [True, False])
def test_pi_shared_obstacle_terms(share: bool) -> None:
    # Robot 0 near the circle, robot 1 its neighbour (0.4 m away, < r) but far from the circle.
    params = _with_pi(kp_alpha=0.0, ki_alpha=0.0, kp_gamma=0.0, share_obstacle_terms=share)
    q = np.array([[1.3, 0.0], [1.7, 0.0]])
    own0 = 0.3 * _phi_beta(_sn(0.09, 0.1), TABLE1) * (-0.3 / math.sqrt(1.009))
    # eq. (21): u_i^β = K_p^β(own_i + Σ_{j∈N_i^α} own_j); own_1 = 0 (0.7 m from the surface)
    own = _own_terms(params, CIRCLE, q)
    np.testing.assert_array_equal(own[1], 0.0)
    fr = params.record()
    # each robot's neighbour list is the other robot
    beta = [shared_obstacle_row(own, q, i, np.array([1 - i]), 0, 1, fr) for i in range(2)]
    u = fr.kp_beta * np.array(beta)
    np.testing.assert_allclose(u[0], [own0, 0.0], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(u[1], [own0 if share else 0.0, 0.0], rtol=1e-12, atol=1e-15)
    # the whole of eq. (21) with these gains is the β term alone
    u21 = _pi_command(params, CIRCLE, q, np.zeros((2, 2)), ORIGIN, 0.01)
    np.testing.assert_allclose(u21, u, rtol=1e-12, atol=1e-15)


def test_shared_obstacle_terms_only_from_neighbours_within_r() -> None:
    # robot 1 is 0.4 m from robot 0 (< r = 0.6), robot 2 0.7 m (> r); robot 3 near but unlisted
    q = np.ascontiguousarray([[0.0, 0.0], [0.4, 0.0], [0.0, 0.7], [0.1, 0.1]])
    own = np.array([[1.0, 2.0], [10.0, 20.0], [100.0, 200.0], [1000.0, 2000.0]])
    nb = np.array([1, 2], dtype=np.int64)
    fr = TABLE1.record()
    assert shared_obstacle_row(own, q, 0, nb, 0, 2, fr) == (11.0, 22.0)
    no_share = _with_pi(share_obstacle_terms=False).record()
    assert shared_obstacle_row(own, q, 0, nb, 0, 2, no_share) == (1.0, 2.0)


# ---------------------------------------------------------------------------
# Olfati-Saber law (eq. (9)-(12)): commanded velocity p_i + u_i dt, speed-limited
# ---------------------------------------------------------------------------

OS = _with_os(speed_limit=100.0)  # a limit that no test below reaches, unless it sets one


def test_olfati_saber_consensus_vanishes_for_equal_velocities() -> None:
    rng = np.random.default_rng(7)
    q = rng.uniform(-0.5, 0.5, size=(6, 2))
    v0 = np.array([0.3, -0.2])
    vel = np.tile(v0, (6, 1))
    for i in range(6):
        gx, gy, cx, cy = _alpha(OS, q, i, vel)
        assert abs(cx) <= 1e-15 and abs(cy) <= 1e-15
        assert (gx, gy) == _alpha(OS, q, i)[:2]  # the gradient ignores velocities
    # with v_ref = 0 the only velocity dependence is p_i − dt·c₂^γ p_i
    dt = 0.1
    at_rest = np.array([_os_velocity(OS, q, np.zeros((6, 2)), i, dt=dt) for i in range(6)])
    moving = np.array([_os_velocity(OS, q, vel, i, dt=dt) for i in range(6)])
    np.testing.assert_allclose(moving - at_rest, (1 - dt * 2.0 * math.sqrt(0.4)) * vel, atol=1e-14)


def test_olfati_saber_consensus_hand_value() -> None:
    # pair at d, velocities (1, 0) and (0, 0): gradient 0, a_01 = ρ_h(d_α/r_α);
    # u_0 = c₂^α a_01 (p_1 − p_0) = 2·a_01·(−1, 0), u_1 = 2·a_01·(1, 0)
    params = _with_os(c1_gamma=0.0, c2_gamma=0.0)
    q = np.array([[0.0, 0.0], [D, 0.0]])
    vel = np.array([[1.0, 0.0], [0.0, 0.0]])
    # d_α/r_α ≈ 0.083700/0.178409 ≈ 0.469146 ⇒ a = ½(1 + cos(π·0.269146/0.8)) ≈ 0.745772
    a01 = _rho(TABLE1.d_alpha / TABLE1.r_alpha, 0.2)
    assert a01 == pytest.approx(0.745772, abs=1e-6)
    rows = np.array([_alpha(params, q, i, vel) for i in range(2)])
    assert np.max(np.abs(rows[:, :2])) <= 1e-12
    np.testing.assert_allclose(2.0 * rows[:, 2:], [[-2 * a01, 0.0], [2 * a01, 0.0]], atol=1e-12)
    # integrated over dt = 0.1: v_0 = 1 − 0.2·a_01, v_1 = 0.2·a_01 (below the 1 m/s limit)
    v = np.array([_os_velocity(params, q, vel, i) for i in range(2)])
    np.testing.assert_allclose(v, [[1.0 - 0.2 * a01, 0.0], [0.2 * a01, 0.0]], atol=1e-12)


def test_olfati_saber_navigation_hand_value() -> None:
    q = np.array([[3.0, -1.0]])
    vel = np.array([[0.5, 0.0]])
    v = _os_velocity(_with_os(), q, vel, 0, q_ref=np.array([1.0, 1.0]), dt=0.1)
    # u = −0.4·(2, −2) − 2√0.4·(0.5, 0) = (−0.8 − √0.4, 0.8); v = (0.5, 0) + 0.1·u, ‖v‖ < 1
    acc = np.array([-0.8 - math.sqrt(0.4), 0.8])
    np.testing.assert_allclose(v, np.array([0.5, 0.0]) + 0.1 * acc, rtol=1e-14)


def test_olfati_saber_obstacle_pushes_away() -> None:
    q = np.array([[1.3, 0.0]])
    v = _os_velocity(_with_os(), q, np.zeros((1, 2)), 0, q_ref=q[0], obstacles=CIRCLE)
    # at rest, on the reference: only c₁^β φ_β n̂ remains, outward: v = dt·3·own
    own = _phi_beta(_sn(0.09, 0.1), TABLE1) * (-0.3 / math.sqrt(1.009))
    np.testing.assert_allclose(v, [0.1 * 3.0 * own, 0.0], rtol=1e-12, atol=1e-15)
    assert v[0] > 0.0


def test_olfati_saber_obstacle_damps_normal_velocity() -> None:
    # robot at the reference, moving straight at the circle: β-agent velocity 0,
    # so c₂^β b_ik (0 − p_i) opposes the approach (adds +x on top of the repulsion)
    params = _with_os(c1_gamma=0.0, c2_gamma=0.0)
    q = np.array([[1.3, 0.0]])
    at_rest = _os_velocity(params, q, np.zeros((1, 2)), 0, obstacles=CIRCLE)
    moving = _os_velocity(params, q, np.array([[-1.0, 0.0]]), 0, obstacles=CIRCLE)
    # b = ρ_h(σ/d_β); extra acceleration = c₂^β·b·(0 − (−1)) = 2√3·b, over dt = 0.1
    b = _rho(_sn(0.09, 0.1) / TABLE1.d_beta, 0.2)
    np.testing.assert_allclose(
        moving - at_rest, [-1.0 + 0.1 * 2 * math.sqrt(3) * b, 0.0], rtol=1e-12
    )


def test_olfati_saber_obstacle_does_not_damp_motion_along_a_wall() -> None:
    # the β-agent of a wall slides with the robot's tangential velocity: p̂ − p = 0
    params = _with_os(c1_gamma=0.0, c2_gamma=0.0)
    wall = Obstacles.from_arrays(wall_starts=[[-5.0, 0.0]], wall_ends=[[5.0, 0.0]])
    q = np.array([[0.5, -0.2]])
    at_rest = _os_velocity(params, q, np.zeros((1, 2)), 0, obstacles=wall)
    along = _os_velocity(params, q, np.array([[0.3, 0.0]]), 0, obstacles=wall)
    np.testing.assert_allclose(along - at_rest, [0.3, 0.0], rtol=1e-14)
    assert at_rest[1] < 0.0  # pushed away from the wall (−y)


def test_olfati_saber_limits_speed() -> None:
    params = _with_os(speed_limit=1.0)
    q = np.array([[100.0, 0.0], [0.0, 100.0], [-50.0, -50.0]])
    vel = np.zeros((3, 2))
    for _ in range(5):
        vel = np.array([_os_velocity(params, q, vel, i) for i in range(3)])
        assert np.all(np.linalg.norm(vel, axis=1) <= 1.0 + 1e-12)
    # acc ≈ −0.4·100 = −40 m/s² ⇒ saturated at exactly the limit, pointing home
    np.testing.assert_allclose(np.linalg.norm(vel, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(vel[0], [-1.0, 0.0], atol=1e-9)


def test_olfati_saber_integrates_acceleration() -> None:
    q = np.array([[1.0, 0.0]])
    v = _os_velocity(_with_os(), q, np.array([[0.1, 0.0]]), 0, dt=0.1)
    # acc = −0.4·(1, 0) − 2√0.4·(0.1, 0) ⇒ v = 0.1 + 0.1·acc_x (below the 1 m/s limit)
    acc_x = -0.4 - 2 * math.sqrt(0.4) * 0.1
    np.testing.assert_allclose(v, [0.1 + 0.1 * acc_x, 0.0], rtol=1e-14)


coord = st.floats(-3.0, 3.0)


@settings(max_examples=150, deadline=None)
@given(
    q=arrays(np.float64, (3, 2), elements=coord),
    vel=arrays(np.float64, (3, 2), elements=st.floats(-5.0, 5.0)),
    acc=st.tuples(st.floats(-100.0, 100.0), st.floats(-100.0, 100.0)),
    ref=st.tuples(coord, coord, coord, coord),
    dt=st.floats(0.001, 1.0),
    limit=st.floats(0.1, 3.0),
)
def test_olfati_saber_speed_never_exceeds_limit(q, vel, acc, ref, dt, limit) -> None:
    params = _with_os(speed_limit=limit)
    obstacles = Obstacles.from_arrays(
        circle_centers=[[0.0, 0.0]],
        circle_radii=[1.0],
        wall_starts=[[-3, 1.5]],
        wall_ends=[[3, 1.5]],
    )
    v = olfati_saber_row(q, vel, 0, acc[0], acc[1], *_arrays(obstacles), *ref, dt, params.record())
    assert math.hypot(*v) <= limit * (1.0 + 1e-12)
    assert all(math.isfinite(c) for c in v)


# ---------------------------------------------------------------------------
# Gains
# ---------------------------------------------------------------------------


def test_gain_defaults_table1() -> None:
    g = PIGains()
    assert (g.kp_alpha, g.ki_alpha, g.kp_beta, g.kp_gamma) == (5.5, 0.5, 0.3, 0.4)
    assert g.nav_limit == (1.75, 1.75)
    assert OlfatiSaberGains().speed_limit > 0
