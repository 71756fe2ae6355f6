"""Sensor models: inter-robot range sensor and GPS with per-robot availability schedules.

Every robot may carry a range sensor (e.g. ultrasonic) that measures its distance to the other
robots, and a GPS receiver that may be absent or lose its signal at some time. These are pure
functions of the true positions and an explicit :class:`numpy.random.Generator`.

Reproducibility contract: each call draws a fixed-size block of random numbers in a fixed order
(:func:`measure_ranges`: an ``(N, N)`` standard normal block, then an ``(N, N)`` uniform block;
:func:`read_gps`: an ``(N, 2)`` standard normal block), whatever the masks, dropout or noise
level. The same generator state therefore yields the same noise for the same robot pair under
every estimator or request pattern, and the stream stays aligned across calls.

References
----------
Paper §4 (robots with GPS share their positions; GPS-denied robots use range sensing) and §5
(robot 6 never has GPS; robot 3 loses it at t = 600 s). The range-noise level is not given in
the paper (NOTES.md, "Not given"); the 0.05 m default follows NOTES.md's plain implementation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from types import MappingProxyType

import numpy as np

__all__ = [
    "GPSParams",
    "GPSSchedule",
    "RangeSensorParams",
    "measure_ranges",
    "pairwise_ranges",
    "read_gps",
]


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _check_positions(positions: np.ndarray) -> np.ndarray:
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 2:
        raise ValueError(f"positions must have shape (N, 2), got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions must be finite (no NaN or inf)")
    return positions


def _check_mask(name: str, mask: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {mask.shape}")
    if mask.dtype != np.bool_:
        raise ValueError(f"{name} must be a boolean array, got dtype {mask.dtype}")
    return mask


@dataclass(frozen=True)
class RangeSensorParams:
    """Parameters of the inter-robot range sensor.

    Parameters
    ----------
    noise_std : float, default 0.05
        Standard deviation in m of the additive Gaussian noise on each reading, ``>= 0``.
    max_range : float, default 5.0
        Sensing range in m, ``> 0`` (``inf`` allowed); pairs whose true distance exceeds it
        give no reading.
    dropout : float, default 0.0
        Probability in ``[0, 1)`` that an otherwise valid reading is lost, independently per
        ordered pair and per call.
    max_anchors : int, default 8
        A robot ranges to at most this many of its requested partners, the nearest ones (by
        true distance, ties by index; with ``preferred`` partners — GPS robots, for the
        cooperative estimator — first), ``>= 1`` — a bound real ranging radios have, and what
        keeps a large swarm's estimation O(N). Dropout applies after this selection.

    References
    ----------
    Paper §4.1-4.3 (noisy distance sensors); the noise level is not given in the paper.
    """

    noise_std: float = 0.05
    max_range: float = 5.0
    dropout: float = 0.0
    max_anchors: int = 8

    def __post_init__(self) -> None:
        if isinstance(self.max_anchors, bool) or not isinstance(self.max_anchors, int | np.integer):
            raise ValueError(f"max_anchors must be an integer >= 1, got {self.max_anchors!r}")
        if self.max_anchors < 1:
            raise ValueError(f"max_anchors must be >= 1, got {self.max_anchors!r}")
        noise_std = _real("noise_std", self.noise_std)
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise_std must be finite and >= 0 (m), got {self.noise_std!r}")
        max_range = _real("max_range", self.max_range)
        if not max_range > 0.0:  # also rejects NaN
            raise ValueError(f"max_range must be > 0 (m), got {self.max_range!r}")
        dropout = _real("dropout", self.dropout)
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout!r}")


def pairwise_ranges(positions: np.ndarray) -> np.ndarray:
    """True Euclidean distances between all pairs of robots.

    Parameters
    ----------
    positions : numpy.ndarray, shape (N, 2)
        Robot positions in m.

    Returns
    -------
    numpy.ndarray, shape (N, N)
        ``out[i, j] = ||positions[j] - positions[i]||`` in m; symmetric with an exact-zero
        diagonal.

    References
    ----------
    Paper §4.3 (the distances ``d_i`` used by eq. 20).
    """
    positions = _check_positions(positions)
    diff = positions[None, :, :] - positions[:, None, :]
    # hypot avoids overflow/underflow of the squared components.
    return np.hypot(diff[..., 0], diff[..., 1])


def measure_ranges(
    params: RangeSensorParams,
    positions: np.ndarray,
    rng: np.random.Generator,
    requested: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy range readings between robots, with sensing range, dropout and request masks.

    Reading ``(i, j)`` is robot ``i``'s measurement of its distance to robot ``j``:
    ``max(0, d_ij + noise_std * z_ij)`` with ``z_ij ~ N(0, 1)`` independent per ordered pair, so
    ``ranges`` is in general not symmetric. It is valid when it was requested, ``i != j``,
    the true distance ``d_ij <= max_range`` and it was not dropped (``u_ij < dropout`` with
    ``u_ij ~ U[0, 1)``).

    Parameters
    ----------
    params : RangeSensorParams
        Sensor parameters.
    positions : numpy.ndarray, shape (N, 2)
        True robot positions in m.
    rng : numpy.random.Generator
        Source of randomness. Exactly one ``(N, N)`` standard normal block and then one
        ``(N, N)`` uniform block are drawn per call, whatever ``requested`` and ``params`` are,
        so that a seed gives the same noise under every mask and estimator.
    requested : numpy.ndarray of bool, shape (N, N), optional
        Which readings each robot takes (row ``i`` = robot ``i``). Default: all off-diagonal.

    Returns
    -------
    ranges : numpy.ndarray, shape (N, N)
        Readings in m, NaN where ``valid`` is False.
    valid : numpy.ndarray of bool, shape (N, N)
        Which readings exist; the diagonal is always False.

    References
    ----------
    Paper §4.1-4.3 (noisy distance sensing feeding AVT and multilateration).
    """
    positions = _check_positions(positions)
    n = positions.shape[0]
    if requested is not None:
        requested = _check_mask("requested", requested, (n, n))
    # Fixed draw order and size: the stream must not depend on masks or parameter values.
    z = rng.standard_normal((n, n))
    u = rng.random((n, n))
    return range_readings(params, positions, z, u, requested)


