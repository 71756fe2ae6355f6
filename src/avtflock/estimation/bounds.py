"""Cramér–Rao lower bounds of range-only position estimation.

Snapshot bound. With M anchors at a_j, a robot at p and independent range readings
d_j = ‖p − a_j‖ + e_j, e_j ~ N(0, σ²), the Fisher information of p is

    J = (1/σ²) Σ_j u_j u_jᵀ,   u_j = (p − a_j)/‖p − a_j‖,

and any unbiased estimator from that one snapshot has E‖p̂ − p‖² ≥ trace(J⁻¹). It is per
snapshot: an estimator that also uses earlier readings (AVT, a Kalman filter) can go below
it; the raw least-squares pipeline cannot.

Posterior (Bayesian) bound. A robot that moves by its measured inputs, q_{k+1} = q_k +
Δt G(θ_k)(u_k + w_k) with odometry noise w_k ~ N(0, Σ_u) and known heading, and that gets the
snapshots J_k, has for any estimator of q_k from all its readings and odometry so far
E[(q̂ − q)(q̂ − q)ᵀ] ≥ P_k with the recursion

    P_k⁻ = P_{k−1} + Q_k,   P_k = (I + P_k⁻ J_k)⁻¹ P_k⁻,   Q_k = Δt² G Σ_u Gᵀ,

(the information form J_k = (P_k⁻)⁻¹ + J_snapshot, written so that P = 0 — a known start —
and a singular J are allowed). It bounds every estimator that uses those ranges and that
odometry, filters included (not the cooperative one, which also ranges to robots whose
position is unknown); the EKF attains it when its linearisation is good.

References
----------
N. Patwari et al., "Locating the nodes", IEEE Signal Processing Magazine 22(4), 2005, §
"Cramér–Rao bound"; P. Tichavský, C. Muravchik, A. Nehorai, "Posterior Cramér–Rao bounds
for discrete-time nonlinear filtering", IEEE Trans. Signal Processing 46(5), 1998 (the
recursion, here with a linear motion model); seed paper §4.3.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from avtflock._jit import kernel


def range_crlb_rmse(
    anchors: ArrayLike, position: ArrayLike, valid: ArrayLike, sigma: float
) -> NDArray[np.float64]:
    """√trace(J⁻¹): the CRLB on position RMSE, for any stack of problems.

    Parameters
    ----------
    anchors : array (..., M, 2), m
    position : array (..., 2), m — the true position of the robot
    valid : array (..., M) bool — which anchors the robot ranges
    sigma : float — range noise standard deviation, m, > 0

    Returns
    -------
    array (...), m. ``inf`` where the anchors used do not determine the position (fewer than
    two, or all on one line through the robot), NaN never.
    """
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0 (m), got {sigma!r}")
    jxx, jxy, jyy = _fisher(anchors, position, valid)
    det = jxx * jyy - jxy**2
    trace = jxx + jyy
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = sigma * np.sqrt(trace / det)
    return np.where(det > 1e-12 * np.maximum(trace, 1e-300) ** 2, bound, np.inf)


def _fisher(anchors: ArrayLike, position: ArrayLike, valid: ArrayLike):
    """Σ_j u_j u_jᵀ over the valid anchors, as its entries (xx, xy, yy); σ = 1."""
    a = np.asarray(anchors, dtype=float)
    p = np.asarray(position, dtype=float)
    w = np.asarray(valid, dtype=bool)
    diff = p[..., None, :] - a
    dist = np.linalg.norm(diff, axis=-1)
    ok = w & (dist > 0)
    u = np.where(ok[..., None], diff / np.where(ok, dist, 1.0)[..., None], 0.0)
    return (
        np.sum(u[..., 0] ** 2, axis=-1),
        np.sum(u[..., 0] * u[..., 1], axis=-1),
        np.sum(u[..., 1] ** 2, axis=-1),
    )


def range_fisher_information(
    anchors: ArrayLike, position: ArrayLike, valid: ArrayLike, sigma: float
) -> NDArray[np.float64]:
    """The snapshot Fisher information J = Σ u uᵀ / σ² as ``[J_xx, J_xy, J_yy]`` (..., 3)."""
    if not sigma > 0:
        raise ValueError(f"sigma must be > 0 (m), got {sigma!r}")
    return np.stack(_fisher(anchors, position, valid), axis=-1) / sigma**2


def posterior_crlb_rmse(
    information: ArrayLike,
    process_cov: ArrayLike,
    reset: ArrayLike,
    reset_cov: ArrayLike,
) -> NDArray[np.float64]:
    """√trace(P_k) of the posterior CRLB recursion (module docstring), over T samples.

    Parameters
    ----------
    information : array (T, N, 3) — Fisher information received at sample k (the sum of the
        snapshots since sample k − 1), ``[J_xx, J_xy, J_yy]``.
    process_cov : array (T, N, 3) — Q_k, the motion noise accumulated since sample k − 1.
    reset : array (T, N) bool — samples at which the position is known up to ``reset_cov``
        (a GPS fix): P_k = reset_cov, no recursion.
    reset_cov : array (N, 3) — covariance after a reset (and before the first sample).

    Returns
    -------
    array (T, N), m.
    """
    info = np.asarray(information, dtype=float)
    q = np.asarray(process_cov, dtype=float)
    known = np.asarray(reset, dtype=bool)
    p0 = np.broadcast_to(np.asarray(reset_cov, dtype=float), info.shape[1:])
    t_n, n, _ = info.shape
    out = np.empty((t_n, n))
    for i in range(n):  # a scalar recursion per robot: T steps of 2 × 2 algebra, in floats
        jxx_, jxy_, jyy_ = (info[:, i, c].tolist() for c in range(3))
        qxx_, qxy_, qyy_ = (q[:, i, c].tolist() for c in range(3))
        reset_i = known[:, i].tolist()
        rxx, rxy, ryy = (float(v) for v in p0[i])
        pxx, pxy, pyy = rxx, rxy, ryy
        col = [0.0] * t_n
        for k in range(t_n):
            if reset_i[k]:
                pxx, pxy, pyy = rxx, rxy, ryy
            else:
                pxx += qxx_[k]
                pxy += qxy_[k]
                pyy += qyy_[k]
                jxx, jxy, jyy = jxx_[k], jxy_[k], jyy_[k]
                # (I + P J)⁻¹ P for symmetric 2 × 2 P and J, in closed form
                m11 = 1.0 + pxx * jxx + pxy * jxy
                m12 = pxx * jxy + pxy * jyy
                m21 = pxy * jxx + pyy * jxy
                m22 = 1.0 + pxy * jxy + pyy * jyy
                det = m11 * m22 - m12 * m21
                pxx, pxy, pyy = (
                    (m22 * pxx - m12 * pxy) / det,
                    (m22 * pxy - m12 * pyy) / det,
                    (m11 * pyy - m21 * pxy) / det,
                )
            col[k] = max(pxx + pyy, 0.0) ** 0.5
        out[:, i] = col
    return out


@kernel(_nrt=False)
def range_crlb_row(
    points: np.ndarray, idx: np.ndarray, count: int, x: float, y: float, sigma: float
) -> float:
    """√trace(J⁻¹) (the snapshot bound of the module docstring) for one robot at (x, y)
    ranging the anchors ``points[idx[:count]]`` with noise σ: the compiled row form of
    :func:`range_crlb_rmse` (same J, same degeneracy rule); ``inf`` when they do not determine
    the position."""
    jxx = 0.0
    jxy = 0.0
    jyy = 0.0
    for a in range(count):
        dx = x - points[idx[a], 0]
        dy = y - points[idx[a], 1]
        d = math.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            jxx += (dx / d) ** 2
            jxy += (dx / d) * (dy / d)
            jyy += (dy / d) ** 2
    det = jxx * jyy - jxy * jxy
    trace = jxx + jyy
    if not det > 1e-12 * max(trace, 1e-300) ** 2:
        return np.inf
    return sigma * math.sqrt(trace / det)
