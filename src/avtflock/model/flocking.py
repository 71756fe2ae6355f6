"""Flocking laws: the paper's PI form (eq. (21)-(22)) and Olfati-Saber's form (eq. (9)-(12)).

Controllers see only what robots know: ``positions`` here are the robots' own beliefs
(GPS fixes or estimates) as broadcast to their neighbours, never the true positions.
All terms are computed for all robots at once over ``(N, N)`` pair arrays.

References
----------
Seed paper §3.2 eq. (9)-(12) and §4.4 eq. (21)-(22); Olfati-Saber (2006) Algorithm 2,
eq. (23)-(25) and §VII; NOTES.md items 1, 4, 5.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from avtflock.model.geometry import (
    bump,
    phi_alpha,
    phi_beta,
    sigma_norm_of_distance_sq,
    sigma_norm_scalar,
)
from avtflock.model.obstacles import (
    Obstacles,
    inside_obstacles,
    project_on_obstacles,
    project_velocity_on_obstacles,
)

FloatArray = NDArray[np.float64]
ControllerKind = Literal["pi", "olfati-saber"]
RepulsionDirection = Literal["sigma", "unit"]


@dataclass(frozen=True)
class PIGains:
    """Gains of the paper's PI flocking law, eq. (21)-(22) (defaults: Table 1).

    Attributes
    ----------
    kp_alpha, ki_alpha : float
        Proportional and integral gains of the α (lattice) term.
    kp_beta : float
        Gain of the β (obstacle) term.
    kp_gamma : float
        Navigation gain (Table 1's K_p^γ; the seed's eq. (21) prints K_p^α, NOTES.md item 4).
    nav_limit : tuple (x*, y*)
        Saturation bounds of the navigation term, m/s, eq. (22): each axis in [−x*, x*].
    integral_limit : float
        Anti-windup bound on ‖∫ α-gradient dt‖ per robot (inf: no bound, as in the paper).
    repulsion : {"sigma", "unit"}
        Direction of every repulsive action (the α term below d, and the β term): the
        σ-gradient n_ij = σ_ε(q_j − q_i) (the paper; its length ≈ ‖q_j − q_i‖, so repulsion
        vanishes as robots meet) or the unit vector (q_j − q_i)/‖q_j − q_i‖ (does not vanish,
        so robots that come too close — to each other or to an obstacle — are pushed apart).
    share_obstacle_terms : bool
        Include the neighbours' obstacle terms (second sum of u^β in eq. (21)).
    """

    kp_alpha: float = 5.5
    ki_alpha: float = 0.5
    kp_beta: float = 0.3
    kp_gamma: float = 0.4
    nav_limit: tuple[float, float] = (1.75, 1.75)
    integral_limit: float = np.inf
    repulsion: RepulsionDirection = "sigma"
    share_obstacle_terms: bool = True


@dataclass(frozen=True)
class OlfatiSaberGains:
    """Gains of Olfati-Saber's double-integrator law, paper eq. (9)-(12) / O-S (2006) eq. (59).

    The output is an acceleration of the offset point; the commanded velocity is its integral,
    limited to ``speed_limit`` (m/s).
    """

    c1_alpha: float = 1.0
    c2_alpha: float = 2.0
    c1_beta: float = 3.0
    c2_beta: float = 2.0 * np.sqrt(3.0)
    c1_gamma: float = 0.4
    c2_gamma: float = 2.0 * np.sqrt(0.4)
    speed_limit: float = 1.0


@dataclass(frozen=True)
class FlockingParams:
    """α-lattice geometry (Table 1) and the choice of control law.

    Attributes
    ----------
    a, b : float
        Sigmoid parameters of φ, 0 < a ≤ b.
    epsilon : float
        σ-norm parameter ε > 0.
    h : float
        Bump plateau, 0 < h < 1.
    d, r : float
        Lattice spacing and interaction range, m, 0 < d < r.
    d_obstacle, r_obstacle : float
        d′ and r′: desired robot–obstacle distance and obstacle sensing range, m.
    controller : {"pi", "olfati-saber"}
    pi, olfati_saber : gains of each law.
    """

    a: float = 1.0
    b: float = 1.0
    epsilon: float = 0.1
    h: float = 0.2
    d: float = 0.41
    r: float = 0.6
    d_obstacle: float = 0.45
    r_obstacle: float = 0.6
    controller: ControllerKind = "pi"
    pi: PIGains = field(default_factory=PIGains)
    olfati_saber: OlfatiSaberGains = field(default_factory=OlfatiSaberGains)

    @cached_property
    def r_alpha(self) -> float:
        """r_α = ‖r‖_σ."""
        return float(sigma_norm_scalar(self.r, self.epsilon))

    @cached_property
    def d_alpha(self) -> float:
        """d_α = ‖d‖_σ."""
        return float(sigma_norm_scalar(self.d, self.epsilon))

    @cached_property
    def d_beta(self) -> float:
        """d_β = ‖d′‖_σ (paper eq. (8))."""
        return float(sigma_norm_scalar(self.d_obstacle, self.epsilon))


@dataclass(frozen=True)
class ControllerState:
    """Per-robot controller memory: PI integral (N, 2) and commanded velocity (N, 2)."""

    integral: FloatArray
    velocity: FloatArray

    @classmethod
    def zeros(cls, n: int) -> ControllerState:
        return cls(np.zeros((n, 2)), np.zeros((n, 2)))


@dataclass(frozen=True)
class _Pairs:
    """Pair quantities shared by the α terms (computed once per step)."""

    z: FloatArray  # (N, N, 2) q_j − q_i
    sigma: FloatArray  # (N, N) ‖q_j − q_i‖_σ
    n: FloatArray  # (N, N, 2) σ_ε(q_j − q_i)
    dist: FloatArray  # (N, N) ‖q_j − q_i‖


def _pairs(positions: FloatArray, epsilon: float) -> _Pairs:
    z = positions[None, :, :] - positions[:, None, :]
    sq = np.einsum("ijk,ijk->ij", z, z)
    n = z / np.sqrt(1.0 + epsilon * sq)[..., None]
    return _Pairs(z=z, sigma=sigma_norm_of_distance_sq(sq, epsilon), n=n, dist=np.sqrt(sq))


def alpha_gradient(
    params: FlockingParams, positions: FloatArray, repulsion: RepulsionDirection = "sigma"
) -> FloatArray:
    """Gradient term Σ_j φ_α(‖q_j − q_i‖_σ) n_ij of every robot (paper eq. (10), (21)).

    Parameters
    ----------
    params : FlockingParams
    positions : array (N, 2), m
    repulsion : "sigma" or "unit", direction used where φ_α < 0 (see `PIGains`).

    Returns
    -------
    array (N, 2). Zero for every robot of an exact lattice at spacing d.
    """
    return _alpha_gradient(params, _pairs(positions, params.epsilon), repulsion)


def _alpha_gradient(
    params: FlockingParams, pairs: _Pairs, repulsion: RepulsionDirection
) -> FloatArray:
    f = phi_alpha(
        pairs.sigma,
        r_alpha=params.r_alpha,
        d_alpha=params.d_alpha,
        h=params.h,
        a=params.a,
        b=params.b,
    )
    np.fill_diagonal(f, 0.0)
    n = pairs.n
    if repulsion == "unit":
        unit = pairs.z / np.where(pairs.dist > 0.0, pairs.dist, 1.0)[..., None]
        n = np.where((f < 0.0)[..., None], unit, n)
    return np.einsum("ij,ijk->ik", f, n)


def _obstacle_terms(
    params: FlockingParams,
    obstacles: Obstacles,
    positions: FloatArray,
    repulsion: RepulsionDirection = "sigma",
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """β-agent quantities: (q̂ (N,K,2), gradient Σ_k φ_β n̂_ik (N,2), b_ik (N,K), in-range mask).

    With ``repulsion == "unit"`` the direction n̂_ik is the unit vector towards the β-agent.
    """
    qb = project_on_obstacles(obstacles, positions)
    zb = qb - positions[:, None, :]
    # A robot inside a circle has its β-agent on the surface *ahead* of it; reflecting it
    # through the robot makes the repulsion push the robot out instead of further in.
    zb = np.where(inside_obstacles(obstacles, positions)[..., None], -zb, zb)
    sq = np.einsum("ikc,ikc->ik", zb, zb)
    sig = sigma_norm_of_distance_sq(sq, params.epsilon)
    near = sq < params.r_obstacle**2  # N_i^β, eq. (6)
    fb = np.where(near, phi_beta(sig, d_beta=params.d_beta, h=params.h), 0.0)
    if repulsion == "unit":
        nb = zb / np.maximum(np.sqrt(sq), 1e-12)[..., None]
    else:
        nb = zb / np.sqrt(1.0 + params.epsilon * sq)[..., None]
    grad = np.einsum("ik,ikc->ic", fb, nb)
    bik = np.where(near, bump(sig / params.d_beta, params.h), 0.0)  # eq. (8)
    return qb, grad, bik, near


def pi_control(
    params: FlockingParams,
    obstacles: Obstacles,
    positions: FloatArray,
    integral: FloatArray,
    q_ref: FloatArray,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    """The paper's PI flocking law u_p = u^α + u^β + u^γ (paper eq. (21)-(22)).

    u^α_i = K_p^α g_i + K_i^α ∫ g_i dt with g_i = Σ_j φ_α(‖q_j − q_i‖_σ) n_ij;
    u^β_i = K_p^β (Σ_k φ_β n̂_ik + Σ_{j∈N_i^α} Σ_k φ_β n̂_jk);
    u^γ_i = −sat(K_p^γ (q_i − q_d)).

    Parameters
    ----------
    params : FlockingParams (uses ``params.pi``)
    obstacles : Obstacles
    positions : array (N, 2), the robots' believed offset-point positions, m
    integral : array (N, 2), ∫ g dt so far
    q_ref : array (2,), q_d, m
    dt : float, s

    Returns
    -------
    command : array (N, 2), offset-point velocity command u_p, m/s (eq. (17))
    integral : array (N, 2), updated (clamped to ``integral_limit``)
    """
    g = params.pi
    pairs = _pairs(positions, params.epsilon)
    grad = _alpha_gradient(params, pairs, g.repulsion)
    integral = integral + grad * dt
    if np.isfinite(g.integral_limit):
        norm = np.linalg.norm(integral, axis=1, keepdims=True)
        integral = integral * np.minimum(1.0, g.integral_limit / np.maximum(norm, 1e-300))
    u = g.kp_alpha * grad + g.ki_alpha * integral
    if obstacles.count:
        _, own, _, _ = _obstacle_terms(params, obstacles, positions, g.repulsion)
        beta = own
        if g.share_obstacle_terms:
            adjacency = (pairs.dist < params.r).astype(float)
            np.fill_diagonal(adjacency, 0.0)
            beta = own + adjacency @ own
        u = u + g.kp_beta * beta
    lim = np.asarray(g.nav_limit, dtype=float)
    u = u - np.clip(g.kp_gamma * (positions - q_ref[None, :]), -lim, lim)
    return u, integral


def olfati_saber_control(
    params: FlockingParams,
    obstacles: Obstacles,
    positions: FloatArray,
    velocities: FloatArray,
    q_ref: FloatArray,
    v_ref: FloatArray,
) -> FloatArray:
    """Olfati-Saber's flocking acceleration u = u^α + u^β + u^γ (paper eq. (9)-(12)).

    u^α_i = c₁^α Σ_j φ_α n_ij + c₂^α Σ_j a_ij (p_j − p_i)                     (eq. (10))
    u^β_i = c₁^β Σ_k φ_β n̂_ik + c₂^β Σ_k b_ik (p̂_ik − p_i)                    (eq. (11))
    u^γ_i = −c₁^γ (q_i − q_d) − c₂^γ (p_i − p_d)                               (eq. (12))

    Parameters
    ----------
    positions, velocities : arrays (N, 2), believed positions (m) and broadcast velocities (m/s)
    q_ref, v_ref : arrays (2,)

    Returns
    -------
    array (N, 2), acceleration of the offset point, m/s².
    """
    g = params.olfati_saber
    pairs = _pairs(positions, params.epsilon)
    grad = _alpha_gradient(params, pairs, "sigma")
    a = bump(pairs.sigma / params.r_alpha, params.h)  # eq. (4)
    np.fill_diagonal(a, 0.0)
    consensus = a @ velocities - a.sum(axis=1, keepdims=True) * velocities
    u = g.c1_alpha * grad + g.c2_alpha * consensus
    if obstacles.count:
        _, own, bik, _ = _obstacle_terms(params, obstacles, positions)
        pb = project_velocity_on_obstacles(obstacles, positions, velocities)
        u = (
            u
            + g.c1_beta * own
            + g.c2_beta * np.einsum("ik,ikc->ic", bik, pb - velocities[:, None, :])
        )
    return (
        u - g.c1_gamma * (positions - q_ref[None, :]) - g.c2_gamma * (velocities - v_ref[None, :])
    )


def flocking_command(
    params: FlockingParams,
    obstacles: Obstacles,
    state: ControllerState,
    positions: FloatArray,
    q_ref: FloatArray,
    v_ref: FloatArray,
    dt: float,
) -> tuple[FloatArray, ControllerState]:
    """Offset-point velocity command of the selected law, and the updated controller state.

    The PI law (eq. (21)) outputs a velocity directly (single integrator, eq. (17)); the
    Olfati-Saber law outputs an acceleration, integrated here into a commanded velocity.
    """
    if params.controller == "pi":
        u, integral = pi_control(params, obstacles, positions, state.integral, q_ref, dt)
        return u, ControllerState(integral=integral, velocity=u)
    acc = olfati_saber_control(params, obstacles, positions, state.velocity, q_ref, v_ref)
    vel = state.velocity + acc * dt
    speed = np.linalg.norm(vel, axis=1, keepdims=True)
    lim = params.olfati_saber.speed_limit
    vel = vel * np.minimum(1.0, lim / np.maximum(speed, 1e-300))
    return vel, ControllerState(integral=state.integral, velocity=vel)
