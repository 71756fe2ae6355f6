"""Geometry primitives of Olfati-Saber flocking: σ-norm, bump function, action functions.

Bottom layer of avtflock: pure functions over NumPy arrays, no state, no I/O.
Every function is the paper's equation named after what it is.

References
----------
Seed paper §3.2, eq. (1)-(5), (8), (10)-(11).
R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and theory",
IEEE TAC 51(3):401-420, 2006, eq. (8)-(16), (25) — the source of φ_α (NOTES.md item 1).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def sigma_norm(z: ArrayLike, epsilon: float) -> FloatArray:
    """σ-norm ‖z‖_σ = (√(1 + ε‖z‖²) − 1)/ε of vectors along the last axis (paper §3.2).

    Parameters
    ----------
    z : array (..., m)
        Vectors.
    epsilon : float
        ε > 0.

    Returns
    -------
    array (...)
        ‖z‖_σ, differentiable everywhere (unlike ‖z‖).
    """
    z = np.asarray(z, dtype=float)
    sq = np.einsum("...i,...i->...", z, z)
    return sigma_norm_of_distance_sq(sq, epsilon)


def sigma_norm_of_distance_sq(sq: ArrayLike, epsilon: float) -> FloatArray:
    """σ-norm from a squared Euclidean norm ‖z‖² (shape-agnostic; paper §3.2)."""
    sq = np.asarray(sq, dtype=float)
    # (√(1+εs) − 1)/ε rewritten as s/(√(1+εs) + 1) to avoid cancellation for small s.
    return sq / (np.sqrt(1.0 + epsilon * sq) + 1.0)


def sigma_norm_scalar(distance: ArrayLike, epsilon: float) -> FloatArray:
    """σ-norm of a length (e.g. r_α = ‖r‖_σ, d_α = ‖d‖_σ, d_β = ‖d′‖_σ; paper §3.2)."""
    d = np.asarray(distance, dtype=float)
    return sigma_norm_of_distance_sq(d * d, epsilon)


def sigma_gradient(z: ArrayLike, epsilon: float) -> FloatArray:
    """Gradient of the σ-norm, σ_ε(z) = z/√(1 + ε‖z‖²) = n_ij when z = q_j − q_i (paper §3.2).

    Parameters
    ----------
    z : array (..., m)
    epsilon : float

    Returns
    -------
    array (..., m)
    """
    z = np.asarray(z, dtype=float)
    sq = np.einsum("...i,...i->...", z, z)
    return z / np.sqrt(1.0 + epsilon * sq)[..., None]


def sigma_1(z: ArrayLike) -> FloatArray:
    """σ₁(z) = z/√(1 + z²), a smooth sign-like map onto (−1, 1) (paper eq. (10) list)."""
    z = np.asarray(z, dtype=float)
    return z / np.sqrt(1.0 + z * z)


def bump(z: ArrayLike, h: float) -> FloatArray:
    """Bump function ρ_h(z) of paper eq. (5): 1 on [0, h), cosine fall to 0 on [h, 1], 0 beyond.

    Parameters
    ----------
    z : array
        Arguments (dimensionless).
    h : float
        Plateau width, 0 < h < 1.

    Returns
    -------
    array
        Values in [0, 1]; 0 for z < 0 as in eq. (5) ("otherwise").
    """
    z = np.asarray(z, dtype=float)
    # Clipping the cosine's argument to [0, 1] gives the plateau (1) below h and 0 above 1.
    fall = 0.5 * (1.0 + np.cos(np.pi * np.clip((z - h) / (1.0 - h), 0.0, 1.0)))
    return np.where(z < 0.0, 0.0, fall)


def phi(z: ArrayLike, a: float, b: float) -> FloatArray:
    """Uneven sigmoid φ(z) = ½[(a+b)σ₁(z+c) + (a−b)], c = |a−b|/√(4ab); φ(0) = 0.

    References
    ----------
    Olfati-Saber (2006) eq. (15); NOTES.md item 1 (the seed's eq. (10) list is garbled).
    """
    c = abs(a - b) / np.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(np.asarray(z, dtype=float) + c) + (a - b))


def phi_alpha(
    z: ArrayLike, *, r_alpha: float, d_alpha: float, h: float, a: float, b: float
) -> FloatArray:
    """Pairwise action function φ_α(z) = ρ_h(z/r_α)·φ(z − d_α) (paper eq. (10), corrected).

    Parameters
    ----------
    z : array
        σ-norms ‖q_j − q_i‖_σ.
    r_alpha, d_alpha : float
        ‖r‖_σ and ‖d‖_σ.
    h, a, b : float
        Bump plateau and sigmoid parameters, 0 < a ≤ b.

    Returns
    -------
    array
        Negative (repulsive) below d_α, zero at d_α, positive (attractive) up to r_α, 0 beyond.

    References
    ----------
    Olfati-Saber (2006) eq. (16); NOTES.md item 1.
    """
    z = np.asarray(z, dtype=float)
    return bump(z / r_alpha, h) * phi(z - d_alpha, a, b)


def phi_beta(z: ArrayLike, *, d_beta: float, h: float) -> FloatArray:
    """Obstacle repulsion φ_β(z) = ρ_h(z/d_β)(σ₁(z − d_β) − 1) ≤ 0 (paper eq. (11) list).

    References
    ----------
    Seed paper eq. (11) bullet list; Olfati-Saber (2006) eq. (56); NOTES.md item 5.
    """
    z = np.asarray(z, dtype=float)
    return bump(z / d_beta, h) * (sigma_1(z - d_beta) - 1.0)


def pairwise_displacements(positions: ArrayLike) -> FloatArray:
    """Displacements z_ij = q_j − q_i for all pairs.

    Parameters
    ----------
    positions : array (N, m)

    Returns
    -------
    array (N, N, m)
        ``out[i, j] = positions[j] - positions[i]``.
    """
    q = np.asarray(positions, dtype=float)
    return q[None, :, :] - q[:, None, :]


def saturate(z: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
    """Component-wise saturation sat(z) of paper eq. (22), bounds broadcast on the last axis."""
    return np.clip(np.asarray(z, dtype=float), lower, upper)
