"""Range-only extended Kalman filter of a robot's position (the ``ekf`` and ``cooperative``
estimators): odometry prediction and sequential range updates of one robot, compiled kernels.

The state is the robot's offset point q (eq. (14)), a single integrator q̇ = G(θ) u with
G(θ) = [[cos θ, −l sin θ], [sin θ, l cos θ]] (eq. (15)) and u = [v, ω] the odometry. The
heading θ is taken as known (compass), as in dead reckoning. The covariance of each robot is
stored as its three distinct entries ``[P_xx, P_xy, P_yy]``.

- Predict (mean: the engine's dead reckoning with the measured inputs; covariance here):
  P ← P + Δt² G Σ_u Gᵀ + q_c Δt I, Σ_u = diag(σ_v², σ_ω²).
- Update with one range z to an anchor a: h(q) = ‖q − a‖, H = (q − a)ᵀ / h,
  S = H P Hᵀ + R + H P_a Hᵀ (P_a: the anchor's own covariance — zero for a GPS fix, the
  broadcast covariance of a GPS-denied neighbour in the cooperative filter), K = P Hᵀ / S,
  q ← q + K (z − h), P ← P − K S Kᵀ. Several ranges are applied one after the other, each
  linearised at the current mean, in increasing anchor order.

Pure kernels compiled with numba, on robot i's rows of the (N, 2) means and (N, 3)
covariances: no I/O, no configuration. The step loop calls them; the tests check them against
a textbook EKF written with NumPy matrices.

References
----------
Thrun, Burgard & Fox, *Probabilistic Robotics* (2005), §3.3 (EKF) and §7.4 (EKF
localisation with range measurements).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np
from annotated_types import Ge, Gt
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.estimation._plugin import Estimator

FloatArray = NDArray[np.float64]

#: Below this distance (m) from an anchor a range carries no direction: no update.
MIN_ANCHOR_DISTANCE = 1e-9


def isotropic_covariance(std: float | FloatArray, n: int) -> FloatArray:
    """Covariances ``[P_xx, P_xy, P_yy]`` (n, 3) of std² · I."""
    var = np.broadcast_to(np.asarray(std, dtype=float) ** 2, (n,))
    return np.column_stack([var, np.zeros(n), var])


class EKFRecord(NamedTuple):
    """The EKF's parameters for the compiled kernels (module docstring's symbols)."""

    process_noise: float  # q_c, m²/s
    measurement_variance: float  # R, m²
    odometry_v_std: float  # σ_v, m/s
    odometry_omega_std: float  # σ_ω, rad/s


@kernel(inline="always")
def ekf_predict_row(
    cov: FloatArray, i: int, theta: float, dt: float, offset: float, er: EKFRecord
) -> None:
    """P ← P + Δt² G(θ) Σ_u G(θ)ᵀ + q_c Δt I for robot i, in place (module docstring)."""
    sv = er.odometry_v_std * er.odometry_v_std
    sw = (offset * er.odometry_omega_std) ** 2
    co = math.cos(theta)
    si = math.sin(theta)
    cov[i, 0] += dt * dt * (co * co * sv + si * si * sw) + er.process_noise * dt
    cov[i, 1] += dt * dt * co * si * (sv - sw)
    cov[i, 2] += dt * dt * (si * si * sv + co * co * sw) + er.process_noise * dt


@kernel
def _predict_all(cov: FloatArray, theta: FloatArray, dt: float, offset: float, er: EKFRecord):
    for i in range(cov.shape[0]):
        ekf_predict_row(cov, i, theta[i], dt, offset, er)


def ekf_predict_covariance(
    cov: FloatArray,
    theta: FloatArray,
    dt: float,
    offset: float,
    v_std: float,
    omega_std: float,
    process_noise: float,
) -> FloatArray:
    """:func:`ekf_predict_row` for every robot: a new (N, 3) array (``cov`` is not changed)."""
    out = np.array(cov, dtype=float).reshape(-1, 3)
    theta = np.ascontiguousarray(np.asarray(theta, dtype=float).reshape(-1))
    er = EKFRecord(float(process_noise), 0.0, float(v_std), float(omega_std))
    _predict_all(out, theta, float(dt), float(offset), er)
    return out


@kernel(_nrt=False)
def ekf_range_update(
    mean: FloatArray,
    cov: FloatArray,
    i: int,
    ax: float,
    ay: float,
    a_cov: FloatArray,
    j: int,
    use_anchor_cov: bool,
    reading: float,
    measurement_variance: float,
) -> None:
    """One range update of robot i's EKF (mean (N, 2), covariance (N, 3) rows), in place, with
    an anchor at (ax, ay) whose covariance is ``a_cov[j]`` when ``use_anchor_cov`` (a GPS-denied
    anchor of the cooperative EKF); module docstring's equations. No update closer than
    MIN_ANCHOR_DISTANCE to the anchor (the range carries no direction)."""
    dx = mean[i, 0] - ax
    dy = mean[i, 1] - ay
    h = math.sqrt(dx * dx + dy * dy)
    if not h > MIN_ANCHOR_DISTANCE:
        return
    hx = dx / h
    hy = dy / h
    pxx, pxy, pyy = cov[i, 0], cov[i, 1], cov[i, 2]
    ph_x = pxx * hx + pxy * hy  # P Hᵀ
    ph_y = pxy * hx + pyy * hy
    anchor_var = 0.0
    if use_anchor_cov:
        anchor_var = hx * (a_cov[j, 0] * hx + a_cov[j, 1] * hy) + hy * (
            a_cov[j, 1] * hx + a_cov[j, 2] * hy
        )
    s = hx * ph_x + hy * ph_y + measurement_variance + anchor_var
    kx = ph_x / s
    ky = ph_y / s
    innovation = reading - h
    mean[i, 0] += kx * innovation
    mean[i, 1] += ky * innovation
    cov[i, 0] = pxx - kx * s * kx
    cov[i, 1] = pxy - kx * s * ky
    cov[i, 2] = pyy - ky * s * ky


# ---------------------------------------------------------------------------
# As position-level estimators of the simulator (estimator.kind = "ekf", "cooperative")
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class EKFParams:
    """``[estimator.ekf]``: the range-only EKF of each GPS-denied robot (module docstring).

    Attributes
    ----------
    initial_std : float ≥ 0, m — prior std of a robot's position when it starts without GPS
        (the prior mean is its deployment point, which is known).
    process_noise : float > 0, m²/s — q_c, random-walk variance rate added to the
        odometry-driven process noise (> 0: a zero covariance would ignore every range).
    measurement_variance : float > 0, m² — R of a range update.
    odometry_v_std, odometry_omega_std : float ≥ 0 — the odometry noise the filter assumes,
        m/s and rad/s.
    """

    initial_std: Annotated[float, Ge(0)] = 0.05
    process_noise: Annotated[float, Gt(0)] = 1e-5
    measurement_variance: Annotated[float, Gt(0)] = 0.0025
    odometry_v_std: Annotated[float, Ge(0)] = 0.0
    odometry_omega_std: Annotated[float, Ge(0)] = 0.0

    def record(self) -> EKFRecord:
        return EKFRecord(
            float(self.process_noise), float(self.measurement_variance),
            float(self.odometry_v_std), float(self.odometry_omega_std),
        )  # fmt: skip


@kernel(_nrt=False)
def ekf_update(mean, cov, i, ax, ay, a_cov, j, anchor_is_estimate, reading, p) -> None:
    """:func:`ekf_range_update` with the parameters of ``[estimator.ekf]``."""
    ekf_range_update(
        mean, cov, i, ax, ay, a_cov, j, anchor_is_estimate, reading, p.ekf.measurement_variance
    )


@kernel(_nrt=False)
def ekf_predict(cov, i, theta, dt, offset, p) -> None:
    """:func:`ekf_predict_row` with the parameters of ``[estimator.ekf]``."""
    ekf_predict_row(cov, i, theta, dt, offset, p.ekf)


EKF = Estimator(
    name="ekf",
    level="position",
    summary="range-only EKF of the robot's position with odometry prediction",
    section="ekf",
    params=EKFParams,
    record=lambda params, sensors: params.record(),
    update=ekf_update,
    predict=ekf_predict,
    initial_std=lambda params: params.initial_std,
)
COOPERATIVE = dataclasses.replace(
    EKF,
    name="cooperative",
    summary="the EKF, also ranging to GPS-denied neighbours (their estimate as anchor)",
    ranges_to_estimates=True,
)