def range_readings(
    params: RangeSensorParams,
    positions: np.ndarray,
    noise: np.ndarray,
    uniform: np.ndarray,
    requested: np.ndarray | None = None,
    preferred: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Range readings from pre-drawn noise: the deterministic part of :func:`measure_ranges`.

    Parameters
    ----------
    params : RangeSensorParams
    positions : numpy.ndarray, shape (N, 2), true positions in m (not validated here)
    noise : numpy.ndarray, shape (N, N), standard normal draws z_ij
    uniform : numpy.ndarray, shape (N, N), U[0, 1) draws u_ij (dropout when u_ij < dropout)
    requested : numpy.ndarray of bool, shape (N, N), optional
    preferred : numpy.ndarray of bool, shape (N,), optional
        Partners ranked before all others in the ``max_anchors`` selection (the cooperative
        estimator: GPS robots first, then the nearest GPS-denied ones).

    Returns
    -------
    ranges, valid : as :func:`measure_ranges`.
    """
    true = pairwise_ranges(positions)
    z, u = noise, uniform
    reading = np.maximum(0.0, true + params.noise_std * z)
    candidate = true <= params.max_range
    np.fill_diagonal(candidate, False)
    if requested is not None:
        candidate &= requested
    n = true.shape[0]
    if n > params.max_anchors:
        # Keep each row's max_anchors nearest candidates (stable sort: ties by index),
        # preferred partners first.
        dist = np.where(candidate, true, np.inf)
        if preferred is None:
            order = np.argsort(dist, axis=1, kind="stable")
        else:
            group = np.where(candidate, np.where(np.asarray(preferred)[None, :], 0, 1), 2)
            order = np.lexsort((dist, group), axis=1)
        rank = np.empty_like(order)
        np.put_along_axis(rank, order, np.arange(n)[None, :], axis=1)
        candidate &= rank < params.max_anchors
    valid = candidate & (u >= params.dropout)
    return np.where(valid, reading, np.nan), valid


@dataclass(frozen=True)
class GPSParams:
    """Parameters of the GPS receiver.

    Parameters
    ----------
    noise_std : float, default 0.0
        Standard deviation in m of the Gaussian noise added independently to each axis of a
        fix, ``>= 0``.

    References
    ----------
    Paper §4 (robots with GPS share their positions); the paper treats GPS as exact.
    """

    noise_std: float = 0.0

    def __post_init__(self) -> None:
        noise_std = _real("noise_std", self.noise_std)
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f"noise_std must be finite and >= 0 (m), got {self.noise_std!r}")


@dataclass(frozen=True)
class OdometryParams:
    """Noise of a robot's odometry: what it measures of its own applied inputs [v, ω].

    Parameters
    ----------
    v_noise_std : float, default 0.0
        Standard deviation in m/s of the Gaussian noise on the measured forward speed, ``>= 0``.
    omega_noise_std : float, default 0.0
        Standard deviation in rad/s of the Gaussian noise on the measured turn rate, ``>= 0``.

    Notes
    -----
    Dead reckoning (every estimator, when it has too few anchors) and the EKF's prediction
    integrate the *measured* inputs; the heading is taken as known (compass). With both zero
    dead reckoning is exact. The paper does not model odometry.
    """

    v_noise_std: float = 0.0
    omega_noise_std: float = 0.0

    def __post_init__(self) -> None:
        for name in ("v_noise_std", "omega_noise_std"):
            value = _real(name, getattr(self, name))
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {getattr(self, name)!r}")


def odometry_readings(
    params: OdometryParams, inputs: np.ndarray, z_odometry: np.ndarray
) -> np.ndarray:
    """Measured inputs (N, 2): applied [v, ω] plus noise; ``z_odometry`` are N(0, 1) draws."""
    scale = np.array([params.v_noise_std, params.omega_noise_std])
    return np.asarray(inputs, dtype=float) + scale * np.asarray(z_odometry, dtype=float)


def _frozen_times(name: str, value: object) -> np.ndarray:
    arr = np.array(value, dtype=float)  # always a copy, so freezing cannot affect the caller
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of shape (N,), got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{name} must not contain NaN")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class GPSSchedule:
    """When each robot's GPS works: robot ``i`` has a fix for ``from[i] <= t < until[i]``.

    Parameters
    ----------
    available_from : numpy.ndarray, shape (N,)
        Start time in s of GPS availability per robot (``-inf``: from the start). Stored as a
        read-only float copy.
    available_until : numpy.ndarray, shape (N,)
        End time in s (exclusive) per robot (``+inf``: never lost). Must be
        ``>= available_from``. A robot with no GPS at all has ``from = until = +inf``.

    Notes
    -----
    The interval is half-open, so a robot that loses GPS at ``t = 600`` s still has a fix at
    ``599.99`` s but not at ``600.0`` s.

    References
    ----------
    Paper §5.1: robot 6 has no GPS; robot 3 loses it at t = 600 s (1-based robot numbers).
    """

    available_from: np.ndarray
    available_until: np.ndarray

    def __post_init__(self) -> None:
        start = _frozen_times("available_from", self.available_from)
        end = _frozen_times("available_until", self.available_until)
        if start.shape != end.shape:
            raise ValueError(
                f"available_from and available_until must have the same shape (N,), "
                f"got {start.shape} and {end.shape}"
            )
        if np.any(start > end):
            bad = int(np.flatnonzero(start > end)[0])
            raise ValueError(
                f"available_from must be <= available_until; robot {bad} has "
                f"{start[bad]} > {end[bad]}"
            )
        # Frozen dataclass: the validated, read-only copies replace the inputs.
        object.__setattr__(self, "available_from", start)
        object.__setattr__(self, "available_until", end)

    @property
    def n(self) -> int:
        """Number of robots ``N``."""
        return int(self.available_from.shape[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GPSSchedule):
            return NotImplemented
        return bool(
            np.array_equal(self.available_from, other.available_from)
            and np.array_equal(self.available_until, other.available_until)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable-looking array fields: not hashable

    @classmethod
    def always(cls, n: int) -> GPSSchedule:
        """Every one of ``n`` robots has GPS at all times.

        Parameters
        ----------
        n : int
            Number of robots, ``>= 0``.

        Returns
        -------
        GPSSchedule
        """
        return cls.from_events(n)

    @classmethod
    def from_events(
        cls,
        n: int,
        never: Sequence[int] = (),
        lost_at: Mapping[int, float] = MappingProxyType({}),
    ) -> GPSSchedule:
        """Build a schedule from per-robot events; robots not named have GPS always.

        Parameters
        ----------
        n : int
            Number of robots, ``>= 0``.
        never : sequence of int, default ()
            0-based indices of robots with no GPS at all.
        lost_at : mapping of int to float, default {}
            0-based robot index -> time in s at which its GPS is lost for good (available for
            ``t < lost_at[i]``).

        Returns
        -------
        GPSSchedule

        Raises
        ------
        ValueError
            If ``n`` is not a non-negative integer, an index is outside ``[0, n)``, a robot is
            listed both in ``never`` and ``lost_at``, or a loss time is NaN.

        Examples
        --------
        The paper's §5 scenario (robots 6 and 3 in 1-based numbering):

        >>> sched = GPSSchedule.from_events(6, never=[5], lost_at={2: 600.0})
        >>> sched.available(599.99).tolist()
        [True, True, True, True, True, False]
        >>> sched.available(600.0).tolist()
        [True, True, False, True, True, False]

        References
        ----------
        Paper §5.1.
        """
        if isinstance(n, bool) or not isinstance(n, Integral) or n < 0:
            raise ValueError(f"n must be a non-negative integer, got {n!r}")
        n = int(n)

        def index(name: str, i: object) -> int:
            if isinstance(i, bool) or not isinstance(i, Integral) or not 0 <= i < n:
                raise ValueError(
                    f"{name}: robot index {i!r} is out of range; indices are 0-based in "
                    f"[0, {n - 1}] for n = {n}"
                    if n > 0
                    else f"{name}: robot index {i!r} is out of range; there are no robots (n = 0)"
                )
            return int(i)

        start = np.full(n, -np.inf)
        end = np.full(n, np.inf)
        never_idx = {index("never", i) for i in never}
        for i in never_idx:
            start[i] = np.inf
        for key, t in lost_at.items():
            i = index("lost_at", key)
            if i in never_idx:
                raise ValueError(f"lost_at: robot {i} is also listed in never")
            t_lost = _real(f"lost_at[{i}]", t)
            if math.isnan(t_lost):
                raise ValueError(f"lost_at[{i}] must not be NaN")
            end[i] = t_lost
        return cls(available_from=start, available_until=end)

    def available(self, t: float) -> np.ndarray:
        """Which robots have a GPS fix at time ``t``.

        Parameters
        ----------
        t : float
            Time in s.

        Returns
        -------
        numpy.ndarray of bool, shape (N,)
            ``available_from <= t < available_until``.
        """
        t = _real("t", t)
        if math.isnan(t):
            raise ValueError("t must not be NaN")
        return (self.available_from <= t) & (t < self.available_until)


def read_gps(
    params: GPSParams,
    positions: np.ndarray,
    available: np.ndarray,
    rng: np.random.Generator,
) -> np.ndarray:
    """GPS fixes for robots whose GPS is available.

    Parameters
    ----------
    params : GPSParams
        GPS parameters.
    positions : numpy.ndarray, shape (N, 2)
        True robot positions in m.
    available : numpy.ndarray of bool, shape (N,)
        Which robots have a fix, e.g. ``GPSSchedule.available(t)``.
    rng : numpy.random.Generator
        Source of randomness; exactly one ``(N, 2)`` standard normal block is drawn per call,
        whatever ``available`` and ``params`` are.

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        ``positions + noise_std * z`` in m, with NaN rows where ``available`` is False.

    References
    ----------
    Paper §4 (GPS-equipped robots share their positions), §5.1 (GPS events).
    """
    positions = _check_positions(positions)
    available = _check_mask("available", available, (positions.shape[0],))
    return gps_fixes(params, positions, available, rng.standard_normal(positions.shape))


def gps_fixes(
    params: GPSParams, positions: np.ndarray, available: np.ndarray, noise: np.ndarray
) -> np.ndarray:
    """GPS fixes from pre-drawn standard normal ``noise`` (N, 2): the deterministic part of
    :func:`read_gps`; NaN rows where ``available`` is False."""
    fixes = positions + params.noise_std * noise
    return np.where(available[:, None], fixes, np.nan)
