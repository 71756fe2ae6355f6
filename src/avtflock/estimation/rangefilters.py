"""Per-channel range filters, the rivals of the AVT at the range level: moving mean, moving
median and a constant-velocity Kalman filter.

The kernels (compiled with numba) act on one channel's state ``s``, a float vector (in the
engine a row ``buf[i, c]`` of the (N, C, B) channel array: robot i's channel to anchor j, or to
its slot c), in place:

- moving mean / median (``window`` = W): ``s[:W]`` is a ring of the last W readings
  (NaN: empty), ``s[W]`` the number of readings since the channel started;
- Kalman filter: ``s[:5]`` = range r, range rate ṙ, covariance P₀₀, P₀₁, P₁₁.

Channels start (``*_start``) at their first reading and after a silence; otherwise each
reading updates them (``*_update``). No I/O, no configuration: pure kernels. The independent
checks (FilterPy's Kalman filter, NumPy's mean and median) are in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, NamedTuple

import numpy as np
from annotated_types import Ge, Gt, Le
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.estimation._plugin import Estimator
from avtflock.model.limits import STRICT

FloatArray = NDArray[np.float64]

#: Float slots per channel of the Kalman filter state.
KF_SLOTS = 5


def moving_slots(window: int) -> int:
    """Float slots per channel of a moving mean / median of ``window`` readings."""
    return window + 1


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

    process_noise: Annotated[float, Gt(0)] = 0.01
    measurement_variance: Annotated[float, Gt(0)] = 0.0025
    initial_rate_std: Annotated[float, Ge(0)] = 0.3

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

    def record(self) -> RangeKFRecord:
        """These parameters as the :class:`RangeKFRecord` the compiled kernels take."""
        return RangeKFRecord(
            float(self.process_noise), float(self.measurement_variance),
            float(self.initial_rate_std),
        )  # fmt: skip


class RangeKFRecord(NamedTuple):
    """:class:`RangeKFParams` for the compiled kernels (same names)."""

    process_noise: float
    measurement_variance: float
    initial_rate_std: float


@kernel(inline="always")
def kf_start(s: FloatArray, reading: float, kr: RangeKFRecord) -> float:
    """Start a channel at its first reading: r = reading (variance R), ṙ = 0 (variance
    initial_rate_std²); returns r."""
    s[0] = reading
    s[1] = 0.0
    s[2] = kr.measurement_variance
    s[3] = 0.0
    s[4] = kr.initial_rate_std * kr.initial_rate_std
    return reading


@kernel(inline="always")
def kf_update(s: FloatArray, reading: float, dt: float, kr: RangeKFRecord) -> float:
    """Predict over dt (F, Q of :class:`RangeKFParams`) and update with one reading
    (Bar-Shalom et al. 2001, §5.2 and §6.2); returns the filtered range."""
    q = kr.process_noise
    r, rd, p00, p01, p11 = s[0], s[1], s[2], s[3], s[4]
    r_p = r + dt * rd
    p00_p = p00 + 2.0 * dt * p01 + dt * dt * p11 + q * dt**3 / 3.0
    p01_p = p01 + dt * p11 + q * dt**2 / 2.0
    p11_p = p11 + q * dt
    sv = p00_p + kr.measurement_variance
    k0 = p00_p / sv
    k1 = p01_p / sv
    innovation = reading - r_p
    s[0] = r_p + k0 * innovation
    s[1] = rd + k1 * innovation
    s[2] = (1.0 - k0) * p00_p
    s[3] = (1.0 - k0) * p01_p
    s[4] = p11_p - k1 * p01_p
    return s[0]


@kernel(inline="always")
def moving_start(s: FloatArray, reading: float) -> None:
    """Start a moving-window channel (ring of W = len(s) − 1 slots) at its first reading."""
    w = s.shape[0] - 1
    for a in range(w):
        s[a] = np.nan
    s[0] = reading
    s[w] = 1.0


@kernel(inline="always")
def moving_update(s: FloatArray, reading: float) -> None:
    """Put one reading into the ring, over the oldest one once the window is full."""
    w = s.shape[0] - 1
    count = s[w]
    s[int(count % w)] = reading
    s[w] = count + 1.0


@kernel(inline="always")
def moving_mean(s: FloatArray) -> float:
    """Mean of the filled slots of the ring."""
    m = 0
    total = 0.0
    for a in range(s.shape[0] - 1):
        x = s[a]
        if x == x:
            total += x
            m += 1
    return total / m


@kernel(_nrt=False)
def moving_median(s: FloatArray) -> float:
    """Median of the m filled slots of the ring: the mean of the (m−1)//2-th and m//2-th
    smallest, found by ranking each slot (O(W²): small windows) with ties broken by slot, as
    a stable sort would."""
    w = s.shape[0] - 1
    m = 0
    for a in range(w):
        if s[a] == s[a]:
            m += 1
    lo_rank = (m - 1) // 2
    hi_rank = m // 2
    lo = np.nan
    hi = np.nan
    for a in range(w):
        x = s[a]
        if x != x:
            continue
        below = 0
        equal_before = 0
        for b in range(w):
            y = s[b]
            if y != y:
                continue
            if y < x:
                below += 1
            elif y == x and b < a:
                equal_before += 1
        rank = below + equal_before
        if rank == lo_rank:
            lo = x
        if rank == hi_rank:
            hi = x
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------
# As range filters of the simulator (estimator.kind = "mean", "median", "kf")
# ---------------------------------------------------------------------------

#: Largest moving window (the compiled median ranks its window: O(W²) per reading).
MAX_WINDOW = 200


@dataclass(frozen=True)
class MovingWindowParams:
    """``[estimator.moving]``: the moving mean / median of each range channel.

    Attributes
    ----------
    window : int, 1 … MAX_WINDOW — readings averaged (the channel's last ``window``).
    """

    window: Annotated[int, STRICT, Ge(1), Le(MAX_WINDOW)] = 10


class MovingWindowRecord(NamedTuple):
    """:class:`MovingWindowParams` for the kernels."""

    window: int


@kernel(_nrt=False)
def moving_channel_start(s: FloatArray, reading: float, p) -> float:
    """A moving window's first reading: its mean and its median are the reading."""
    moving_start(s, reading)
    return reading


@kernel(_nrt=False)
def mean_channel_update(s: FloatArray, reading: float, dt: float, p) -> float:
    moving_update(s, reading)
    return moving_mean(s)


@kernel(_nrt=False)
def median_channel_update(s: FloatArray, reading: float, dt: float, p) -> float:
    moving_update(s, reading)
    return moving_median(s)


@kernel(_nrt=False)
def kf_channel_start(s: FloatArray, reading: float, p) -> float:
    return kf_start(s, reading, p.kf)


@kernel(_nrt=False)
def kf_channel_update(s: FloatArray, reading: float, dt: float, p) -> float:
    return kf_update(s, reading, dt, p.kf)


def _moving_record(params: MovingWindowParams, sensors) -> MovingWindowRecord:
    return MovingWindowRecord(int(params.window))


def _moving_state(params: MovingWindowParams) -> int:
    return moving_slots(params.window)


def _moving(name: str, statistic: str, update) -> Estimator:
    return Estimator(
        name=name,
        level="range",
        summary=f"moving {statistic} of each range channel's last `window` readings",
        section="moving",
        params=MovingWindowParams,
        record=_moving_record,
        state_size=_moving_state,
        start=moving_channel_start,
        update=update,
    )


MOVING_MEAN = _moving("mean", "mean", mean_channel_update)
MOVING_MEDIAN = _moving("median", "median", median_channel_update)
RANGE_KF = Estimator(
    name="kf",
    level="range",
    summary="constant-velocity Kalman filter per range channel",
    section="kf",
    params=RangeKFParams,
    record=lambda params, sensors: params.record(),
    state_size=lambda params: KF_SLOTS,
    start=kf_channel_start,
    update=kf_channel_update,
)
