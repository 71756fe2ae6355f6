"""Range-only extended Kalman filter of a robot's position (the ``ekf`` and ``cooperative``
estimators): odometry prediction and sequential range updates, vectorised over robots.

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

Pure kernels: no I/O, no configuration. :mod:`avtflock.sim._loop` has the same equations per
robot (tests keep the two equal).

References
----------
Thrun, Burgard & Fox, *Probabilistic Robotics* (2005), §3.3 (EKF) and §7.4 (EKF
localisation with range measurements).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Below this distance (m) from an anchor a range carries no direction: no update.
MIN_ANCHOR_DISTANCE = 1e-9


def isotropic_covariance(std: float | FloatArray, n: int) -> FloatArray:
    """Covariances ``[P_xx, P_xy, P_yy]`` (n, 3) of std² · I."""
    var = np.broadcast_to(np.asarray(std, dtype=float) ** 2, (n,))
    return np.column_stack([var, np.zeros(n), var])


def ekf_predict_covariance(
    cov: FloatArray,
    theta: FloatArray,
    dt: float,
    offset: float,
    v_std: float,
    omega_std: float,
    process_noise: float,
) -> FloatArray:
    """P ← P + Δt² G(θ) Σ_u G(θ)ᵀ + q_c Δt I for every robot (module docstring)."""
    c, s = np.cos(theta), np.sin(theta)
    sv, sw = v_std**2, (offset * omega_std) ** 2
    dt2 = dt * dt
    add = np.column_stack(
        [
            dt2 * (c * c * sv + s * s * sw) + process_noise * dt,
            dt2 * c * s * (sv - sw),
            dt2 * (s * s * sv + c * c * sw) + process_noise * dt,
        ]
    )
    return np.asarray(cov, dtype=float) + add


def ekf_range_update(
    mean: FloatArray,
    cov: FloatArray,
    anchor: FloatArray,
    anchor_cov: FloatArray,
    reading: FloatArray,
    measurement_variance: float,
    active: BoolArray,
) -> tuple[FloatArray, FloatArray]:
    """One range update per robot (rows where ``active``), module docstring's equations.

    Parameters
    ----------
    mean, cov : (M, 2), (M, 3) — prior mean and covariance.
    anchor, anchor_cov : (M, 2), (M, 3) — the anchor's position and covariance.
    reading : (M,) — measured range, m.
    measurement_variance : R, m².
    active : (M,) bool — rows with a reading; other rows are returned unchanged.
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    d = mean - anchor
    h = np.hypot(d[:, 0], d[:, 1])
    go = active & (h > MIN_ANCHOR_DISTANCE)
    safe = np.where(go, h, 1.0)
    hx, hy = d[:, 0] / safe, d[:, 1] / safe
    pxx, pxy, pyy = cov[:, 0], cov[:, 1], cov[:, 2]
    ph_x = pxx * hx + pxy * hy  # P Hᵀ
    ph_y = pxy * hx + pyy * hy
    anchor_var = hx * (anchor_cov[:, 0] * hx + anchor_cov[:, 1] * hy) + hy * (
        anchor_cov[:, 1] * hx + anchor_cov[:, 2] * hy
    )
    s = hx * ph_x + hy * ph_y + measurement_variance + anchor_var
    kx, ky = ph_x / s, ph_y / s
    innovation = reading - h
    new_mean = np.column_stack([mean[:, 0] + kx * innovation, mean[:, 1] + ky * innovation])
    new_cov = np.column_stack([pxx - kx * s * kx, pxy - kx * s * ky, pyy - ky * s * ky])
    return (
        np.where(go[:, None], new_mean, mean),
        np.where(go[:, None], new_cov, cov),
    )
