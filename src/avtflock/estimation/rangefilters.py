"""Per-channel range filters, the rivals of the AVT at the range level: moving mean, moving
median and a constant-velocity Kalman filter.

Each function acts on arrays of channels of any shape (``(N, C)`` in the engine: robot i's
channel to anchor j, or to its slot c). A channel's state lives in one float array ``buf`` of
shape ``(..., B)``:

- moving mean / median (``window`` = W): ``buf[..., :W]`` is a ring of the last W readings
  (NaN: empty), ``buf[..., W]`` the number of readings since the channel started;
- Kalman filter: ``buf[..., :5]`` = range r, range rate ṙ, covariance P₀₀, P₀₁, P₁₁.

Channels restart (``*_reset``) at their first reading and after a silence; otherwise each
reading updates them (``*_update``). Functions return new arrays and never modify their inputs.
No I/O, no configuration: pure kernels. :mod:`avtflock.sim._loop` has the same equations per
channel (tests keep the two equal).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Float slots per channel of the Kalman filter state.
KF_SLOTS = 5


def moving_slots(window: int) -> int:
    """Float slots per channel of a moving mean / median of ``window`` readings."""
    return window + 1


def moving_reset(buf: FloatArray, restart: BoolArray, reading: FloatArray) -> FloatArray:
    """Start the channels in ``restart`` with one reading (a ring with one entry)."""
    out = np.array(buf, dtype=float)
    window = out.shape[-1] - 1
    fresh = np.full(window + 1, np.nan)
    fresh[window] = 1.0
    out[restart] = fresh
    out[..., 0] = np.where(restart, reading, out[..., 0])
    return out


def moving_update(buf: FloatArray, active: BoolArray, reading: FloatArray) -> FloatArray:
    """Push ``reading`` into the ring of each ``active`` channel, overwriting the oldest."""
    out = np.array(buf, dtype=float)
    window = out.shape[-1] - 1
    count = out[..., window]
    slot = np.where(active, count % window, 0).astype(np.intp)
    ring = out[..., :window]
    current = np.take_along_axis(ring, slot[..., None], axis=-1)[..., 0]
    np.put_along_axis(ring, slot[..., None], np.where(active, reading, current)[..., None], -1)
    out[..., :window] = ring
    out[..., window] = np.where(active, count + 1.0, count)
    return out


def moving_mean(buf: FloatArray) -> FloatArray:
    """Mean of the readings in each ring (NaN for a channel that never started)."""
    window = buf.shape[-1] - 1
    ring = buf[..., :window]
    n = np.sum(np.isfinite(ring), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.nansum(ring, axis=-1) / np.maximum(n, 1), np.nan)


def moving_median(buf: FloatArray) -> FloatArray:
    """Median of the readings in each ring (mean of the middle two for an even count)."""
    window = buf.shape[-1] - 1
    ring = np.sort(buf[..., :window], axis=-1)  # NaN (empty) sorts last
    n = np.sum(np.isfinite(ring), axis=-1)
    lo = np.take_along_axis(ring, np.maximum((n - 1) // 2, 0)[..., None], axis=-1)[..., 0]
    hi = np.take_along_axis(ring, np.maximum(n // 2, 0)[..., None], axis=-1)[..., 0]
    return np.where(n > 0, 0.5 * (lo + hi), np.nan)


@dataclass(frozen=True)
class RangeKFParams:
    """Kalman filter per range channel, white-noise-acceleration (constant-velocity) model.

    State x = [r, ṙ]; over Δt: x ← F x, F = [[1, Δt], [0, 1]], with process noise
    Q = q [[Δt³/3, Δt²/2], [Δt²/2, Δt]] (continuous white acceleration of spectral density
    q); measurement z = r + v, v ~ N(0, R).

    Attributes
    ----------
    process_noise : float > 0, m²/s³ — q (with 0 the gain decays to 0: a channel that lives
        the whole run would stop following a changing range).
    measurement_variance : float > 0, m² — R (the range sensor's noise variance).
    initial_rate_std : float ≥ 0, m/s — std of ṙ when a channel starts (r starts at the
        reading with variance R).

    References
    ----------
    Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and Navigation*
    (2001), §6.2 (continuous white noise acceleration model).
    """

    process_noise: float = 0.01
    measurement_variance: float = 0.0025
    initial_rate_std: float = 0.3

    def __post_init__(self) -> None:
        if not (np.isfinite(self.process_noise) and self.process_noise > 0):
            raise ValueError(
                f"process_noise must be finite and > 0 (with 0 the gain decays to 0 and a "
                f"long-lived channel stops following the range), got {self.process_noise}"
            )
        if not (np.isfinite(self.measurement_variance) and self.measurement_variance > 0):
            raise ValueError(
                f"measurement_variance must be finite and > 0, got {self.measurement_variance}"
            )
        if not (np.isfinite(self.initial_rate_std) and self.initial_rate_std >= 0):
            raise ValueError(
                f"initial_rate_std must be finite and >= 0, got {self.initial_rate_std}"
            )


def kf_reset(
    params: RangeKFParams, buf: FloatArray, restart: BoolArray, reading: FloatArray
) -> FloatArray:
    """Start the channels in ``restart``: r = reading (variance R), ṙ = 0 (initial_rate_std)."""
    out = np.array(buf, dtype=float)
    start = np.stack(
        np.broadcast_arrays(
            reading,
            0.0,
            params.measurement_variance,
            0.0,
            params.initial_rate_std**2,
        ),
        axis=-1,
    )
    out[..., :KF_SLOTS] = np.where(restart[..., None], start, out[..., :KF_SLOTS])
    return out


def kf_update(
    params: RangeKFParams,
    buf: FloatArray,
    active: BoolArray,
    reading: FloatArray,
    elapsed: FloatArray,
) -> FloatArray:
    """Predict each ``active`` channel over ``elapsed`` s since its last reading, then update
    it with ``reading`` (standard Kalman predict / update in closed form for 2 × 2)."""
    out = np.array(buf, dtype=float)
    r, rd, p00, p01, p11 = (out[..., s] for s in range(KF_SLOTS))
    dt = np.where(active, elapsed, 0.0)
    q = params.process_noise
    # predict: x ← F x, P ← F P Fᵀ + Q
    r_p = r + dt * rd
    p00_p = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt**3 / 3.0
    p01_p = p01 + dt * p11 + q * dt**2 / 2.0
    p11_p = p11 + q * dt
    # update: K = P Hᵀ / S with H = [1, 0], S = P₀₀ + R
    s = p00_p + params.measurement_variance
    k0 = p00_p / s
    k1 = p01_p / s
    innovation = reading - r_p
    new = np.stack(
        [
            r_p + k0 * innovation,
            rd + k1 * innovation,
            (1.0 - k0) * p00_p,
            (1.0 - k0) * p01_p,
            p11_p - k1 * p01_p,
        ],
        axis=-1,
    )
    out[..., :KF_SLOTS] = np.where(active[..., None], new, out[..., :KF_SLOTS])
    return out


def kf_value(buf: FloatArray) -> FloatArray:
    """The filtered range of each channel."""
    return np.asarray(buf[..., 0], dtype=float)
