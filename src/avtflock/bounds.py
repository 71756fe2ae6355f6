"""Cramér–Rao lower bound of range-only position estimation for one snapshot of ranges.

With M anchors at a_j, a robot at p and independent range readings d_j = ‖p − a_j‖ + e_j,
e_j ~ N(0, σ²), the Fisher information of p is

    J = (1/σ²) Σ_j u_j u_jᵀ,   u_j = (p − a_j)/‖p − a_j‖,

and any unbiased estimator from that one snapshot has E‖p̂ − p‖² ≥ trace(J⁻¹). The bound is
per snapshot: an estimator that also uses earlier readings (AVT, a Kalman filter) can go below
it; the raw least-squares pipeline cannot (it is close to efficient with good geometry).

References
----------
N. Patwari et al., "Locating the nodes", IEEE Signal Processing Magazine 22(4), 2005, §
"Cramér–Rao bound"; seed paper §4.3 (the estimator whose limit this is).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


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
    a = np.asarray(anchors, dtype=float)
    p = np.asarray(position, dtype=float)
    w = np.asarray(valid, dtype=bool)
    diff = p[..., None, :] - a
    dist = np.linalg.norm(diff, axis=-1)
    ok = w & (dist > 0)
    u = np.where(ok[..., None], diff / np.where(ok, dist, 1.0)[..., None], 0.0)
    # J = Σ u uᵀ / σ²; for a 2×2 symmetric matrix trace(J⁻¹) = trace(J) / det(J).
    jxx = np.sum(u[..., 0] ** 2, axis=-1)
    jyy = np.sum(u[..., 1] ** 2, axis=-1)
    jxy = np.sum(u[..., 0] * u[..., 1], axis=-1)
    det = jxx * jyy - jxy**2
    trace = jxx + jyy
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = sigma * np.sqrt(trace / det)
    return np.where(det > 1e-12 * np.maximum(trace, 1e-300) ** 2, bound, np.inf)
