"""A safety filter with control barrier functions: the offset point's command u_ref replaced by
the closest command that keeps every robot pair, circle and wall at a safe distance and
that the unicycle can follow without saturating (a 2-D quadratic programme per robot, solved
exactly). Compiled kernels on robot i's row; the step loop calls them between the flocking
law and eq. (16).

Control barrier functions (CBF). The offset point moves as a single integrator, q̇ = u
(eq. (15)-(16) without saturation). A safe set {h(q) ≥ 0} is forward invariant when
ḣ = ∇h(q)ᵀu ≥ −γ h(q) (γ > 0, ``gamma``; Ames et al. 2019, with the extended class-K
function α(h) = γ h): h can decay towards 0 no faster than exp(−γ t) and never cross it. Each
barrier below is one linear constraint a_kᵀu ≥ b_k on robot i's command.

- Robot pair: h_ij = ‖q_i − q_j‖² − D_ij², so ḣ_ij = 2(q_i − q_j)ᵀ(u_i − u_j) ≥ −γ h_ij.
  Decentralised with equal shares as in Wang, Ames & Egerstedt (2017) (who treat double
  integrators with a braking-distance barrier; for q̇ = u the squared distance suffices):
  each robot takes half, assuming the neighbour runs the same filter on the same positions
  (their sum is the pair's constraint), so robot i imposes

      (q_i − q_j)ᵀ u_i ≥ −γ h_ij / 4.

  D_ij = min_distance + m_ij, the margin m_ij = 0 (``margin = "none"``) or a fixed number
  of metres. With ``"covariance"`` the pair gets the robust rows below instead, with
  m_ij = min(k (σ_i + σ_j), ``margin_max``) (σ the std of a robot's position estimate, e.g.
  √λ_max of its 2 × 2 covariance, :func:`position_std`; k = ``confidence``; default no cap).
- Circle (centre o, radius R), robot i alone responsible: h = ‖q − o‖² − ρ_c²,
  ρ_c = R + obstacle_margin + m_i, and 2(q − o)ᵀu ≥ −γ h.
- Wall segment: h = dist(q, segment) − ρ_w, ρ_w = obstacle_margin + m_i, and nᵀu ≥ −γ h, n
  the unit vector from the segment's closest point to q (the β-agent of eq. (6)-(7),
  :func:`~avtflock.model.obstacles.wall_beta_agent`).
- Robot i's own margin m_i: 0 (``"none"``), the fixed number (every safety distance grows by
  it, against robots and obstacles alike), or min(k σ_i, margin_max) (``"covariance"``).

Robust pair rows (``margin = "covariance"``). The rows above use the believed relative
position p̂ = q̂_i − q̂_j; the true p = q_i − q_j = p̂ + e with, at confidence k, ‖e‖ ≤ m_ij
(each error at most k σ). Robot i's share written with the unit vector n(p) = p/‖p‖ is
n(p)ᵀu ≥ c(‖p‖), c(ρ) = −γ (ρ² − D²)/(4ρ), and we ask it for every p in the disc
B(p̂, m) — a robust CBF condition (Jankovic 2018; with measurement error, Dean et al. 2020,
Cosner et al. 2021, who bound it by ‖∇h‖ times the error, a second-order cone in u). Here it
is split into distance and direction, which keeps two linear rows:

- distance: c is decreasing in ρ (c′(ρ) = −γ (1 + D²/ρ²)/4 < 0) and ‖p‖ ≥ r_w = ‖p̂‖ − m on
  the disc, so c(‖p‖) ≤ c_w = c(r_w): the worst-case distance, not D + m at the believed
  distance (c at ‖p̂‖ with D + m is not an upper bound of c(‖p‖) on the disc);
- direction: for ‖p̂‖ > m the disc subtends the half-angle α, sin α = m/‖p̂‖, so n(p) =
  n(φ), the unit vector p̂/‖p̂‖ rotated by some φ ∈ [−α, α]. The set {u : n(φ)ᵀu ≥ c_w for
  every |φ| ≤ α} is convex; the wedge W = {n(+α)ᵀu ≥ c′, n(−α)ᵀu ≥ c′} has its apex at
  (c′/cos α) n̂ and as recession cone the directions within π/2 − α of n̂, on which every
  n(φ)ᵀ is ≥ 0, so min_W n(φ)ᵀu = c′ cos φ / cos α. With c′ = c_w when c_w ≥ 0 that minimum
  is ≥ c_w (attained at φ = ±α: then W is exactly the robust set); when c_w < 0 (the pair
  safely apart in the worst case) the robust set also bulges beyond W (its boundary there
  is the arc ‖u‖ = −c_w, the envelope of the lines) and c′ = c_w cos α makes W the
  inscribed wedge: min_W n(φ)ᵀu = c_w cos φ ≥ c_w. Rows rotated by ±α alone with bound
  c_w would let u head straight at the neighbour at −c_w / cos α, faster than allowed.

  Every u in W thus satisfies n(p)ᵀu ≥ c(‖p‖) for every p in the disc: with the neighbour
  doing the same on −p̂ (the same broadcast beliefs), d‖p‖²/dt ≥ −γ (‖p‖² − D²) for the true
  p, the true distance kept ≥ D whenever the errors stay within the margin. Both rows
  are scaled by ‖p̂‖: a_± = cos α p̂ ± sin α p̂⊥ (p̂⊥ = (−p̂_y, p̂_x)), b = ‖p̂‖ c′; with m = 0
  they are the nominal row (returned once, bit for bit).
- ‖p̂‖ ≤ m (the neighbour's direction unknown, the worst case a contact, c_w = +∞): no
  command is robustly safe. The disc is shrunk to m_e = min(m, sin α_max ‖p̂‖)
  (α_max = :data:`ROBUST_ALPHA_MAX`, 60°), which keeps the rows continuous in p̂, the wedge's
  half-angle ≥ π/2 − α_max and r_w ≥ (1 − sin α_max) ‖p̂‖ > 0; the guarantee then holds for
  errors up to m_e only, and such rows are often infeasible inside the input box (the
  least-violation fallback: push away from the neighbour's believed side).

The robust barrier is conservative twice (direction and distance bounded separately, and
only 2 rows for an arc): fewer commands than the exact second-order cone allows. Against
obstacles the margin m_i stays additive: their positions are exact, only robot i's own
error enters, and a known position error shifts the circle's or wall's distance by at most
‖e‖ in every direction (dist is 1-Lipschitz).
- Input box (eq. (16), Table 1): v = cos θ u_x + sin θ u_y ∈ [−v_max, v_max] (skipped if
  v_max is inf) and ω = (−sin θ u_x + cos θ u_y)/l ∈ [−ω_max, ω_max] (multiplied by l, the
  rows are unit vectors). A command inside this box is realised exactly: offset_inputs does
  not saturate it. In the frame of the heading the box is a rectangle with unit-vector sides,
  so projecting u_ref onto it clips v and l ω separately — exactly what offset_inputs'
  saturation does to u_ref. A step at which that clipped command already satisfies every
  barrier is therefore no intervention of the filter's: its status is BOX_ONLY, told from
  MODIFIED (a barrier active at the optimum) by :func:`box_only` (with the offset l = 1 cm of
  ``paper``, any lateral command above l ω_max = 3 cm/s saturates ω: most of the steps at
  which the command changes).

The filter, the CBF quadratic programme (Ames et al. 2019; Wang et al. 2017):

    u* = argmin ‖u − u_ref‖²  subject to  a_kᵀu ≥ b_k, k < m.

In 2-D the optimum has at most two active constraints, so an active-set enumeration is exact:
u_ref if feasible (O(m), the common case); else the projection onto the most violated line
(a feasible projection onto a violated line is optimal: every feasible point is at least that
far from u_ref); else the intersection of two lines whose KKT multipliers are ≥ 0 and which
satisfies the others (KKT conditions are sufficient for a convex QP). While every h ≥ 0,
u = 0 satisfies every constraint (all b_k ≤ 0), so the filter is feasible: it can only be
infeasible once a barrier is already violated (e.g. position estimates closer than D).

Infeasible (no u satisfies all): the least-violating input. With the input box as hard
constraints (u = 0 satisfies them), it minimises the largest normalised violation

    t* = min_u max_k (b_k − a_kᵀu)/‖a_k‖  over the soft rows, subject to the hard rows,

a linear programme in (u, t) solved exactly by enumerating the candidates for its vertices
(two hard lines; a hard line and a "tie" line (â_i − â_j)ᵀu = b̂_i − b̂_j, â = a/‖a‖,
b̂ = b/‖a‖; two tie lines sharing a row; and the feet of u_ref on each line, which cover the
degenerate case of parallel rows). Among the inputs attaining t*, the one closest to u_ref is
returned: the QP above with the soft rows relaxed to a_kᵀu ≥ b_k − t*‖a_k‖. Zero rows
(a_k = 0: coincident positions) are feasible iff b_k ≤ 0; one with b_k > 0 can be satisfied
by no input and is left out of the fallback. Should the hard rows alone be infeasible (never
the input box), every row is soft.

Numerics. Feasibility is tested to a relative tolerance (:data:`RTOL`, widened with the
condition number of an intersection up to 1e-8); rows less than 1e-12 rad from parallel are
treated as parallel. A feasible optimum at the far intersection of nearly parallel lines can
then be missed by rounding: the fallback answers (status MODIFIED if its least violation is
within the tolerance), never with an input outside the hard rows (to the tolerance).

Discrete time. The barriers are convex in q, so an Euler step of q̇ = u gives
h(q + Δt u) ≥ h(q) + Δt ∇hᵀu ≥ (1 − γ Δt) h(q): with exact positions and γ Δt ≤ 1 they stay
≥ 0 step after step. A unicycle holding [v, ω] over a step moves its offset point along an arc
(error O(Δt²)), and positions are beliefs: margins absorb both.

References
----------
Wang, Ames & Egerstedt, "Safety barrier certificates for collisions-free multirobot
systems", IEEE T-RO 33(3), 2017 (pairwise barrier certificates, the equal split); Ames,
Coogan, Egerstedt, Notomista, Sreenath & Tabuada, "Control barrier functions: theory and
applications", ECC 2019 (the CBF condition, the QP); Jankovic, "Robust control barrier
functions for constrained stabilization of nonlinear systems", Automatica 96, 2018 (the
condition held for every disturbance in a set); Dean, Taylor, Cosner, Recht & Ames,
"Guaranteeing safety of learned perception modules via measurement-robust control barrier
functions", CoRL 2020, and Cosner, Singletary, Taylor, Molnar, Bouman & Ames,
"Measurement-robust control barrier functions: certainty in safety with uncertainty in state",
IROS 2021 (the barrier evaluated at a state estimate with a bounded error: the robust pair
rows); seed paper eq. (14)-(16) (offset point, inputs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple

import numpy as np
from annotated_types import Ge, Gt
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.model.obstacles import wall_beta_agent
from avtflock.model.unicycle import UnicycleRecord

FloatArray = NDArray[np.float64]
Margin = Literal["none", "covariance"]

# The kernels that take arrays are compiled with ``_nrt=False`` (numba's option for code
# without its reference-counting runtime; they allocate nothing): numba would otherwise
# increment and decrement the reference count of each array argument around loops and
# branches, atomic operations that cost more than the arithmetic of a small filter.

#: ``min_distance`` unset: this fraction of the lattice distance d.
MIN_DISTANCE_FRACTION = 0.5
#: SafetyRecord.margin_mode codes.
MARGIN_NONE, MARGIN_FIXED, MARGIN_COVARIANCE = 0, 1, 2
#: Statuses of the filter: u_ref returned untouched, modified (a barrier active), infeasible
#: (the least-violating input), and modified by the input box alone (no barrier active at the
#: optimum: u* is u_ref clipped to the box, what the unicycle's saturation would do anyway;
#: :func:`safety_filter_row` tells it from MODIFIED, :func:`qp_project_2d` does not).
UNCHANGED, MODIFIED, INFEASIBLE, BOX_ONLY = 0, 1, 2, 3
#: Columns of the step loop's per-robot status counts (``State.safety_count``, status s
#: counted in column s − 1): modified, infeasible, box only.
STATUS_COUNT_COLUMNS = 3
#: Relative feasibility tolerance: a_kᵀu ≥ b_k − (RTOL + KAPPA_TOL κ)(‖a_k‖ S + |b_k|), S the
#: problem's scale ‖u_ref‖ + max_k |b_k|/‖a_k‖ (u is computed from u_ref and the lines: its
#: rounding error scales with S), κ the condition number of the 2 × 2 system that gave an
#: intersection (its rounding error grows as κ ε; κ = 1 for u_ref, projections and feet). The
#: fast test of u_ref itself takes S = ‖u_ref‖ and |a_x| + |a_y| ≥ ‖a_k‖. A scale of the
#: data, not of the candidate: a far-away candidate (nearly parallel lines) gets no wider
#: tolerance.
RTOL = 1e-12
#: The tolerance's growth with κ (≈ 45 ε).
KAPPA_TOL = 1e-14
#: Two rows are parallel when sin² of their angle, (a_j × a_k)²/(‖a_j‖²‖a_k‖²), is below this
#: (sin < 1e-12): their intersection is not computed.
PARALLEL = 1e-24
#: The largest condition number κ that widens the tolerance of :data:`RTOL` (to 1e-8 at most).
KAPPA_MAX = 1e6
#: Input-box rows at most (two for v, two for ω), first in a constraint list.
BOX_ROWS = 4
#: α_max, rad: the largest half-angle of the cone of directions the robust pair rows
#: guard (``margin = "covariance"``): the disc is shrunk to m_e = min(m_ij, sin α_max ‖p̂‖),
#: so that a neighbour believed closer than its margin (direction unknown) still gives a
#: wedge of commands of half-angle ≥ π/2 − α_max and a finite worst-case distance ≥
#: (1 − sin α_max) ‖p̂‖ (module docstring, "Robust pair rows").
ROBUST_ALPHA_MAX = math.radians(60.0)
ROBUST_SIN_MAX = math.sin(ROBUST_ALPHA_MAX)


@dataclass(frozen=True)
class SafetyParams:
    """``[safety]``: the CBF safety filter (module docstring).

    Attributes
    ----------
    enabled : bool — filter the commands (default off: the flocking law alone).
    min_distance : float > 0, m, or None — D, the distance robot pairs keep (offset points).
        None: 0.5 × the lattice distance d (``flocking.d``), resolved by the caller
        (:meth:`resolve_min_distance`).
    obstacle_margin : float ≥ 0, m — clearance kept from an obstacle's surface.
    gamma : float > 0, 1/s — γ, the CBF gain: a barrier decays at most as exp(−γ t). Keep
        γ Δt ≤ 1 (module docstring, discrete time).
    margin : "none", "covariance" or float ≥ 0 (m) — the estimates' errors: none; the
        robust pair rows for a neighbour anywhere within m_ij = k (σ_i + σ_j) of its believed
        relative position, σ the position-estimate std (and k σ_i added against obstacles;
        module docstring); or a fixed number of metres added to every safety distance.
    confidence : float > 0 — k, in σ, for ``margin = "covariance"`` (2: about 95 % of a
        Gaussian error along a line).
    margin_max : float ≥ 0, m, or None — the largest covariance margin: m_ij = min(k (σ_i +
        σ_j), margin_max), m_i = min(k σ_i, margin_max) (default None: no cap). d − D keeps a pair
        from asking for more than the lattice distance d the flocking law holds — fewer
        infeasible steps, but not fewer collisions (README, Safety filter).
    """

    enabled: bool = False
    min_distance: Annotated[float, Gt(0)] | None = None  # a scenario file: 0.5 d when unset
    obstacle_margin: Annotated[float, Ge(0)] = 0.0
    gamma: Annotated[float, Gt(0)] = 1.0
    margin: Margin | Annotated[float, Ge(0)] = "none"
    confidence: Annotated[float, Gt(0)] = 2.0
    margin_max: Annotated[float, Ge(0)] | None = None

    def resolve_min_distance(self, lattice_distance: float) -> float:
        """D: ``min_distance``, or 0.5 × the lattice distance d when unset."""
        if self.min_distance is not None:
            return float(self.min_distance)
        return MIN_DISTANCE_FRACTION * float(lattice_distance)

    def record(self, min_distance: float, radius: float = math.inf) -> SafetyRecord:
        """These parameters as the :class:`SafetyRecord` the kernels take, with D resolved
        (``min_distance``, m; see :meth:`resolve_min_distance`), the range ``radius`` (m)
        within which a robot heeds a neighbour (the flocking interaction range r: what it
        hears; inf: every neighbour in its list)."""
        if not (min_distance > 0 and math.isfinite(min_distance)):
            raise ValueError(f"min_distance: a positive distance, got {min_distance}")
        if self.margin == "none":
            mode, fixed = MARGIN_NONE, 0.0
        elif self.margin == "covariance":
            mode, fixed = MARGIN_COVARIANCE, 0.0
        else:
            mode, fixed = MARGIN_FIXED, float(self.margin)
        return SafetyRecord(
            bool(self.enabled), float(min_distance), float(self.obstacle_margin),
            float(self.gamma), mode, fixed, float(self.confidence), float(radius),
            math.inf if self.margin_max is None else float(self.margin_max),
        )  # fmt: skip


class SafetyRecord(NamedTuple):
    """:class:`SafetyParams` for the compiled kernels (D resolved, the margin as a code)."""

    enabled: bool
    min_distance: float  # D, m
    obstacle_margin: float  # m
    gamma: float  # γ, 1/s
    margin_mode: int  # MARGIN_NONE, MARGIN_FIXED or MARGIN_COVARIANCE
    margin_m: float  # the fixed margin, m (MARGIN_FIXED)
    confidence: float  # k (MARGIN_COVARIANCE)
    radius: float  # m: neighbours farther than this are not constraints (inf: all)
    margin_max: float  # m: cap of the covariance margin (MARGIN_COVARIANCE)


@kernel(inline="always")
def constraint_capacity(neighbours: int, circles: int, walls: int) -> int:
    """Rows a robot's constraint list may need: 2 (n1 − n0) + K + W + 4 (two per neighbour:
    the robust pair rows of ``margin = "covariance"``; every circle and wall; the input box);
    the length of the scratch arrays of the kernels."""
    return 2 * neighbours + circles + walls + BOX_ROWS


# ---------------------------------------------------------------- barriers (one row each)


@kernel(inline="always")
def position_std(pxx: float, pxy: float, pyy: float) -> float:
    """σ = √λ_max of a 2 × 2 position covariance [[pxx, pxy], [pxy, pyy]] (m²):
    λ_max = (pxx + pyy)/2 + √(((pxx − pyy)/2)² + pxy²)."""
    half = 0.5 * (pxx - pyy)
    return math.sqrt(max(0.5 * (pxx + pyy) + math.sqrt(half * half + pxy * pxy), 0.0))


@kernel(inline="always")
def robot_margin(sr: SafetyRecord, sigma_i: float) -> float:
    """m_i, robot i's own margin, m: 0, the fixed margin, or min(k σ_i, margin_max)."""
    if sr.margin_mode == MARGIN_FIXED:
        return sr.margin_m
    if sr.margin_mode == MARGIN_COVARIANCE:
        return min(sr.confidence * sigma_i, sr.margin_max)
    return 0.0


