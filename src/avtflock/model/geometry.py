"""Geometry primitives of Olfati-Saber flocking: σ-norm, bump function, action functions.

Bottom layer of avtflock: scalar kernels compiled with numba (:func:`avtflock._jit.kernel`),
no state, no I/O. The step loop (:mod:`avtflock.sim._loop`) inlines them; from Python they are
called with floats (``numpy.vectorize`` them for arrays, as the figures do). Each function is
the paper's equation named after what it is.

References
----------
Seed paper §3.2, eq. (1)-(5), (8), (10)-(11).
R. Olfati-Saber, "Flocking for multi-agent dynamic systems: algorithms and theory",
IEEE TAC 51(3):401-420, 2006, eq. (8)-(16), (25) — the source of φ_α (NOTES.md item 1).
"""

from __future__ import annotations

import math

from avtflock._jit import kernel


@kernel(inline="always")
def sigma_norm_sq(sq: float, epsilon: float) -> float:
    """σ-norm ‖z‖_σ = (√(1 + ε‖z‖²) − 1)/ε from ‖z‖² (paper §3.2), in the cancellation-free
    form ‖z‖²/(√(1 + ε‖z‖²) + 1)."""
    return sq / (math.sqrt(1.0 + epsilon * sq) + 1.0)


@kernel
def sigma_norm_of_length(distance: float, epsilon: float) -> float:
    """σ-norm of a length (r_α = ‖r‖_σ, d_α = ‖d‖_σ, d_β = ‖d′‖_σ; paper §3.2)."""
    return sigma_norm_sq(distance * distance, epsilon)


@kernel(inline="always")
def sigma_gradient_scale(sq: float, epsilon: float) -> float:
    """√(1 + ε‖z‖²): the σ-norm's gradient is σ_ε(z) = z/√(1 + ε‖z‖²) = n_ij (paper §3.2)."""
    return math.sqrt(1.0 + epsilon * sq)


@kernel(inline="always")
def sigma_1(z: float) -> float:
    """σ₁(z) = z/√(1 + z²), a smooth sign-like map onto (−1, 1) (paper eq. (10) list)."""
    return z / math.sqrt(1.0 + z * z)


@kernel(inline="always")
def bump(z: float, h: float) -> float:
    """Bump function ρ_h(z), paper eq. (5): 1 on [0, h), cosine fall to 0 on [h, 1], 0 beyond
    and 0 for z < 0 ("otherwise"); 0 < h < 1."""
    if z < 0.0:
        return 0.0
    x = (z - h) / (1.0 - h)
    x = min(max(x, 0.0), 1.0)
    return 0.5 * (1.0 + math.cos(math.pi * x))


@kernel(inline="always")
def phi(z: float, a: float, b: float) -> float:
    """Uneven sigmoid φ(z) = ½[(a+b)σ₁(z+c) + (a−b)], c = |a−b|/√(4ab); φ(0) = 0
    (Olfati-Saber (2006) eq. (15); NOTES.md item 1: the seed's eq. (10) list is garbled)."""
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * sigma_1(z + c) + (a - b))


@kernel(inline="always")
def phi_alpha(z: float, r_alpha: float, d_alpha: float, h: float, a: float, b: float) -> float:
    """Pairwise action function φ_α(z) = ρ_h(z/r_α)·φ(z − d_α) of a σ-norm z (paper eq. (10),
    corrected; Olfati-Saber (2006) eq. (16)): negative (repulsive) below d_α, zero at d_α,
    positive (attractive) up to r_α, 0 beyond. r_α = ‖r‖_σ, d_α = ‖d‖_σ, 0 < a ≤ b."""
    return bump(z / r_alpha, h) * phi(z - d_alpha, a, b)


@kernel(inline="always")
def phi_beta(z: float, d_beta: float, h: float) -> float:
    """Obstacle repulsion φ_β(z) = ρ_h(z/d_β)(σ₁(z − d_β) − 1) ≤ 0 (paper eq. (11) list;
    Olfati-Saber (2006) eq. (56); NOTES.md item 5)."""
    return bump(z / d_beta, h) * (sigma_1(z - d_beta) - 1.0)


@kernel(inline="always")
def clip(z: float, lower: float, upper: float) -> float:
    """Saturation sat(z) = min(max(z, lower), upper) of paper eq. (22)."""
    return min(max(z, lower), upper)
