"""Flocking laws: the paper's PI form (eq. (21)-(22)) and Olfati-Saber's form (eq. (9)-(12)).

Controllers see only what robots know: the positions here are the robots' own beliefs
(GPS fixes or estimates) as broadcast to their neighbours, never the true positions.
The parameters are frozen dataclasses; :meth:`FlockingParams.record` flattens them into a
:class:`FlockingRecord` (a NamedTuple numba can take). The laws are row kernels compiled with
numba: one robot ``i`` and its neighbour list, as the step loop (:mod:`avtflock.sim._loop`)
calls them for every robot.

References
----------
Seed paper §3.2 eq. (9)-(12) and §4.4 eq. (21)-(22); Olfati-Saber (2006) Algorithm 2,
eq. (23)-(25) and §VII; NOTES.md items 1, 4, 5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Annotated, Literal, NamedTuple

import numpy as np
from annotated_types import Ge, Gt, Lt
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.model.geometry import (
    bump,
    clip,
    phi_alpha,
    phi_beta,
    sigma_gradient_scale,
    sigma_norm_of_length,
    sigma_norm_sq,
)
from avtflock.model.limits import INF_ALLOWED
from avtflock.model.obstacles import (
    circle_beta_agent,
    circle_beta_velocity,
    wall_beta_agent,
    wall_beta_velocity,
)

FloatArray = NDArray[np.float64]
ControllerKind = Literal["pi", "olfati-saber"]
RepulsionDirection = Literal["sigma", "unit"]


@dataclass(frozen=True)
class PIGains:
    """Gains of the paper's PI flocking law, eq. (21)-(22) (defaults: Table 1).

    Attributes
    ----------
    kp_alpha, ki_alpha : float ≥ 0
        Proportional and integral gains of the α (lattice) term.
    kp_beta : float ≥ 0
        Gain of the β (obstacle) term.
    kp_gamma : float ≥ 0
        Navigation gain (Table 1's K_p^γ; the seed's eq. (21) prints K_p^α, NOTES.md item 4).
    nav_limit : tuple (x*, y*), each > 0
        Saturation bounds of the navigation term, m/s, eq. (22): each axis in [−x*, x*].
    integral_limit : float > 0 or inf
        Anti-windup bound on ‖∫ α-gradient dt‖ per robot (inf: no bound, as in the paper).
    repulsion : {"sigma", "unit"}
        Direction of every repulsive action (the α term below d, and the β term): the
        σ-gradient n_ij = σ_ε(q_j − q_i) (the paper; its length ≈ ‖q_j − q_i‖, so repulsion
        vanishes as robots meet) or the unit vector (q_j − q_i)/‖q_j − q_i‖ (does not vanish,
        so robots that come too close — to each other or to an obstacle — are pushed apart).
    share_obstacle_terms : bool
        Include the neighbours' obstacle terms (second sum of u^β in eq. (21)).
    """

    kp_alpha: Annotated[float, Ge(0)] = 5.5
    ki_alpha: Annotated[float, Ge(0)] = 0.5
    kp_beta: Annotated[float, Ge(0)] = 0.3
    kp_gamma: Annotated[float, Ge(0)] = 0.4
    nav_limit: tuple[Annotated[float, Gt(0)], Annotated[float, Gt(0)]] = (1.75, 1.75)
    integral_limit: Annotated[float, INF_ALLOWED, Gt(0)] = np.inf
    repulsion: RepulsionDirection = "sigma"
    share_obstacle_terms: bool = True


@dataclass(frozen=True)
class OlfatiSaberGains:
    """Gains of Olfati-Saber's double-integrator law, paper eq. (9)-(12) / O-S (2006) eq. (59).

    The output is an acceleration of the offset point; the commanded velocity is its integral,
    limited to ``speed_limit``.

    Attributes
    ----------
    c1_alpha, c2_alpha : float ≥ 0
        Position and velocity gains of the α (lattice) term.
    c1_beta, c2_beta : float ≥ 0
        Position and velocity gains of the β (obstacle) term.
    c1_gamma, c2_gamma : float ≥ 0
        Position and velocity gains of the γ (navigation) term.
    speed_limit : float > 0
        Bound of the commanded velocity, m/s.
    """

    c1_alpha: Annotated[float, Ge(0)] = 1.0
    c2_alpha: Annotated[float, Ge(0)] = 2.0
    c1_beta: Annotated[float, Ge(0)] = 3.0
    c2_beta: Annotated[float, Ge(0)] = 2.0 * math.sqrt(3.0)
    c1_gamma: Annotated[float, Ge(0)] = 0.4
    c2_gamma: Annotated[float, Ge(0)] = 2.0 * math.sqrt(0.4)
    speed_limit: Annotated[float, Gt(0)] = 1.0


@dataclass(frozen=True)
class FlockingParams:
    """α-lattice geometry (Table 1) and the choice of control law.

    Attributes
    ----------
    controller : {"pi", "olfati-saber"}
        The paper's PI law (eq. (21)-(22)) or Olfati-Saber's (eq. (9)-(12)).
    a, b : float
        Sigmoid parameters of φ, 0 < a ≤ b.
    epsilon : float
        σ-norm parameter ε > 0.
    h : float
        Bump plateau, 0 < h < 1.
    d, r : float
        Lattice spacing and interaction range, m, 0 < d < r.
    d_obstacle, r_obstacle : float > 0
        d′ and r′: desired robot–obstacle distance and obstacle sensing range, m.
    pi, olfati_saber : gains of each law.
    """

    controller: ControllerKind = "pi"
    a: Annotated[float, Gt(0)] = 1.0
    b: Annotated[float, Gt(0)] = 1.0
    epsilon: Annotated[float, Gt(0)] = 0.1
    h: Annotated[float, Gt(0), Lt(1)] = 0.2
    d: Annotated[float, Gt(0)] = 0.41
    r: Annotated[float, Gt(0)] = 0.6
    d_obstacle: Annotated[float, Gt(0)] = 0.45
    r_obstacle: Annotated[float, Gt(0)] = 0.6
    pi: PIGains = field(default_factory=PIGains)
    olfati_saber: OlfatiSaberGains = field(default_factory=OlfatiSaberGains)

    @cached_property
    def r_alpha(self) -> float:
        """r_α = ‖r‖_σ."""
        return float(sigma_norm_of_length(self.r, self.epsilon))

    @cached_property
    def d_alpha(self) -> float:
        """d_α = ‖d‖_σ."""
        return float(sigma_norm_of_length(self.d, self.epsilon))

    @cached_property
    def d_beta(self) -> float:
        """d_β = ‖d′‖_σ (paper eq. (8))."""
        return float(sigma_norm_of_length(self.d_obstacle, self.epsilon))

    def record(self) -> FlockingRecord:
        """These parameters as the :class:`FlockingRecord` the compiled kernels take."""
        pi, os_ = self.pi, self.olfati_saber
        return FlockingRecord(
            a=float(self.a),
            b=float(self.b),
            epsilon=float(self.epsilon),
            h=float(self.h),
            r=float(self.r),
            r_obstacle=float(self.r_obstacle),
            r_alpha=self.r_alpha,
            d_alpha=self.d_alpha,
            d_beta=self.d_beta,
            pi_law=self.controller == "pi",
            unit_repulsion=pi.repulsion == "unit",
            share_obstacle_terms=bool(pi.share_obstacle_terms),
            kp_alpha=float(pi.kp_alpha),
            ki_alpha=float(pi.ki_alpha),
            kp_beta=float(pi.kp_beta),
            kp_gamma=float(pi.kp_gamma),
            nav_x=float(pi.nav_limit[0]),
            nav_y=float(pi.nav_limit[1]),
            integral_limit=float(pi.integral_limit),
            c1_alpha=float(os_.c1_alpha),
            c2_alpha=float(os_.c2_alpha),
            c1_beta=float(os_.c1_beta),
            c2_beta=float(os_.c2_beta),
            c1_gamma=float(os_.c1_gamma),
            c2_gamma=float(os_.c2_gamma),
            speed_limit=float(os_.speed_limit),
        )


class FlockingRecord(NamedTuple):
    """:class:`FlockingParams` flattened for the compiled kernels (same names; the σ-norms
    r_α, d_α, d_β precomputed; the controller and repulsion choices as flags)."""

    a: float
    b: float
    epsilon: float
    h: float
    r: float
    r_obstacle: float
    r_alpha: float
    d_alpha: float
    d_beta: float
    pi_law: bool
    unit_repulsion: bool
    share_obstacle_terms: bool
    kp_alpha: float
    ki_alpha: float
    kp_beta: float
    kp_gamma: float
    nav_x: float
    nav_y: float
    integral_limit: float
    c1_alpha: float
    c2_alpha: float
    c1_beta: float
    c2_beta: float
    c1_gamma: float
    c2_gamma: float
    speed_limit: float


@kernel(inline="always")
def alpha_pair(
    zx: float, zy: float, wx: float, wy: float, fr: FlockingRecord
) -> tuple[bool, float, float, float, float]:
    """The α terms one neighbour j adds to robot i, for z = b_j − b_i and w = p_j − p_i.

    Returns (inside, fx, fy, cx, cy): φ_α(‖z‖_σ) n_ij (eq. (10), (21)) and, for Olfati-Saber's
    law, ρ_h(‖z‖_σ/r_α) w (eq. (10)); ``inside`` False beyond r (ρ_h = 0: no terms). n_ij is
    the σ-gradient, or, with unit repulsion in the PI law, the unit vector where φ_α < 0.
    Exactly odd in (z, w) in IEEE arithmetic (−z gives the same norms and the negated terms):
    the pair's two terms are computed once (:func:`alpha_sums_pairwise`).
    """
    sq = zx * zx + zy * zy
    sn = sigma_norm_sq(sq, fr.epsilon)
    if sn >= fr.r_alpha:
        return False, 0.0, 0.0, 0.0, 0.0
    f = phi_alpha(sn, fr.r_alpha, fr.d_alpha, fr.h, fr.a, fr.b)
    if fr.unit_repulsion and f < 0.0 and fr.pi_law:
        dist = math.sqrt(sq)
        norm = dist if dist > 0.0 else 1.0
    else:
        norm = sigma_gradient_scale(sq, fr.epsilon)
    cx = 0.0
    cy = 0.0
    if not fr.pi_law:
        a = bump(sn / fr.r_alpha, fr.h)
        cx = a * wx
        cy = a * wy
    return True, f * zx / norm, f * zy / norm, cx, cy


@kernel(inline="always")
def alpha_pair_of(
    belief: FloatArray, velocity: FloatArray, i: int, j: int, fr: FlockingRecord
) -> tuple[bool, float, float, float, float]:
    """:func:`alpha_pair` of neighbour j of robot i (z = b_j − b_i, w = p_j − p_i)."""
    return alpha_pair(
        belief[j, 0] - belief[i, 0], belief[j, 1] - belief[i, 1],
        velocity[j, 0] - velocity[i, 0], velocity[j, 1] - velocity[i, 1], fr,
    )  # fmt: skip


@kernel(_nrt=False)
def alpha_row(
    belief: FloatArray,
    velocity: FloatArray,
    i: int,
    neighbours: NDArray[np.int64],
    start: int,
    stop: int,
    fr: FlockingRecord,
) -> tuple[float, float, float, float]:
    """α terms of robot i over its neighbours ``neighbours[start:stop]`` (in that order).

    Returns (gx, gy, cx, cy): the gradient Σ_j φ_α(‖b_j − b_i‖_σ) n_ij (eq. (10), (21)) and,
    for Olfati-Saber's law, the velocity consensus Σ_j ρ_h(‖b_j − b_i‖_σ/r_α)(p_j − p_i)
    (eq. (10)); each neighbour's terms from :func:`alpha_pair`.
    """
    gx = 0.0
    gy = 0.0
    cx = 0.0
    cy = 0.0
    for e in range(start, stop):
        j = neighbours[e]
        inside, fx, fy, ax, ay = alpha_pair_of(belief, velocity, i, j, fr)
        if inside:  # (beyond r nothing is added: adding 0 would change nothing either)
            gx += fx
            gy += fy
            cx += ax
            cy += ay
    return gx, gy, cx, cy


@kernel(_nrt=False)
def alpha_sums_pairwise(
    belief: FloatArray,
    velocity: FloatArray,
    neighbours: NDArray[np.int64],
    starts: NDArray[np.int64],
    alpha: FloatArray,
    lo: int,
    hi: int,
    fr: FlockingRecord,
) -> None:
    """:func:`alpha_row` of robots lo … hi − 1 into ``alpha[lo:hi]`` (rows of 4), each pair
    of robots both in lo … hi − 1 computed once.

    Robot i's neighbours are ``neighbours[starts[i]:starts[i + 1]]``, increasing index, and
    the relation is symmetric (j lists i when i lists j). Robot i first sums its neighbours
    below lo (they come first in its order); then robots are visited in increasing index and
    robot i adds the terms of its neighbours j > i, also giving a neighbour j < hi the
    exactly negated terms (:func:`alpha_pair` is odd). So robot j receives the terms of
    i < j in increasing i, before adding its own: the same sums, bit for bit, as
    :func:`alpha_row` (tested), with up to half the pair evaluations. Blocks that do not
    overlap write disjoint rows: one block per thread.
    """
    for i in range(lo, hi):
        gx = 0.0
        gy = 0.0
        cx = 0.0
        cy = 0.0
        for e in range(starts[i], starts[i + 1]):
            j = neighbours[e]
            if j >= lo:  # the rest are in the block or after it
                break
            inside, fx, fy, ax, ay = alpha_pair_of(belief, velocity, i, j, fr)
            if inside:
                gx += fx
                gy += fy
                cx += ax
                cy += ay
        alpha[i, 0] = gx
        alpha[i, 1] = gy
        alpha[i, 2] = cx
        alpha[i, 3] = cy
    for i in range(lo, hi):
        for e in range(starts[i], starts[i + 1]):
            j = neighbours[e]
            if j <= i:  # below lo: summed above; in the block: given by robot j
                continue
            inside, fx, fy, ax, ay = alpha_pair_of(belief, velocity, i, j, fr)
            if inside:
                alpha[i, 0] += fx
                alpha[i, 1] += fy
                alpha[i, 2] += ax
                alpha[i, 3] += ay
                if j < hi:
                    alpha[j, 0] += -fx
                    alpha[j, 1] += -fy
                    alpha[j, 2] += -ax
                    alpha[j, 3] += -ay


@kernel(_nrt=False)
def pi_alpha_command(
    gx: float, gy: float, integral: FloatArray, i: int, dt: float, fr: FlockingRecord
) -> tuple[float, float]:
    """PI α term K_p^α g_i + K_i^α ∫ g_i dt of eq. (21); updates robot i's integral in place
    (Euler, its norm bounded by ``integral_limit`` when finite: anti-windup)."""
    ix = integral[i, 0] + gx * dt
    iy = integral[i, 1] + gy * dt
    lim = fr.integral_limit
    if math.isfinite(lim):
        norm = math.sqrt(ix * ix + iy * iy)
        scale = min(1.0, lim / max(norm, 1e-300))
        ix *= scale
        iy *= scale
    integral[i, 0] = ix
    integral[i, 1] = iy
    return fr.kp_alpha * gx + fr.ki_alpha * ix, fr.kp_alpha * gy + fr.ki_alpha * iy


@kernel(_nrt=False)
def obstacle_row(
    q: FloatArray,
    i: int,
    centers: FloatArray,
    radii: FloatArray,
    starts: FloatArray,
    ends: FloatArray,
    fr: FlockingRecord,
) -> tuple[float, float]:
    """Robot i's own obstacle term Σ_k φ_β(‖q̂_ik − q_i‖_σ) n̂_ik over the obstacles within
    r′ (eq. (6)-(8), (21)); circles first, then walls."""
    eps = fr.epsilon
    r_obs2 = fr.r_obstacle * fr.r_obstacle
    n_circ = radii.shape[0]
    gx = 0.0
    gy = 0.0
    for k in range(n_circ + starts.shape[0]):
        if k < n_circ:
            zx, zy, _, _, _ = circle_beta_agent(
                q[i, 0], q[i, 1], centers[k, 0], centers[k, 1], radii[k]
            )
        else:
            w = k - n_circ
            zx, zy, _ = wall_beta_agent(
                q[i, 0], q[i, 1], starts[w, 0], starts[w, 1], ends[w, 0], ends[w, 1]
            )
        sq = zx * zx + zy * zy
        if not sq < r_obs2:
            continue
        f = phi_beta(sigma_norm_sq(sq, eps), fr.d_beta, fr.h)
        if fr.unit_repulsion:
            norm = max(math.sqrt(sq), 1e-12)
        else:
            norm = sigma_gradient_scale(sq, eps)
        gx += f * zx / norm
        gy += f * zy / norm
    return gx, gy


@kernel(_nrt=False)
def shared_obstacle_row(
    own: FloatArray,
    belief: FloatArray,
    i: int,
    neighbours: NDArray[np.int64],
    start: int,
    stop: int,
    fr: FlockingRecord,
) -> tuple[float, float]:
    """u^β of eq. (21) before its gain: robot i's own obstacle term plus, when
    ``share_obstacle_terms``, those of its neighbours within r (the second sum)."""
    bx = own[i, 0]
    by = own[i, 1]
    if fr.share_obstacle_terms:
        r2 = fr.r * fr.r
        for e in range(start, stop):
            j = neighbours[e]
            zx = belief[j, 0] - belief[i, 0]
            zy = belief[j, 1] - belief[i, 1]
            if zx * zx + zy * zy < r2:
                bx += own[j, 0]
                by += own[j, 1]
    return bx, by


@kernel(inline="always")
def navigation(bx: float, by: float, qrx: float, qry: float, fr: FlockingRecord):
    """Saturated navigation term sat(K_p^γ (b_i − q_d)) of eq. (21)-(22), to be subtracted."""
    gx = fr.kp_gamma * (bx - qrx)
    gy = fr.kp_gamma * (by - qry)
    return clip(gx, -fr.nav_x, fr.nav_x), clip(gy, -fr.nav_y, fr.nav_y)


@kernel(_nrt=False)
def olfati_saber_row(
    belief: FloatArray,
    velocity: FloatArray,
    i: int,
    ax: float,
    ay: float,
    centers: FloatArray,
    radii: FloatArray,
    starts: FloatArray,
    ends: FloatArray,
    qrx: float,
    qry: float,
    vrx: float,
    vry: float,
    dt: float,
    fr: FlockingRecord,
) -> tuple[float, float]:
    """Olfati-Saber's law for robot i (paper eq. (9)-(12); O-S (2006) eq. (59)) given its α
    acceleration (ax, ay) from :func:`alpha_row`: adds the β terms (eq. (11)) and the γ term
    (eq. (12)), integrates the acceleration into a commanded velocity and limits its speed."""
    eps = fr.epsilon
    n_circ = radii.shape[0]
    r_obs2 = fr.r_obstacle * fr.r_obstacle
    px, py = velocity[i, 0], velocity[i, 1]
    for k in range(n_circ + starts.shape[0]):
        if k < n_circ:
            zx, zy, nx, ny, mu = circle_beta_agent(
                belief[i, 0], belief[i, 1], centers[k, 0], centers[k, 1], radii[k]
            )
            vbx, vby = circle_beta_velocity(px, py, nx, ny, mu)
        else:
            w = k - n_circ
            zx, zy, tt = wall_beta_agent(
                belief[i, 0], belief[i, 1], starts[w, 0], starts[w, 1], ends[w, 0], ends[w, 1]
            )
            vbx, vby = wall_beta_velocity(
                px, py, starts[w, 0], starts[w, 1], ends[w, 0], ends[w, 1], tt
            )
        sq = zx * zx + zy * zy
        if not sq < r_obs2:
            continue
        sn = sigma_norm_sq(sq, eps)
        f = phi_beta(sn, fr.d_beta, fr.h)
        norm = sigma_gradient_scale(sq, eps)
        bik = bump(sn / fr.d_beta, fr.h)
        ax += fr.c1_beta * f * zx / norm + fr.c2_beta * bik * (vbx - px)
        ay += fr.c1_beta * f * zy / norm + fr.c2_beta * bik * (vby - py)
    ax -= fr.c1_gamma * (belief[i, 0] - qrx) + fr.c2_gamma * (px - vrx)
    ay -= fr.c1_gamma * (belief[i, 1] - qry) + fr.c2_gamma * (py - vry)
    vx = px + ax * dt
    vy = py + ay * dt
    speed = math.sqrt(vx * vx + vy * vy)
    scale = min(1.0, fr.speed_limit / max(speed, 1e-300))
    return vx * scale, vy * scale