@kernel(inline="always")
def pair_distance(sr: SafetyRecord, sigma_i: float, sigma_j: float) -> float:
    """D_ij = D + m_ij, m_ij = 0, the fixed margin, or min(k (σ_i + σ_j), margin_max) (the
    step's pair rows use it with "none" and fixed margins; "covariance" pairs take
    :func:`robust_pair_rows`)."""
    if sr.margin_mode == MARGIN_COVARIANCE:
        return sr.min_distance + min(sr.confidence * (sigma_i + sigma_j), sr.margin_max)
    return sr.min_distance + robot_margin(sr, sigma_i)


@kernel(inline="always")
def pair_row(
    qix: float, qiy: float, qjx: float, qjy: float, dist: float, gamma: float
) -> tuple[float, float, float]:
    """Robot i's share of the pair barrier h = ‖q_i − q_j‖² − D_ij²: (q_i − q_j)ᵀu ≥ −γ h/4,
    as (a_x, a_y, b)."""
    dx = qix - qjx
    dy = qiy - qjy
    return dx, dy, -0.25 * gamma * (dx * dx + dy * dy - dist * dist)


@kernel(inline="always")
def robust_pair_rows(
    qix: float, qiy: float, qjx: float, qjy: float, min_distance: float, margin: float,
    gamma: float,
) -> tuple[float, float, float, float, float, bool]:  # fmt: skip
    """Robot i's share of the pair barrier h = ‖p‖² − D² (p = q_i − q_j) made robust to the
    true p lying anywhere in the disc of radius ``margin`` (m_ij) around the believed p̂
    (module docstring, "Robust pair rows"): the two rows n(±α)ᵀu ≥ c', n(±α) the unit
    vector p̂/‖p̂‖ rotated by ±α, sin α = m_e/‖p̂‖, m_e = min(m_ij, sin(ROBUST_ALPHA_MAX) ‖p̂‖),
    c' = c if c ≥ 0 else c cos α, c = −γ (r_w² − D²)/(4 r_w) at the worst-case distance
    r_w = ‖p̂‖ − m_e. Both rows scaled by ‖p̂‖: (a1_x, a1_y, a2_x, a2_y, b, True). With
    m_ij = 0 or p̂ = 0: the nominal row (q_i − q_j)ᵀu ≥ −γ (‖p̂‖² − D²)/4 as (a_x, a_y, 0, 0,
    b, False), bit for bit :func:`pair_row`'s."""
    dx = qix - qjx
    dy = qiy - qjy
    rr = dx * dx + dy * dy
    if margin <= 0.0 or rr == 0.0:
        return dx, dy, 0.0, 0.0, -0.25 * gamma * (rr - min_distance * min_distance), False
    r = math.sqrt(rr)
    me = min(margin, ROBUST_SIN_MAX * r)
    s = me / r  # sin α
    co = math.sqrt(max(1.0 - s * s, 0.0))  # cos α
    rw = r - me  # ≥ (1 − sin α_max) r > 0
    c = -0.25 * gamma * (rw * rw - min_distance * min_distance) / rw
    if c < 0.0:
        c *= co
    # n(±α) ‖p̂‖ = cos α p̂ ± sin α p̂⊥, p̂⊥ = (−p̂_y, p̂_x)
    return co * dx - s * dy, co * dy + s * dx, co * dx + s * dy, co * dy - s * dx, r * c, True


