"""Unicycle robots driven at an offset point (paper eq. (13)-(17)).

Poses are ``(N, 3)`` arrays ``[x, y, θ]`` (m, m, rad); inputs ``(N, 2)`` arrays ``[v, ω]``
(m/s, rad/s); offset-point commands ``(N, 2)`` arrays ``[u_x, u_y]`` (m/s).

References
----------
Seed paper §4.1, eq. (13)-(17).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
Integrator = Literal["euler", "rk4"]


@dataclass(frozen=True)
class UnicycleParams:
    """Unicycle and its offset-point output.

    Attributes
    ----------
    offset : float
        l, m, distance of the controlled point ahead of the wheel axle (Table 1: 0.01), ≠ 0.
    omega_max : float
        Angular-rate saturation, rad/s: ω ∈ [−omega_max, omega_max] (Table 1: π).
    speed_max : float
        Linear-speed saturation, m/s: |v| ≤ speed_max (inf: none; Table 1 gives none).
    integrator : {"euler", "rk4"}
        Fixed-step scheme for eq. (13) with inputs held over the step.
    """

    offset: float = 0.01
    omega_max: float = np.pi
    speed_max: float = np.inf
    integrator: Integrator = "euler"

    def __post_init__(self) -> None:
        if self.offset == 0 or not np.isfinite(self.offset):
            raise ValueError(f"offset must be finite and != 0 (got {self.offset})")
        if not self.omega_max > 0:
            raise ValueError(f"omega_max must be > 0 (got {self.omega_max})")
        if not self.speed_max > 0:
            raise ValueError(f"speed_max must be > 0 (got {self.speed_max})")
        if self.integrator not in ("euler", "rk4"):
            raise ValueError(f"integrator must be 'euler' or 'rk4' (got {self.integrator!r})")


def unicycle_rhs(pose: FloatArray, inputs: FloatArray) -> FloatArray:
    """Kinematics q̇ = [v cos θ, v sin θ, ω] (paper eq. (13)).

    Parameters
    ----------
    pose : array (N, 3)
    inputs : array (N, 2) ``[v, ω]``

    Returns
    -------
    array (N, 3)
    """
    theta = pose[:, 2]
    v = inputs[:, 0]
    out = np.empty_like(pose)
    out[:, 0] = v * np.cos(theta)
    out[:, 1] = v * np.sin(theta)
    out[:, 2] = inputs[:, 1]
    return out


def offset_point(pose: FloatArray, offset: float) -> FloatArray:
    """Offset-point output q_l = [x + l cos θ, y + l sin θ] (paper eq. (14)); (N, 3) → (N, 2)."""
    theta = pose[:, 2]
    out = pose[:, :2].copy()
    out[:, 0] += offset * np.cos(theta)
    out[:, 1] += offset * np.sin(theta)
    return out


def offset_velocity(theta: FloatArray, inputs: FloatArray, offset: float) -> FloatArray:
    """Offset-point velocity q̇_l = Λ(θ)[v, ω] (paper eq. (15)); returns (N, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    v, w = inputs[:, 0], inputs[:, 1]
    out = np.empty((theta.shape[0], 2))
    out[:, 0] = c * v - offset * s * w
    out[:, 1] = s * v + offset * c * w
    return out


def inverse_offset_map(theta: FloatArray, command: FloatArray, offset: float) -> FloatArray:
    """Inputs [v, ω] = Λ⁻¹(θ) u that make the offset point move at u (paper eq. (16)).

    Λ⁻¹(θ) = [[cos θ, sin θ], [−sin θ / l, cos θ / l]] (closed form; det Λ = l ≠ 0).

    Parameters
    ----------
    theta : array (N,)
    command : array (N, 2) offset-point velocity u, m/s
    offset : float, l

    Returns
    -------
    array (N, 2) ``[v, ω]`` before saturation.
    """
    c, s = np.cos(theta), np.sin(theta)
    ux, uy = command[:, 0], command[:, 1]
    out = np.empty((theta.shape[0], 2))
    out[:, 0] = c * ux + s * uy
    out[:, 1] = (c * uy - s * ux) / offset
    return out


def saturate_inputs(inputs: FloatArray, params: UnicycleParams) -> FloatArray:
    """Clip v to ±speed_max and ω to ±omega_max (Table 1 angular-rate bounds)."""
    lim = np.array([params.speed_max, params.omega_max])
    return np.clip(inputs, -lim, lim)


def integrate_pose(
    pose: FloatArray, inputs: FloatArray, dt: float, integrator: Integrator
) -> FloatArray:
    """Advance eq. (13) by one step dt with inputs held constant (zero-order hold).

    Parameters
    ----------
    pose : array (N, 3)
    inputs : array (N, 2)
    dt : float, s
    integrator : "euler" (first order) or "rk4" (classical fourth order)

    Returns
    -------
    array (N, 3)
    """
    if integrator == "euler":
        return pose + dt * unicycle_rhs(pose, inputs)
    if integrator != "rk4":
        raise ValueError(f"integrator must be 'euler' or 'rk4' (got {integrator!r})")
    k1 = unicycle_rhs(pose, inputs)
    k2 = unicycle_rhs(pose + 0.5 * dt * k1, inputs)
    k3 = unicycle_rhs(pose + 0.5 * dt * k2, inputs)
    k4 = unicycle_rhs(pose + dt * k3, inputs)
    return pose + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
