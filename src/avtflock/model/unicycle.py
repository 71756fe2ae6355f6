"""Unicycle robots driven at an offset point (paper eq. (13)-(17)).

Poses are ``(N, 3)`` arrays ``[x, y, θ]`` (m, m, rad); inputs ``(N, 2)`` arrays ``[v, ω]``
(m/s, rad/s); offset-point commands ``[u_x, u_y]`` (m/s). The kinematics are scalar and row
kernels compiled with numba (robot ``i`` of an array), as the step loop calls them.

References
----------
Seed paper §4.1, eq. (13)-(17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal, NamedTuple

import numpy as np
from annotated_types import Gt
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.model.limits import INF_ALLOWED

FloatArray = NDArray[np.float64]
Integrator = Literal["euler", "rk4"]


@dataclass(frozen=True)
class UnicycleParams:
    """Unicycle and its offset-point output (the ``[robots]`` keys of a scenario file).

    Attributes
    ----------
    offset : float > 0
        l, m, distance of the controlled point ahead of the wheel axle (Table 1: 0.01).
    omega_max : float > 0
        Angular-rate saturation, rad/s: ω ∈ [−omega_max, omega_max] (Table 1: π).
    speed_max : float > 0 or inf
        Linear-speed saturation, m/s: |v| ≤ speed_max (inf: none; Table 1 gives none).
    integrator : {"euler", "rk4"}
        Fixed-step scheme for eq. (13) with inputs held over the step.
    """

    offset: Annotated[float, Gt(0)] = 0.01
    omega_max: Annotated[float, Gt(0)] = np.pi
    speed_max: Annotated[float, INF_ALLOWED, Gt(0)] = np.inf
    integrator: Integrator = "euler"

    def record(self) -> UnicycleRecord:
        """These parameters as the :class:`UnicycleRecord` the compiled kernels take."""
        return UnicycleRecord(
            float(self.offset), float(self.omega_max), float(self.speed_max),
            self.integrator == "rk4",
        )  # fmt: skip


class UnicycleRecord(NamedTuple):
    """:class:`UnicycleParams` for the compiled kernels (the integrator as a flag)."""

    offset: float
    omega_max: float
    speed_max: float
    rk4: bool


@kernel(inline="always")
def unicycle_rhs(th: float, v: float, w: float) -> tuple[float, float, float]:
    """Kinematics [ẋ, ẏ, θ̇] = [v cos θ, v sin θ, ω] (paper eq. (13))."""
    return unicycle_rhs_cs(math.cos(th), math.sin(th), v, w)


@kernel(inline="always")
def unicycle_rhs_cs(co: float, si: float, v: float, w: float) -> tuple[float, float, float]:
    """:func:`unicycle_rhs` from cos θ and sin θ."""
    return v * co, v * si, w


@kernel(inline="always")
def offset_point(x: float, y: float, th: float, offset: float) -> tuple[float, float]:
    """Offset-point output q_l = [x + l cos θ, y + l sin θ] (paper eq. (14))."""
    return offset_point_cs(x, y, math.cos(th), math.sin(th), offset)


@kernel(inline="always")
def offset_point_cs(x: float, y: float, co: float, si: float, offset: float):
    """:func:`offset_point` from cos θ and sin θ."""
    return x + offset * co, y + offset * si


@kernel(inline="always")
def offset_velocity(th: float, v: float, w: float, offset: float) -> tuple[float, float]:
    """Offset-point velocity q̇_l = Λ(θ)[v, ω] (paper eq. (15))."""
    c = math.cos(th)
    s = math.sin(th)
    return c * v - offset * s * w, s * v + offset * c * w


@kernel(inline="always")
def offset_inputs(th: float, ux: float, uy: float, ur: UnicycleRecord) -> tuple[float, float]:
    """Inputs [v, ω] = Λ⁻¹(θ) u that move the offset point at u (paper eq. (16); Λ⁻¹(θ) =
    [[cos θ, sin θ], [−sin θ/l, cos θ/l]], det Λ = l ≠ 0), then saturated: |v| ≤ speed_max,
    |ω| ≤ omega_max (Table 1)."""
    return offset_inputs_cs(math.cos(th), math.sin(th), ux, uy, ur)


@kernel(inline="always")
def offset_inputs_cs(co: float, si: float, ux: float, uy: float, ur: UnicycleRecord):
    """:func:`offset_inputs` from cos θ and sin θ (computed once per robot and step)."""
    v = co * ux + si * uy
    w = (co * uy - si * ux) / ur.offset
    return min(max(v, -ur.speed_max), ur.speed_max), min(max(w, -ur.omega_max), ur.omega_max)


@kernel(_nrt=False)
def integrate_row(pose: FloatArray, inputs: FloatArray, i: int, dt: float, rk4: bool) -> None:
    """Advance robot i's pose by one step dt of eq. (13) with its inputs held (zero-order
    hold), in place: Euler (first order) or classical RK4."""
    th = pose[i, 2]
    integrate_row_cs(pose, inputs, i, dt, rk4, math.cos(th), math.sin(th))


@kernel(_nrt=False)
def integrate_row_cs(
    pose: FloatArray, inputs: FloatArray, i: int, dt: float, rk4: bool, co: float, si: float
) -> None:
    """:func:`integrate_row` given cos θ and sin θ of the pose's heading (the first stage's;
    computed once per robot and step)."""
    x, y, th = pose[i, 0], pose[i, 1], pose[i, 2]
    v, w = inputs[i, 0], inputs[i, 1]
    k1x, k1y, k1t = unicycle_rhs_cs(co, si, v, w)
    if not rk4:
        pose[i, 0] = x + dt * k1x
        pose[i, 1] = y + dt * k1y
        pose[i, 2] = th + dt * k1t
        return
    k2x, k2y, k2t = unicycle_rhs(th + 0.5 * dt * k1t, v, w)
    k3x, k3y, k3t = unicycle_rhs(th + 0.5 * dt * k2t, v, w)
    k4x, k4y, k4t = unicycle_rhs(th + dt * k3t, v, w)
    pose[i, 0] = x + (dt / 6.0) * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    pose[i, 1] = y + (dt / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y)
    pose[i, 2] = th + (dt / 6.0) * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