@kernel(inline="always")
def circle_row(
    qx: float, qy: float, cx: float, cy: float, radius: float, gamma: float
) -> tuple[float, float, float]:
    """Circle barrier h = ‖q − o‖² − ρ_c²: 2(q − o)ᵀu ≥ −γ h, as (a_x, a_y, b) (``radius`` is
    ρ_c = R + obstacle_margin + m_i)."""
    dx = qx - cx
    dy = qy - cy
    return 2.0 * dx, 2.0 * dy, -gamma * (dx * dx + dy * dy - radius * radius)


@kernel(inline="always")
def wall_row(
    qx: float, qy: float, sx: float, sy: float, ex: float, ey: float, clearance: float,
    gamma: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Wall barrier h = dist(q, segment) − ρ_w: nᵀu ≥ −γ h, n the unit vector from the
    closest point of the segment to q, as (a_x, a_y, b) (``clearance`` is ρ_w); a zero row
    (n undefined) on the wall itself."""
    zx, zy, _ = wall_beta_agent(qx, qy, sx, sy, ex, ey)
    dist = math.sqrt(zx * zx + zy * zy)
    b = -gamma * (dist - clearance)
    if dist == 0.0:
        return 0.0, 0.0, b
    return -zx / dist, -zy / dist, b


@kernel(inline="always")
def input_box_count(ur: UnicycleRecord) -> int:
    """Number of input-box rows :func:`safety_constraints_row` writes first: 2 for |v| ≤ v_max
    if finite, then 2 for |ω| ≤ ω_max if finite (the hard rows of :func:`qp_project_2d`)."""
    return 2 * math.isfinite(ur.speed_max) + 2 * math.isfinite(ur.omega_max)


@kernel(inline="always")
def _keep(ax: float, ay: float, b: float, u_max: float) -> bool:
    """Whether a_kᵀu ≥ b_k can ever be active inside the input box: not if
    b_k < −‖a_k‖ u_max (‖u‖ ≤ u_max there, so a_kᵀu ≥ −‖a_k‖ ‖u‖ ≥ b_k), tested as
    b_k < 0 and b_k² > ‖a_k‖² u_max² (no square root; never true for u_max = inf)."""
    return not (b < 0.0 and b * b > (ax * ax + ay * ay) * (u_max * u_max))


@kernel(_nrt=False)
def safety_constraints_row(
    i: int, q: FloatArray, sigma: FloatArray, nbr_idx: NDArray[np.int64], n0: int, n1: int,
    obs, th: float, ur: UnicycleRecord, sr: SafetyRecord, a_out: FloatArray,
    b_out: FloatArray,
) -> int:  # fmt: skip
    """Robot i's constraints a_kᵀu ≥ b_k (module docstring), written to a_out[:m], b_out[:m].

    Parameters
    ----------
    i : the robot.
    q : (N, 2) positions of the offset points, m — the beliefs the robots broadcast.
    sigma : (N,) position-estimate std σ, m (read with ``margin = "covariance"`` only; any
        array, e.g. ``np.empty(0)``, otherwise).
    nbr_idx, n0, n1 : robot i's neighbours ``nbr_idx[n0:n1]`` (i itself skipped).
    obs : the obstacles, a record with ``circle_centers`` (K, 2), ``circle_radii`` (K,),
        ``wall_starts``, ``wall_ends`` (W, 2) (:class:`~avtflock.model.controllers.ObstacleArrays`).
    th : rad, the heading the robot steers with (as given to offset_inputs).
    ur, sr : the unicycle's and the filter's records.
    a_out, b_out : (M, 2), (M,) scratch, M ≥ :func:`constraint_capacity` (n1 − n0, K, W).

    Returns
    -------
    m : rows written: first the input box (:func:`input_box_count` hard rows), then the
        neighbours, circles and walls whose constraint can be active inside the box (rows with
        b_k < −‖a_k‖ u_max, u_max = √(v_max² + l² ω_max²), are left out; none when v_max or
        ω_max is inf).
    """
    # Input box (eq. (16)): ∓(cos θ u_x + sin θ u_y) ≥ −v_max, ±(sin θ u_x − cos θ u_y) ≥ −l ω_max.
    co = math.cos(th)
    si = math.sin(th)
    m = 0
    if math.isfinite(ur.speed_max):
        a_out[0, 0], a_out[0, 1], b_out[0] = -co, -si, -ur.speed_max
        a_out[1, 0], a_out[1, 1], b_out[1] = co, si, -ur.speed_max
        m = 2
    if math.isfinite(ur.omega_max):
        lw = ur.offset * ur.omega_max
        a_out[m, 0], a_out[m, 1], b_out[m] = si, -co, -lw
        a_out[m + 1, 0], a_out[m + 1, 1], b_out[m + 1] = -si, co, -lw
        m += 2
    lw = ur.offset * ur.omega_max
    u_max = math.sqrt(ur.speed_max * ur.speed_max + lw * lw)
    covariance = sr.margin_mode == MARGIN_COVARIANCE
    sigma_i = sigma[i] if covariance else 0.0
    qx = q[i, 0]
    qy = q[i, 1]
    for e in range(n0, n1):
        j = nbr_idx[e]
        if j == i or (q[j, 0] - qx) ** 2 + (q[j, 1] - qy) ** 2 >= sr.radius * sr.radius:
            continue
        if covariance:  # the robust pair rows (module docstring)
            mij = min(sr.confidence * (sigma_i + sigma[j]), sr.margin_max)
            ax, ay, a2x, a2y, b, two = robust_pair_rows(
                qx, qy, q[j, 0], q[j, 1], sr.min_distance, mij, sr.gamma
            )
            if _keep(ax, ay, b, u_max):
                a_out[m, 0], a_out[m, 1], b_out[m] = ax, ay, b
                m += 1
            if two and _keep(a2x, a2y, b, u_max):
                a_out[m, 0], a_out[m, 1], b_out[m] = a2x, a2y, b
                m += 1
            continue
        dist = pair_distance(sr, sigma_i, 0.0)
        ax, ay, b = pair_row(qx, qy, q[j, 0], q[j, 1], dist, sr.gamma)
        if _keep(ax, ay, b, u_max):
            a_out[m, 0], a_out[m, 1], b_out[m] = ax, ay, b
            m += 1
    own = sr.obstacle_margin + robot_margin(sr, sigma_i)
    centers = obs.circle_centers
    radii = obs.circle_radii
    for c in range(radii.shape[0]):
        ax, ay, b = circle_row(qx, qy, centers[c, 0], centers[c, 1], radii[c] + own, sr.gamma)
        if _keep(ax, ay, b, u_max):
            a_out[m, 0], a_out[m, 1], b_out[m] = ax, ay, b
            m += 1
    starts = obs.wall_starts
    ends = obs.wall_ends
    for w in range(starts.shape[0]):
        ax, ay, b = wall_row(
            qx, qy, starts[w, 0], starts[w, 1], ends[w, 0], ends[w, 1], own, sr.gamma
        )
        if _keep(ax, ay, b, u_max):
            a_out[m, 0], a_out[m, 1], b_out[m] = ax, ay, b
            m += 1
    return m


# ---------------------------------------------------------------- the 2-D QP


@kernel(inline="always")
def _bound(bk: float, nk: float, soft: bool, relax: float) -> float:
    """A row's bound, relaxed by relax ‖a_k‖ if soft (the fallback's second stage)."""
    return bk - relax * nk if soft else bk


@kernel(inline="always")
def _row(
    a: FloatArray, b: FloatArray, norms: FloatArray, k: int, n_hard: int, relax: float,
    ux: float, uy: float,
) -> tuple[float, float, float]:  # fmt: skip
    """Row k at u: its norm ‖a_k‖, its (relaxed) bound b_k and its slack a_kᵀu − b_k."""
    nk = norms[k]
    bk = _bound(b[k], nk, k >= n_hard, relax)
    return nk, bk, a[k, 0] * ux + a[k, 1] * uy - bk


@kernel(inline="always")
def _slack_ok(slack: float, nk: float, bk: float, scale: float, kappa: float) -> bool:
    """a_kᵀu − b_k ≥ −(RTOL + KAPPA_TOL κ)(‖a_k‖ S + |b_k|) (:data:`RTOL`)."""
    return slack >= -(RTOL + KAPPA_TOL * kappa) * (nk * scale + abs(bk))


@kernel(_nrt=False)
def _satisfies_others(
    a: FloatArray, b: FloatArray, norms: FloatArray, m: int, n_hard: int, relax: float,
    ux: float, uy: float, scale: float, kappa: float, skip1: int, skip2: int,
) -> bool:  # fmt: skip
    """Whether u satisfies every non-zero row but skip1 and skip2 (the lines it lies on);
    S and κ as in :data:`RTOL`."""
    ok = True
    for k in range(m):
        nk, bk, slack = _row(a, b, norms, k, n_hard, relax, ux, uy)
        if k != skip1 and k != skip2 and nk != 0.0 and not _slack_ok(slack, nk, bk, scale, kappa):
            ok = False
            break
    return ok


@kernel(_nrt=False)
def _project(
    rx: float, ry: float, a: FloatArray, b: FloatArray, m: int, n_hard: int, relax: float,
    norms: FloatArray, scale: float,
) -> tuple[int, float, float]:  # fmt: skip
    """Active-set enumeration of min ‖u − r‖² s.t. the non-zero rows (module docstring):
    (UNCHANGED, r) if r is feasible, (MODIFIED, u*) if the optimum is found, (−1, r) if no
    candidate is feasible (infeasible, or hidden by rounding); S as in :data:`RTOL`."""
    violated = False
    lower = 0.0  # the largest squared distance from r to a violated half-plane
    for k in range(m):
        nk, bk, slack = _row(a, b, norms, k, n_hard, relax, rx, ry)
        if nk != 0.0 and not _slack_ok(slack, nk, bk, scale, 1.0):
            violated = True
            lower = max(lower, slack * slack / (nk * nk))
    if not violated:
        return UNCHANGED, rx, ry
    # One active row k: u = r + λ a_k, λ = (b_k − a_kᵀr)/‖a_k‖² > 0. Only rows as far as the
    # farthest violated one can be optimal (every feasible point is that far from r).
    for k in range(m):
        nk, bk, slack = _row(a, b, norms, k, n_hard, relax, rx, ry)
        if nk == 0.0 or _slack_ok(slack, nk, bk, scale, 1.0):
            continue
        if slack * slack / (nk * nk) < lower * (1.0 - 1e-9):
            continue
        lam = -slack / (nk * nk)
        ux = rx + lam * a[k, 0]
        uy = ry + lam * a[k, 1]
        if _satisfies_others(a, b, norms, m, n_hard, relax, ux, uy, scale, 1.0, k, -1):
            return MODIFIED, ux, uy
    # Two active rows j, k (j violated by r: if neither were, u* = r): u = r + λ_j a_j + λ_k a_k
    # on both lines, with λ ≥ 0; KKT then certifies the optimum.
    for j in range(m):
        nj, bj, sj = _row(a, b, norms, j, n_hard, relax, rx, ry)
        if nj == 0.0 or _slack_ok(sj, nj, bj, scale, 1.0):
            continue
        for k in range(m):
            if k == j:
                continue
            nk, bk, sk = _row(a, b, norms, k, n_hard, relax, rx, ry)
            if nk == 0.0:
                continue
            if k < j and not _slack_ok(sk, nk, bk, scale, 1.0):
                continue  # both violated: seen as (k, j)
            # Cramer on the rows (a_jᵀδ = −s_j, a_kᵀδ = −s_k, δ = u − r) and on the columns
            # ([a_j a_k] λ = δ), with the cross product a_j × a_k (the Gram determinant
            # ‖a_j‖²‖a_k‖² − (a_jᵀa_k)² = (a_j × a_k)², computed without its cancellation).
            cr = a[j, 0] * a[k, 1] - a[j, 1] * a[k, 0]
            sine = cr / nj / nk  # in this order: no underflow of ‖a_j‖²‖a_k‖²
            if sine * sine <= PARALLEL:
                continue
            inv = 1.0 / cr
            dx = (sk * a[j, 1] - sj * a[k, 1]) * inv
            dy = (sj * a[k, 0] - sk * a[j, 0]) * inv
            lj = (dx * a[k, 1] - dy * a[k, 0]) * inv
            lk = (dy * a[j, 0] - dx * a[j, 1]) * inv
            floor = -RTOL * (abs(lj) + abs(lk))
            if lj < floor or lk < floor:
                continue
            ux = rx + dx
            uy = ry + dy
            kappa = min(1.0 / abs(sine), KAPPA_MAX)
            if _satisfies_others(a, b, norms, m, n_hard, relax, ux, uy, scale, kappa, j, k):
                return MODIFIED, ux, uy
    return -1, rx, ry


@kernel(_nrt=False)
def _violation(
    ux: float, uy: float, a: FloatArray, b: FloatArray, m: int, n_hard: int, norms: FloatArray,
    scale: float, kappa: float,
) -> float:  # fmt: skip
    """max over the soft non-zero rows of (b_k − a_kᵀu)/‖a_k‖ (−inf if none) when u satisfies
    the hard rows, +inf when it does not; S and κ as in :data:`RTOL`."""
    worst = -math.inf
    for k in range(m):
        nk = norms[k]
        slack = a[k, 0] * ux + a[k, 1] * uy - b[k]
        if nk == 0.0:
            continue
        if k >= n_hard:
            worst = max(worst, -slack / nk)
        elif not _slack_ok(slack, nk, b[k], scale, kappa):
            worst = math.inf
            break
    return worst


@kernel(inline="always")
def _line(
    ax: float, ay: float, b: float, n: float, a2x: float, a2y: float, b2: float, n2: float,
    tie: bool,
) -> tuple[float, float, float]:  # fmt: skip
    """A line νᵀu = c of the fallback: a row's, âᵀu = b̂, or the tie of two soft rows,
    (â − â_2)ᵀu = b̂ − b̂_2 (â = a/‖a‖, b̂ = b/‖a‖)."""
    if not tie:
        return ax / n, ay / n, b / n
    return ax / n - a2x / n2, ay / n - a2y / n2, b / n - b2 / n2


@kernel(inline="always")
def _meet(n1x, n1y, c1, n2x, n2y, c2) -> tuple[bool, float, float, float]:
    """The intersection of two lines νᵀu = c (False if parallel, or if a ν vanishes: a tie of
    two rows with the same normal) and its condition number κ = ‖ν_1‖ ‖ν_2‖ / |ν_1 × ν_2|
    (capped at KAPPA_MAX)."""
    l1 = math.sqrt(n1x * n1x + n1y * n1y)
    l2 = math.sqrt(n2x * n2x + n2y * n2y)
    if l1 <= 1e-12 or l2 <= 1e-12:
        return False, 0.0, 0.0, 1.0
    det = n1x * n2y - n1y * n2x
    sine = det / l1 / l2
    if sine * sine <= PARALLEL:
        return False, 0.0, 0.0, 1.0
    kappa = min(1.0 / abs(sine), KAPPA_MAX)
    return True, (c1 * n2y - c2 * n1y) / det, (n1x * c2 - n2x * c1) / det, kappa


@kernel(inline="always")
def _foot(nx, ny, c, rx, ry) -> tuple[bool, float, float]:
    """The point of the line νᵀu = c closest to r (False for a vanishing ν)."""
    nn = nx * nx + ny * ny
    if nn <= 1e-24:
        return False, 0.0, 0.0
    s = (c - nx * rx - ny * ry) / nn
    return True, rx + s * nx, ry + s * ny


@kernel(_nrt=False)
def _better(
    ok: bool, x: float, y: float, kap: float, best: float, bx: float, by: float,
    a: FloatArray, b: FloatArray, m: int, n_hard: int, norms: FloatArray, scale: float,
) -> tuple[float, float, float]:  # fmt: skip
    """(t, x, y) of the candidate (x, y) if it exists (``ok``) and violates less than
    ``best`` (``kap``: the conditioning factor of :func:`_violation`), else (best, bx, by)."""
    if ok:
        t = _violation(x, y, a, b, m, n_hard, norms, scale, kap)
        if t < best:
            return t, x, y
    return best, bx, by


@kernel(_nrt=False)
def _least_violation(
    rx: float, ry: float, a: FloatArray, b: FloatArray, m: int, n_hard: int, norms: FloatArray,
    scale: float,
) -> tuple[float, float, float]:  # fmt: skip
    """t* and an input attaining it (module docstring: the fallback's LP, by enumeration of
    the candidates for its vertices); t* = +inf if no candidate satisfies the hard rows; S as
    in :data:`RTOL`."""
    best, bx, by = _violation(rx, ry, a, b, m, n_hard, norms, scale, 1.0), rx, ry
    for p in range(n_hard):  # hard lines: feet, with a later hard line, with a tie line
        if norms[p] == 0.0:
            continue
        n1x, n1y, c1 = _line(a[p, 0], a[p, 1], b[p], norms[p], 0.0, 0.0, 0.0, 1.0, False)
        ok, x, y = _foot(n1x, n1y, c1, rx, ry)
        best, bx, by = _better(ok, x, y, 1.0, best, bx, by, a, b, m, n_hard, norms, scale)
        for p2 in range(p + 1, n_hard):
            if norms[p2] == 0.0:
                continue
            n2x, n2y, c2 = _line(a[p2, 0], a[p2, 1], b[p2], norms[p2], 0.0, 0.0, 0.0, 1.0, False)
            ok, x, y, kap = _meet(n1x, n1y, c1, n2x, n2y, c2)
            best, bx, by = _better(ok, x, y, kap, best, bx, by, a, b, m, n_hard, norms, scale)
        for i in range(n_hard, m):
            if norms[i] == 0.0:
                continue
            for j in range(i + 1, m):
                if norms[j] == 0.0:
                    continue
                n2x, n2y, c2 = _line(
                    a[i, 0], a[i, 1], b[i], norms[i], a[j, 0], a[j, 1], b[j], norms[j], True
                )
                ok, x, y, kap = _meet(n1x, n1y, c1, n2x, n2y, c2)
                best, bx, by = _better(ok, x, y, kap, best, bx, by, a, b, m, n_hard, norms, scale)
    for i in range(n_hard, m):  # tie lines: feet, with a later tie line sharing row i
        if norms[i] == 0.0:
            continue
        for j in range(i + 1, m):
            if norms[j] == 0.0:
                continue
            n1x, n1y, c1 = _line(
                a[i, 0], a[i, 1], b[i], norms[i], a[j, 0], a[j, 1], b[j], norms[j], True
            )
            ok, x, y = _foot(n1x, n1y, c1, rx, ry)
            best, bx, by = _better(ok, x, y, 1.0, best, bx, by, a, b, m, n_hard, norms, scale)
            for k in range(j + 1, m):
                if norms[k] == 0.0:
                    continue
                n2x, n2y, c2 = _line(
                    a[i, 0], a[i, 1], b[i], norms[i], a[k, 0], a[k, 1], b[k], norms[k], True
                )
                ok, x, y, kap = _meet(n1x, n1y, c1, n2x, n2y, c2)
                best, bx, by = _better(ok, x, y, kap, best, bx, by, a, b, m, n_hard, norms, scale)
    return best, bx, by


@kernel(_nrt=False)
def qp_project_2d(
    ux_ref: float, uy_ref: float, a: FloatArray, b: FloatArray, m: int, n_hard: int,
    norms: FloatArray,
) -> tuple[int, float, float]:  # fmt: skip
    """Exact solution of min ‖u − u_ref‖² s.t. a[k]ᵀu ≥ b[k], k < m (module docstring).

    Parameters
    ----------
    ux_ref, uy_ref : the reference command u_ref, m/s.
    a, b : (≥ m, 2), (≥ m,) the rows; rows k < n_hard are hard (the input box: kept in the
        infeasible fallback), the others soft.
    m, n_hard : rows used, hard rows among them (the first).
    norms : (≥ m,) scratch (filled with ‖a_k‖).

    Returns
    -------
    (status, ux, uy) : status UNCHANGED (0: u_ref returned as given, bit for bit), MODIFIED
        (1: the constrained optimum) or INFEASIBLE (2: no u satisfies every row; the
        least-violating input closest to u_ref, the hard rows satisfied).
    """
    # The common case first, O(m), without square roots or divisions: u_ref feasible (to the
    # tolerance with |a_x| + |a_y| ≥ ‖a_k‖, looser than the enumeration's: what fails here
    # fails there too).
    rn = math.sqrt(ux_ref * ux_ref + uy_ref * uy_ref)
    feasible = True
    for k in range(m):
        ax = a[k, 0]
        ay = a[k, 1]
        if not _slack_ok(ax * ux_ref + ay * uy_ref - b[k], abs(ax) + abs(ay), b[k], rn, 1.0):
            feasible = False
    if feasible:
        return UNCHANGED, ux_ref, uy_ref
    impossible = False  # a zero row a_k = 0 with b_k > 0
    top_b, top_n = 0.0, 1.0  # the row of the largest |b_k|/‖a_k‖, compared without dividing
    for k in range(m):
        nk = math.sqrt(a[k, 0] * a[k, 0] + a[k, 1] * a[k, 1])
        norms[k] = nk
        impossible = impossible or (nk == 0.0 and b[k] > 0.0)
        if nk != 0.0 and abs(b[k]) * top_n > top_b * nk:
            top_b, top_n = abs(b[k]), nk
    scale = rn + top_b / top_n  # S = ‖u_ref‖ + max_k |b_k|/‖a_k‖ (RTOL)
    code, ux, uy = _project(ux_ref, uy_ref, a, b, m, n_hard, 0.0, norms, scale)  # zero rows aside
    if code >= 0:
        return (INFEASIBLE if impossible else code), ux, uy
    # Infeasible (or a feasible optimum rounding hid): the least-violating input. The LP is
    # then bounded (t ≤ 0 would make the rows feasible), its optimum at a candidate.
    hard = n_hard
    t, lx, ly = _least_violation(ux_ref, uy_ref, a, b, m, hard, norms, scale)
    if t == math.inf:  # the hard rows alone are infeasible: every row soft
        hard = 0
        t, lx, ly = _least_violation(ux_ref, uy_ref, a, b, m, hard, norms, scale)
    feasible = not impossible and t <= RTOL * scale
    code, ux, uy = _project(ux_ref, uy_ref, a, b, m, hard, max(t, 0.0), norms, scale)
    if code < 0:
        ux, uy = lx, ly
    return (MODIFIED if feasible else INFEASIBLE), ux, uy


# ---------------------------------------------------------------- the filter


@kernel(_nrt=False)
def box_only(
    ux_ref: float, uy_ref: float, a: FloatArray, b: FloatArray, m: int, n_hard: int,
    norms: FloatArray,
) -> bool:  # fmt: skip
    """Whether the optimum of :func:`qp_project_2d` (called before, status MODIFIED: ``norms``
    filled) is the projection of u_ref onto the hard rows alone (the input box): that
    projection, u_b, satisfies every soft row (barrier). Then u_b, optimal for the relaxed
    problem and feasible for the full one, is its optimum: no barrier active, the command
    changed only to fit the box. False without hard rows."""
    if n_hard == 0:
        return False
    top = 0.0
    for k in range(m):
        if norms[k] > 0.0:
            top = max(top, abs(b[k]) / norms[k])
    scale = math.sqrt(ux_ref * ux_ref + uy_ref * uy_ref) + top
    code, bx, by = _project(ux_ref, uy_ref, a, b, n_hard, n_hard, 0.0, norms, scale)
    if code < 0:
        return False
    return _satisfies_others(a, b, norms, m, n_hard, 0.0, bx, by, scale, 1.0, -1, -1)


@kernel(inline="always")
def _classify(
    status: int, ux_ref: float, uy_ref: float, a: FloatArray, b: FloatArray, m: int,
    n_hard: int, norms: FloatArray,
) -> int:  # fmt: skip
    """MODIFIED told apart: BOX_ONLY if only the input box was active (:func:`box_only`)."""
    if status == MODIFIED and box_only(ux_ref, uy_ref, a, b, m, n_hard, norms):
        return BOX_ONLY
    return status


@kernel(_nrt=False)
def safety_filter_row(
    i: int, ux_ref: float, uy_ref: float, q: FloatArray, sigma: FloatArray,
    nbr_idx: NDArray[np.int64], n0: int, n1: int, obs, th: float, ur: UnicycleRecord,
    sr: SafetyRecord, a_buf: FloatArray, b_buf: FloatArray, norm_buf: FloatArray,
) -> tuple[int, float, float]:  # fmt: skip
    """Robot i's filtered command: :func:`safety_constraints_row` then :func:`qp_project_2d`
    (arguments as there; a_buf, b_buf, norm_buf (M, 2), (M,), (M,) scratch, M ≥
    :func:`constraint_capacity`). Returns (status, ux, uy), status UNCHANGED, MODIFIED (a
    barrier active), INFEASIBLE or BOX_ONLY (only the input box active, :func:`box_only`; the
    command is the same as MODIFIED's would be); (UNCHANGED, u_ref) when the filter is off
    (``sr.enabled`` false)."""
    if not sr.enabled:
        return UNCHANGED, ux_ref, uy_ref
    m = safety_constraints_row(i, q, sigma, nbr_idx, n0, n1, obs, th, ur, sr, a_buf, b_buf)
    n_hard = input_box_count(ur)
    status, ux, uy = qp_project_2d(ux_ref, uy_ref, a_buf, b_buf, m, n_hard, norm_buf)
    return _classify(status, ux_ref, uy_ref, a_buf, b_buf, m, n_hard, norm_buf), ux, uy
