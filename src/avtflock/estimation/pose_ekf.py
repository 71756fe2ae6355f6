"""Pose EKF of one robot without a compass: state s = [x, y, θ, b, k, β] (offset point,
heading, a range bias common to all links, the gyro/odometry turn-rate scale and bias),
driven by odometry, updated by ranges with gating and Huber weights. The ``pose-ekf``
estimator; compiled kernels on robot i's rows.

Motion (the offset point q of eq. (14) of a unicycle, eq. (13), (15)) with the true turn rate
ω = k ω_m + β of the measured ω_m (odometry self-calibration, an augmented-state EKF as in
Martinelli, Tomatis & Siegwart, IROS 2003 / IEEE T-RO 23(5) 2007); b, k, β random walks:

    ω = k ω_m + β,  q̇ = [v cos θ − l ω sin θ, v sin θ + l ω cos θ],  θ̇ = ω,
    ḃ = k̇ = β̇ = 0

- Predict over Δt with the measured [v, ω_m] (Euler): s ← s + Δt f(s, u),
  P ← F P Fᵀ + Δt² G Σ_u Gᵀ + Δt diag(q_p, q_p, q_θ, q_b, q_k, q_β), F = I + Δt ∂f/∂s,
  G = ∂f/∂u, Σ_u = diag(σ_v², σ_ω²). The non-trivial entries of ∂f/∂s:
  ∂q̇/∂θ = [−v sin θ − l ω cos θ, v cos θ − l ω sin θ], ∂(q̇, θ̇)/∂k = ω_m [−l sin θ, l cos θ, 1],
  ∂(q̇, θ̇)/∂β = [−l sin θ, l cos θ, 1]; G's ω column is k [−l sin θ, l cos θ, 1].
- Update with a range z to an anchor a: h(s) = ‖q − a‖ + b, H = [(q − a)ᵀ/‖q − a‖, 0, 1, 0, 0],
  S = H P Hᵀ + R, ν = z − h. Gate: rejected when ν²/S > g² (``gate`` > 0; g = 3: 99.7 % of
  the Gaussian innovations pass). Huber: with |ν|/√S > k the measurement variance is inflated
  by |ν|/(k √S) (the EKF form of Huber's M-estimator: the influence of a large innovation is
  bounded). K = P Hᵀ / S, s ← s + K ν, P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ (Joseph form).

A state whose prior std is 0 (``bias_std``, ``omega_scale_std``, ``omega_bias_std``; the
defaults) stays at its prior (b = 0, k = 1, β = 0) with zero covariance — the filter is then
exactly the plain pose EKF (every extra term is an exact 0). The covariance of robot i is the
row ``cov[i]`` of 36 entries (the 6 × 6 matrix, row-major).

References
----------
Thrun, Burgard & Fox, *Probabilistic Robotics* (2005), §7.4 (EKF localisation); Huber (1964)
and Zoubir et al., *Robust Estimation in Signal Processing* (2012) for the robust update;
Kaplan & Hegarty, *Understanding GPS* (2006) for the common clock-bias state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np
from annotated_types import Ge, Gt

from avtflock._jit import kernel
from avtflock.estimation._plugin import Estimator

#: Below this distance (m) from an anchor a range carries no direction: no update.
MIN_ANCHOR_DISTANCE = 1e-9
#: State size [x, y, θ, b, k, β] and covariance row length.
STATE = 6
COV = STATE * STATE


class PoseEKFRecord(NamedTuple):
    """:class:`PoseEKFParams` for the compiled kernels (module docstring's symbols)."""

    initial_std: float  # σ_0, m
    initial_heading_std: float  # σ_θ, rad
    bias_std: float  # σ_b, m (0: no bias state)
    position_noise: float  # q_p, m²/s
    heading_noise: float  # q_θ, rad²/s
    bias_noise: float  # q_b, m²/s
    measurement_variance: float  # R, m²
    odometry_v_std: float  # σ_v, m/s
    odometry_omega_std: float  # σ_ω, rad/s
    gate: float  # g (0: no gating)
    huber: float  # k (0: no Huber weights)
    omega_scale_std: float  # σ_k (0: no scale state)
    omega_bias_std: float  # σ_β, rad/s (0: no turn-rate bias state)
    omega_scale_noise: float  # q_k, 1/s
    omega_bias_noise: float  # q_β, rad²/s³


@dataclass(frozen=True)
class PoseEKFParams:
    """``[estimator.pose_ekf]``: the pose EKF (module docstring).

    Attributes
    ----------
    initial_std : float ≥ 0, m — prior std of the start position (known: small).
    initial_heading_std : float > 0, rad — prior std of the heading (unknown: large).
    bias_std : float ≥ 0, m — prior std of the common range bias (0, the default: no bias
        state). Off by default: on ``paper`` a bias state started at GPS loss with every
        anchor on one side (robot 3 at 600 s) traded bias against range and diverged in 3 of
        20 seeds; `avtflock replay` turns it on (0.2 m) for logs whose anchors are fixed
        around the robot (a UWB radio's delay, observable there).
    position_noise : float > 0, m²/s — q_p; heading_noise : float ≥ 0, rad²/s — q_θ;
    bias_noise : float ≥ 0, m²/s — q_b (a slowly drifting bias).
    measurement_variance : float > 0, m² — R.
    odometry_v_std, odometry_omega_std : float ≥ 0 — σ_v (m/s), σ_ω (rad/s) assumed.
    gate : float ≥ 0 — Mahalanobis gate g in innovation σ (0: none).
    huber : float ≥ 0 — Huber threshold k in innovation σ (0: none).
    omega_scale_std : float ≥ 0 — prior std of the turn-rate scale k around 1 (0, the
        default: no scale state). A wrong wheel base or swapped wheels make k ≠ 1 (the
        libRSF log: k ≈ −0.57); a prior std ≥ 1 lets the filter find even the sign.
    omega_bias_std : float ≥ 0, rad/s — prior std of the turn-rate bias β (0: none; a
        drifting gyro, ``sensors.odometry.omega_bias`` in the simulator).
    omega_scale_noise : float ≥ 0, 1/s — q_k; omega_bias_noise : float ≥ 0, rad²/s³ — q_β.
    """

    initial_std: Annotated[float, Ge(0)] = 0.05
    initial_heading_std: Annotated[float, Gt(0)] = math.pi
    bias_std: Annotated[float, Ge(0)] = 0.0
    position_noise: Annotated[float, Gt(0)] = 0.01
    heading_noise: Annotated[float, Ge(0)] = 0.5
    bias_noise: Annotated[float, Ge(0)] = 1e-5
    measurement_variance: Annotated[float, Gt(0)] = 0.0025
    odometry_v_std: Annotated[float, Ge(0)] = 0.02
    odometry_omega_std: Annotated[float, Ge(0)] = 0.5
    gate: Annotated[float, Ge(0)] = 0.0
    huber: Annotated[float, Ge(0)] = 2.0
    omega_scale_std: Annotated[float, Ge(0)] = 0.0
    omega_bias_std: Annotated[float, Ge(0)] = 0.0
    omega_scale_noise: Annotated[float, Ge(0)] = 0.0
    omega_bias_noise: Annotated[float, Ge(0)] = 0.0

    def record(self) -> PoseEKFRecord:
        return PoseEKFRecord(
            float(self.initial_std), float(self.initial_heading_std), float(self.bias_std),
            float(self.position_noise), float(self.heading_noise), float(self.bias_noise),
            float(self.measurement_variance), float(self.odometry_v_std),
            float(self.odometry_omega_std), float(self.gate), float(self.huber),
            float(self.omega_scale_std), float(self.omega_bias_std),
            float(self.omega_scale_noise), float(self.omega_bias_noise),
        )  # fmt: skip


@kernel
def pose_ekf_start(
    state: np.ndarray, cov: np.ndarray, i: int, x: float, y: float, heading: float,
    pr: PoseEKFRecord,
) -> None:  # fmt: skip
    """Robot i's prior: at (x, y) with std σ_0, heading ``heading`` (0 if unknown, NaN) with
    std σ_θ, bias 0 with std σ_b, turn-rate scale 1 with std σ_k and bias 0 with std σ_β."""
    for a in range(COV):
        cov[i, a] = 0.0
    state[i, 0] = x
    state[i, 1] = y
    state[i, 2] = heading if heading == heading else 0.0
    state[i, 3] = 0.0
    state[i, 4] = 1.0
    state[i, 5] = 0.0
    cov[i, 0 * STATE + 0] = pr.initial_std * pr.initial_std
    cov[i, 1 * STATE + 1] = pr.initial_std * pr.initial_std
    cov[i, 2 * STATE + 2] = pr.initial_heading_std * pr.initial_heading_std
    cov[i, 3 * STATE + 3] = pr.bias_std * pr.bias_std
    cov[i, 4 * STATE + 4] = pr.omega_scale_std * pr.omega_scale_std
    cov[i, 5 * STATE + 5] = pr.omega_bias_std * pr.omega_bias_std


@kernel
def pose_ekf_predict(
    state: np.ndarray, cov: np.ndarray, i: int, v: float, w: float, dt: float, offset: float,
    pr: PoseEKFRecord,
) -> None:  # fmt: skip
    """Robot i's prediction over dt with the measured [v, ω_m] (module docstring), in place."""
    th = state[i, 2]
    k = state[i, 4]
    c = math.cos(th)
    s = math.sin(th)
    we = k * w + state[i, 5]  # the turn rate the filter believes
    state[i, 0] += dt * (v * c - offset * we * s)
    state[i, 1] += dt * (v * s + offset * we * c)
    state[i, 2] += dt * we
    # F = I + dt ∂f/∂s: column θ (rows x, y), columns k and β (rows x, y, θ)
    f02 = dt * (-v * s - offset * we * c)
    f12 = dt * (v * c - offset * we * s)
    f05 = dt * (-offset * s)
    f15 = dt * (offset * c)
    f25 = dt
    f04 = f05 * w
    f14 = f15 * w
    f24 = f25 * w
    p = cov[i]
    # P ← F P Fᵀ: rows x, y from the old rows θ, k, β, then row θ; then the same on columns
    for col in range(STATE):
        p[0 * STATE + col] += (
            f02 * p[2 * STATE + col] + f04 * p[4 * STATE + col] + f05 * p[5 * STATE + col]
        )
        p[1 * STATE + col] += (
            f12 * p[2 * STATE + col] + f14 * p[4 * STATE + col] + f15 * p[5 * STATE + col]
        )
        p[2 * STATE + col] += f24 * p[4 * STATE + col] + f25 * p[5 * STATE + col]
    for row in range(STATE):
        p[row * STATE + 0] += (
            f02 * p[row * STATE + 2] + f04 * p[row * STATE + 4] + f05 * p[row * STATE + 5]
        )
        p[row * STATE + 1] += (
            f12 * p[row * STATE + 2] + f14 * p[row * STATE + 4] + f15 * p[row * STATE + 5]
        )
        p[row * STATE + 2] += f24 * p[row * STATE + 4] + f25 * p[row * STATE + 5]
    # + dt² G Σ_u Gᵀ, G = [[c, −l k s], [s, l k c], [0, k], 0, 0, 0]
    sv = pr.odometry_v_std * pr.odometry_v_std
    sw = pr.odometry_omega_std * pr.odometry_omega_std
    g = ((c, -offset * k * s), (s, offset * k * c), (0.0, k))
    for r in range(3):
        for q in range(3):
            p[r * STATE + q] += dt * dt * (g[r][0] * g[q][0] * sv + g[r][1] * g[q][1] * sw)
    p[0 * STATE + 0] += pr.position_noise * dt
    p[1 * STATE + 1] += pr.position_noise * dt
    p[2 * STATE + 2] += pr.heading_noise * dt
    p[3 * STATE + 3] += pr.bias_noise * dt
    if pr.omega_scale_std > 0.0:
        p[4 * STATE + 4] += pr.omega_scale_noise * dt
    if pr.omega_bias_std > 0.0:
        p[5 * STATE + 5] += pr.omega_bias_noise * dt


@kernel(inline="always")
def _joseph_update(
    state: np.ndarray, cov: np.ndarray, i: int, h0: float, h1: float, h2: float, h3: float,
    nu: float, r_var: float,
) -> None:  # fmt: skip
    """The scalar Kalman update of robot i with the measurement row H = [h0, h1, h2, h3, 0, 0],
    innovation ν and variance R: K = P Hᵀ / S, s ← s + K ν,
    P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ (Joseph form: symmetric and PSD by construction)."""
    p = cov[i]
    hv = (h0, h1, h2, h3, 0.0, 0.0)
    ph = np.empty(STATE)
    for r in range(STATE):
        ph[r] = (
            p[r * STATE + 0] * h0 + p[r * STATE + 1] * h1 + p[r * STATE + 2] * h2
            + p[r * STATE + 3] * h3
        )  # fmt: skip
    s_ = h0 * ph[0] + h1 * ph[1] + h2 * ph[2] + h3 * ph[3] + r_var
    if not s_ > 0.0:
        return
    k = np.empty(STATE)
    for r in range(STATE):
        k[r] = ph[r] / s_
        state[i, r] += k[r] * nu
    a = np.empty((STATE, STATE))
    for r in range(STATE):
        for q in range(STATE):
            a[r, q] = (1.0 if r == q else 0.0) - k[r] * hv[q]
    ap = np.empty((STATE, STATE))
    for r in range(STATE):
        for q in range(STATE):
            acc = 0.0
            for m in range(STATE):
                acc += a[r, m] * p[m * STATE + q]
            ap[r, q] = acc
    for r in range(STATE):
        for q in range(STATE):
            acc = 0.0
            for m in range(STATE):
                acc += ap[r, m] * a[q, m]
            p[r * STATE + q] = acc + k[r] * r_var * k[q]


@kernel
def pose_ekf_update(
    state: np.ndarray, cov: np.ndarray, i: int, ax: float, ay: float, z: float,
    pr: PoseEKFRecord,
) -> bool:  # fmt: skip
    """One range update of robot i (module docstring); False when gated out or too close."""
    dx = state[i, 0] - ax
    dy = state[i, 1] - ay
    d = math.sqrt(dx * dx + dy * dy)
    if not d > MIN_ANCHOR_DISTANCE:
        return False
    h0 = dx / d
    h1 = dy / d
    use_bias = pr.bias_std > 0.0
    h3 = 1.0 if use_bias else 0.0
    b = state[i, 3] if use_bias else 0.0
    p = cov[i]
    # H P Hᵀ (H = [h0, h1, 0, h3, 0, 0])
    hph = (
        h0 * (p[0 * STATE + 0] * h0 + p[0 * STATE + 1] * h1 + p[0 * STATE + 3] * h3)
        + h1 * (p[1 * STATE + 0] * h0 + p[1 * STATE + 1] * h1 + p[1 * STATE + 3] * h3)
        + h3 * (p[3 * STATE + 0] * h0 + p[3 * STATE + 1] * h1 + p[3 * STATE + 3] * h3)
    )
    r_var = pr.measurement_variance
    nu = z - (d + b)
    s_ = hph + r_var
    if pr.gate > 0.0 and nu * nu > pr.gate * pr.gate * s_:
        return False
    if pr.huber > 0.0:
        t = abs(nu) / math.sqrt(s_)
        if t > pr.huber:
            r_var = r_var * t / pr.huber
            s_ = hph + r_var
    _joseph_update(state, cov, i, h0, h1, 0.0, h3, nu, r_var)
    if not use_bias:
        state[i, 3] = 0.0
    return True


POSE_EKF = Estimator(
    name="pose-ekf",
    level="pose",
    summary="EKF of position, heading and a common range bias, with odometry; no compass",
    section="pose_ekf",
    params=PoseEKFParams,
    record=lambda params, sensors: params.record(),
    initial_std=lambda params: params.initial_std,
)


#: Floor of a GPS fix's variance (m²) in its update: an exact fix (σ = 0) stays a valid update.
MIN_FIX_VARIANCE = 1e-12


@kernel(inline="always")
def pose_ekf_fix(state: np.ndarray, cov: np.ndarray, i: int, x: float, y: float, var: float):
    """A GPS fix of robot i as a measurement of its position (H = [1, 0, 0, …], then
    [0, 1, 0, …]; variance ``var`` per axis, at least MIN_FIX_VARIANCE): the position goes to
    the fix and, through the covariance the motion built up, the heading is corrected too —
    so that a robot that loses GPS knows its heading (a reset of the position alone would
    leave the heading as uncertain as at the start)."""
    r_var = max(var, MIN_FIX_VARIANCE)
    _joseph_update(state, cov, i, 1.0, 0.0, 0.0, 0.0, x - state[i, 0], r_var)
    _joseph_update(state, cov, i, 0.0, 1.0, 0.0, 0.0, y - state[i, 1], r_var)


# The loops pass the estimators' parameter record as its (1,) array (numba's parallel loops
# take no structured scalars): these read ``[estimator.pose_ekf]`` from it.


@kernel
def pose_start(state, cov, i, x, y, heading, params) -> None:
    """:func:`pose_ekf_start` with the parameters of ``[estimator.pose_ekf]``."""
    pose_ekf_start(state, cov, i, x, y, heading, params[0].pose_ekf)


@kernel
def pose_predict(state, cov, i, v, w, dt, offset, params) -> None:
    """:func:`pose_ekf_predict` with the parameters of ``[estimator.pose_ekf]``."""
    pose_ekf_predict(state, cov, i, v, w, dt, offset, params[0].pose_ekf)


@kernel
def pose_update(state, cov, i, ax, ay, z, params) -> bool:
    """:func:`pose_ekf_update` with the parameters of ``[estimator.pose_ekf]``."""
    return pose_ekf_update(state, cov, i, ax, ay, z, params[0].pose_ekf)
