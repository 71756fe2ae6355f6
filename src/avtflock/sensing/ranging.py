"""Sensor models: inter-robot range sensor and GPS with per-robot availability schedules.

Every robot may carry a range sensor (e.g. ultrasonic) that measures its distance to the other
robots, a GPS receiver that may be absent or lose its signal at some time, and odometry. The
parameters are frozen dataclasses; the readings are numba kernels of one robot (or one pair)
whose noise is a counter-based draw of (step, robot, peer) (:mod:`avtflock.sensing.noise`): the
same seed gives the same noise on the same reading under every estimator, request pattern and
neighbour search.

References
----------
Paper §4 (robots with GPS share their positions; GPS-denied robots use range sensing) and §5
(robot 6 never has GPS; robot 3 loses it at t = 600 s). The range-noise level is not given in
the paper (NOTES.md, "Not given"); the 0.05 m default follows NOTES.md's plain implementation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from numbers import Integral, Real
from types import MappingProxyType
from typing import Annotated, Literal, NamedTuple

import numpy as np
from annotated_types import Ge, Gt, Le, Lt
from numpy.typing import NDArray

from avtflock._jit import kernel
from avtflock.model.limits import INF_ALLOWED, STRICT
from avtflock.sensing.noise import (
    STREAM_DROPOUT,
    STREAM_GPS_X,
    STREAM_GPS_Y,
    STREAM_ODOMETRY,
    STREAM_ODOMETRY_SCALE,
    STREAM_OUTLIER,
    STREAM_OUTLIER_SIZE,
    STREAM_RANGE_BIAS,
    STREAM_RANGE_NOISE,
    STREAM_STUDENT_GAMMA,
    counter_normal,
    counter_uniform,
)

__all__ = [
    "GPSParams",
    "GPSSchedule",
    "OdometryParams",
    "RangeSensorParams",
    "SensorRecord",
    "gps_fix",
    "odometry_reading",
    "odometry_readings",
    "range_reading",
    "ranging_slot",
    "round_robin_select",
    "select_nearest",
    "sensor_record",
]


def _real(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class RangeSensorParams:
    """The inter-robot range sensor (``[sensors.range]``).

    Attributes
    ----------
    noise_std : float ≥ 0, default 0.05
        Standard deviation in m of the additive Gaussian noise on each reading.
    max_range : float > 0, default 5.0
        Sensing range in m; pairs whose true distance exceeds it give no reading.
    dropout : float in [0, 1), default 0.0
        Probability that an otherwise valid reading is lost, independently per ordered pair
        and per call.
    max_anchors : int ≥ 1, default 8
        A robot ranges to at most this many of its requested partners, the nearest ones (by
        true distance, ties by index; with ``preferred`` partners — GPS robots, for the
        cooperative estimator — first) — a bound real ranging radios have, and what keeps a
        large swarm's estimation O(N). Dropout applies after this selection.
    bias_mean : float, default 0.0
        Mean in m of the constant bias of a link (e.g. antenna delay).
    bias_std : float ≥ 0, default 0.0
        Spread in m of the link biases: link {i, j} reads ``b_ij = bias_mean + bias_std ·
        z_ij`` too long, z_ij a standard normal drawn once per run (the same at every step,
        the same for i → j and j → i, another for every link and seed).
    noise : {"gaussian", "student-t"}, default "gaussian"
        Distribution of the additive noise; "student-t": heavy-tailed, a Student-t variate of
        ``dof`` degrees of freedom scaled so that its standard deviation is ``noise_std``
        (``t · sqrt((dof − 2) / dof)``; t = z · sqrt(dof / V), z the Gaussian draw of the same
        reading, V ~ χ²_dof by Marsaglia–Tsang).
    dof : float > 2, default 4.0
        Degrees of freedom of the "student-t" noise (unused when Gaussian).
    outlier_prob : float in [0, 1), default 0.0
        Probability that a reading is a non-line-of-sight outlier, independently per reading.
    outlier_mean : float > 0, default 0.5
        Mean in m of an outlier's excess: it reads ``Exponential(outlier_mean)`` too long.
    resolution : float ≥ 0, default 0.0
        Readings are rounded to the nearest multiple of this, in m (halves up; 0: not rounded).
    rate_hz : float > 0, default inf
        Ranging rate in Hz (inf, the default: every step). Every robot ranges at step 0 and at
        the steps where ``floor(t · rate_hz)`` increments (t = k · dt; the same phase for all
        robots), i.e. every ``1 / rate_hz`` s when that is a multiple of dt, else at the first
        step after each multiple; a rate ≥ 1 / dt ranges every step. Between ranging steps a
        robot has no new reading (its range channels hold their last value).
    schedule : {"all", "round-robin"}, default "all"
        "all": a robot reads all of its selected partners in a ranging slot; "round-robin": it
        reads one of them (a UWB radio ranges one partner at a time), the ``(s mod n)``-th in
        increasing robot index of its n selected partners, s the number of ranging slots
        before this one (the step with ``rate_hz`` unset) — so with an unchanged selection each
        partner is read once every n slots.

    Notes
    -----
    A reading is ``max(0, d + σ ε + b_ij + e)``, rounded to ``resolution``, or lost
    (dropout): ε the unit-variance noise, e the outlier excess (0 but with
    ``outlier_prob``).

    References
    ----------
    Paper §4.1-4.3 (noisy distance sensors); the noise level is not given in the paper.
    """

    noise_std: Annotated[float, Ge(0)] = 0.05
    max_range: Annotated[float, Gt(0)] = 5.0
    dropout: Annotated[float, Ge(0), Lt(1)] = 0.0
    max_anchors: Annotated[int, STRICT, Ge(1)] = 8
    bias_mean: float = 0.0
    bias_std: Annotated[float, Ge(0)] = 0.0
    noise: Literal["gaussian", "student-t"] = "gaussian"
    dof: Annotated[float, Gt(2)] = 4.0
    outlier_prob: Annotated[float, Ge(0), Lt(1)] = 0.0
    outlier_mean: Annotated[float, Gt(0)] = 0.5
    resolution: Annotated[float, Ge(0)] = 0.0
    rate_hz: Annotated[float, INF_ALLOWED, Gt(0)] = math.inf
    schedule: Literal["all", "round-robin"] = "all"


@dataclass(frozen=True)
class GPSParams:
    """The GPS receivers (``[sensors.gps]``): their noise and when each robot has a fix.

    Robot ids here are the paper's, 1-based.

    Attributes
    ----------
    noise_std : float ≥ 0, default 0.0
        Standard deviation in m of the Gaussian noise added independently to each axis of a
        fix (the paper treats GPS as exact).
    never : list of int
        Ids of the robots that never have GPS.
    lost_at : {id: t}
        Robots that lose GPS for good at time t ≥ 0 s (a fix for t' < t).
    denied_fraction : float in [0, 1)
        Drawn per run from the seed, among the robots with no fixed event above: this
        fraction never has GPS …
    loss_fraction : float in [0, 1]
        … and this fraction of the remaining GPS robots loses it at a time drawn uniformly in
        ``loss_window``.
    loss_window : (start, end), s, 0 ≤ start ≤ end.

    References
    ----------
    Paper §4 (robots with GPS share their positions) and §5.1 (robot 6 has no GPS; robot 3
    loses it at t = 600 s).
    """

    noise_std: Annotated[float, Ge(0)] = 0.0
    never: list[Annotated[int, STRICT]] = field(default_factory=list)
    lost_at: dict[int, Annotated[float, Ge(0)]] = field(default_factory=dict)
    denied_fraction: Annotated[float, Ge(0), Lt(1)] = 0.0
    loss_fraction: Annotated[float, Ge(0), Le(1)] = 0.0
    loss_window: tuple[float, float] = (0.0, 0.0)

    def fixed_schedule(self, n: int) -> GPSSchedule:
        """The schedule of ``never`` and ``lost_at`` for ``n`` robots (the random events of
        ``denied_fraction`` and ``loss_fraction`` are drawn per run, by the engine)."""
        lost_at = {i - 1: t for i, t in self.lost_at.items()}
        return GPSSchedule.from_events(n, never=[i - 1 for i in self.never], lost_at=lost_at)


@dataclass(frozen=True)
class OdometryParams:
    """Noise of a robot's odometry: what it measures of its own applied inputs [v, ω]
    (``[sensors.odometry]``).

    Attributes
    ----------
    v_noise_std : float ≥ 0, default 0.0
        Standard deviation in m/s of the Gaussian noise on the measured forward speed.
    omega_noise_std : float ≥ 0, default 0.0
        Standard deviation in rad/s of the Gaussian noise on the measured turn rate.
    scale_std : float ≥ 0, default 0.0
        Spread of the wheel-scale error: robot i measures ``(1 + s_i) · v`` (then the noise),
        s_i ~ N(0, scale_std²) drawn once per robot and run (dimensionless; 0.01 = 1 %).
    omega_bias : float, default 0.0
        Constant in rad/s added to every robot's measured turn rate (a gyro bias: the
        dead-reckoned heading drifts, when the heading is estimated from odometry).
    heading : {"known", "estimated"}, default "known"
        What a robot knows of its heading θ. ``"known"`` (a compass): the true θ.
        ``"estimated"``: only its start heading; from there its belief θ̂ is dead-reckoned
        with its measured inputs (``pose-ekf``: the EKF's own heading state), and θ̂ replaces
        θ in its inputs Λ⁻¹(θ̂) u (eq. (16)), its dead reckoning and its EKF's covariance
        prediction. GPS robots too (a fix gives a position, not a heading).

    Notes
    -----
    Dead reckoning (every estimator, when it has too few anchors) and the EKF's prediction
    integrate the *measured* inputs, from the true heading (``heading = "known"``) or the
    believed one (``"estimated"``). With the four error terms zero dead reckoning is exact
    (and θ̂ = θ). The paper does not model odometry.
    """

    v_noise_std: Annotated[float, Ge(0)] = 0.0
    omega_noise_std: Annotated[float, Ge(0)] = 0.0
    scale_std: Annotated[float, Ge(0)] = 0.0
    omega_bias: float = 0.0
    heading: Literal["known", "estimated"] = "known"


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


#: Most attempts of the gamma draw of a Student-t reading (Marsaglia–Tsang accepts > 95 % of
#: attempts for a shape ≥ 1: a draw needing more has probability < 1e-40).
STUDENT_MAX_ATTEMPTS = 32


class SensorRecord(NamedTuple):
    """The sensor parameters the compiled kernels take (:func:`sensor_record`); the fields
    after ``odometry_omega_std`` default to their feature being off."""

    range_noise_std: float
    max_range: float
    dropout: float
    max_anchors: int
    gps_noise_std: float
    odometry_v_std: float
    odometry_omega_std: float
    range_bias_mean: float = 0.0
    range_bias_std: float = 0.0
    range_t_dof: float = 0.0  # Student-t degrees of freedom; 0: Gaussian noise
    outlier_prob: float = 0.0
    outlier_mean: float = 0.5
    range_resolution: float = 0.0
    range_rate_hz: float = math.inf  # inf: every step
    round_robin: bool = False
    odometry_scale_std: float = 0.0
    odometry_omega_bias: float = 0.0


def sensor_record(
    ranges: RangeSensorParams, gps: GPSParams, odometry: OdometryParams
) -> SensorRecord:
    """The range sensor, GPS and odometry parameters as one :class:`SensorRecord`."""
    return SensorRecord(
        float(ranges.noise_std), float(ranges.max_range), float(ranges.dropout),
        int(ranges.max_anchors), float(gps.noise_std), float(odometry.v_noise_std),
        float(odometry.omega_noise_std), float(ranges.bias_mean), float(ranges.bias_std),
        float(ranges.dof) if ranges.noise == "student-t" else 0.0, float(ranges.outlier_prob),
        float(ranges.outlier_mean), float(ranges.resolution), float(ranges.rate_hz),
        ranges.schedule == "round-robin", float(odometry.scale_std),
        float(odometry.omega_bias),
    )  # fmt: skip


SELECT_BY_RANK = 64
"""Candidates up to which :func:`select_nearest` ranks all pairs (O(n²), branch-free)."""


@kernel(inline="always")
def _ranks_before(
    cand_j: NDArray[np.int64], cand_d: NDArray[np.float64], preferred: NDArray[np.bool_],
    a: int, b: int,
) -> bool:  # fmt: skip
    """Whether candidate a comes before b in (preferred first, distance, index) order."""
    pa = preferred[cand_j[a]]
    pb = preferred[cand_j[b]]
    if pa != pb:
        return pa
    if cand_d[a] != cand_d[b]:
        return cand_d[a] < cand_d[b]
    return cand_j[a] < cand_j[b]


@kernel(_nrt=False)
def select_nearest(
    cand_j: NDArray[np.int64],
    cand_d: NDArray[np.float64],
    ncand: int,
    max_anchors: int,
    preferred: NDArray[np.bool_],
    selected: NDArray[np.bool_],
    work: NDArray[np.int64],
) -> None:
    """Mark in ``selected[:ncand]`` the ``max_anchors`` nearest of the candidates
    ``cand_j[:ncand]`` at true distances ``cand_d`` (ties by index), ``preferred`` partners
    first (the cooperative estimator: GPS robots before the GPS-denied ones). Paper §4.3.

    The candidates are ordered by (preferred first, distance, index), a strict total order
    (indices are distinct), so the ``max_anchors`` first are one set. Up to
    ``SELECT_BY_RANK`` candidates, each is kept if fewer than ``max_anchors`` rank before it
    (all pairs compared, without branches: fast for the usual dozen or two); beyond, the
    first ones are kept in order in ``work`` while the candidates are read once, each
    displacing the last kept if it ranks before it. ``work``: int64 scratch, at least
    ``max_anchors`` and ``min(ncand, SELECT_BY_RANK)`` long.
    """
    for a in range(ncand):
        selected[a] = ncand <= max_anchors
    if ncand <= max_anchors:
        return
    if ncand <= SELECT_BY_RANK:
        for a in range(ncand):
            work[a] = preferred[cand_j[a]]
        for a in range(ncand):
            pa = work[a]
            da = cand_d[a]
            ja = cand_j[a]
            rank = 0
            for b in range(ncand):
                pb = work[b]
                db = cand_d[b]
                rank += (pb > pa) | ((pb == pa) & ((db < da) | ((db == da) & (cand_j[b] < ja))))
            selected[a] = rank < max_anchors
        return
    kept = 0
    for a in range(ncand):
        if kept == max_anchors:
            if not _ranks_before(cand_j, cand_d, preferred, a, work[kept - 1]):
                continue
            kept -= 1  # the last kept is displaced
        b = kept
        while b > 0 and _ranks_before(cand_j, cand_d, preferred, a, work[b - 1]):
            work[b] = work[b - 1]
            b -= 1
        work[b] = a
        kept += 1
    for b in range(kept):
        selected[work[b]] = True


@kernel
def ranging_slot(k: int, dt: float, sr: SensorRecord):
    """Whether robots range at step k, and the slot counter s (ranging slots before this one):
    every step (s = k) when ``rate_hz · dt ≥ 1`` (``rate_hz`` unset: inf), else at k = 0 and
    where ``s = floor(k·dt·rate_hz)`` increments (1e-9 guards the rounding of k·dt·rate)."""
    rate = sr.range_rate_hz
    if rate * dt >= 1.0:
        return True, k
    s = int(math.floor(k * dt * rate + 1e-9))
    if k == 0:
        return True, 0
    return s > int(math.floor((k - 1) * dt * rate + 1e-9)), s


@kernel(_nrt=False)
def round_robin_select(
    cand_j: NDArray[np.int64], ncand: int, selected: NDArray[np.bool_], slot: int
) -> None:
    """Keep in ``selected[:ncand]`` one of the n selected candidates: the ``(slot mod n)``-th
    in increasing robot index ``cand_j`` (one two-way ranging exchange per slot)."""
    n_sel = 0
    for a in range(ncand):
        if selected[a]:
            n_sel += 1
    if n_sel <= 1:
        return
    want = slot % n_sel
    keep = -1
    for a in range(ncand):
        if not selected[a]:
            continue
        rank = 0  # selected candidates of lower robot index
        for b in range(ncand):
            if selected[b] and cand_j[b] < cand_j[a]:
                rank += 1
        if rank == want:
            keep = a
            break
    for a in range(ncand):
        selected[a] = a == keep


@kernel
def student_t_unit(key: np.uint64, k: int, i: int, j: int, z: float, dof: float) -> float:
    """A unit-variance Student-t variate of ``dof`` (> 2) degrees of freedom for reading
    (k, i, j): ``z · sqrt((dof − 2) / V)``, z the reading's standard normal, V ~ χ²_dof = 2 G,
    G ~ Gamma(dof/2, 1) by Marsaglia & Tsang (2000) on counter-based draws of (k, i, j), one
    stream triple per attempt (shape > 1: no boost needed)."""
    d = 0.5 * dof - 1.0 / 3.0
    c = 1.0 / math.sqrt(9.0 * d)
    g = d  # fallback after STUDENT_MAX_ATTEMPTS rejections (probability < 1e-40)
    for m in range(STUDENT_MAX_ATTEMPTS):
        x = counter_normal(key, STREAM_STUDENT_GAMMA + 3 * m, k, i, j)
        v = 1.0 + c * x
        if v <= 0.0:
            continue
        v = v * v * v
        u = counter_uniform(key, STREAM_STUDENT_GAMMA + 3 * m + 2, k, i, j)
        if u < 1.0 - 0.0331 * x * x * x * x or u <= 0.0:
            g = d * v
            break
        if math.log(u) < 0.5 * x * x + d * (1.0 - v + math.log(v)):
            g = d * v
            break
    return z * math.sqrt((dof - 2.0) / (2.0 * g))


@kernel(inline="always")
def link_bias(key: np.uint64, i: int, j: int, sr: SensorRecord) -> float:
    """The constant bias b_ij = bias_mean + bias_std · z of link {i, j} (z: step 0, the pair
    in increasing order — the same both ways and at every step)."""
    if sr.range_bias_std == 0.0:
        return sr.range_bias_mean
    return sr.range_bias_mean + sr.range_bias_std * counter_normal(
        key, STREAM_RANGE_BIAS, 0, min(i, j), max(i, j)
    )


@kernel(inline="always")
def outlier_excess(key: np.uint64, k: int, i: int, j: int, sr: SensorRecord) -> float:
    """The NLOS excess of reading (k, i, j): ``−outlier_mean · log(1 − u')`` (exponential)
    with probability ``outlier_prob`` (u < outlier_prob), else 0."""
    if sr.outlier_prob > 0.0 and counter_uniform(key, STREAM_OUTLIER, k, i, j) < sr.outlier_prob:
        return -sr.outlier_mean * math.log1p(-counter_uniform(key, STREAM_OUTLIER_SIZE, k, i, j))
    return 0.0


@kernel(inline="always")
def range_reading(
    key: np.uint64, k: int, i: int, j: int, distance: float, sr: SensorRecord
) -> float:
    """Robot i's reading of its distance to j at step k: max(0, d_ij + σ ε + b_ij + e),
    rounded to ``range_resolution``, or NaN when dropped (u_ij < dropout); ε is z_ij (Gaussian)
    or a unit-variance Student-t built on it, b_ij the link bias, e the outlier excess; all
    counter-based draws of (k, i, j) (paper §4.1-4.3; :class:`RangeSensorParams`)."""
    if sr.dropout > 0.0 and counter_uniform(key, STREAM_DROPOUT, k, i, j) < sr.dropout:
        return np.nan
    z = counter_normal(key, STREAM_RANGE_NOISE, k, i, j)
    if sr.range_t_dof > 0.0:
        z = student_t_unit(key, k, i, j, z, sr.range_t_dof)
    r = distance + sr.range_noise_std * z
    if sr.range_bias_mean != 0.0 or sr.range_bias_std != 0.0:
        r += link_bias(key, i, j, sr)
    if sr.outlier_prob > 0.0:
        r += outlier_excess(key, k, i, j, sr)
    r = max(0.0, r)
    if sr.range_resolution > 0.0:
        r = sr.range_resolution * math.floor(r / sr.range_resolution + 0.5)
    return r


@kernel(inline="always")
def gps_fix(key: np.uint64, k: int, i: int, x: float, y: float, sr: SensorRecord):
    """Robot i's GPS fix at step k: its true position plus N(0, σ²) per axis (paper §4)."""
    gx = counter_normal(key, STREAM_GPS_X, k, i, 0) if sr.gps_noise_std > 0 else 0.0
    gy = counter_normal(key, STREAM_GPS_Y, k, i, 0) if sr.gps_noise_std > 0 else 0.0
    return x + sr.gps_noise_std * gx, y + sr.gps_noise_std * gy


@kernel(inline="always")
def odometry_reading(key: np.uint64, k: int, i: int, v: float, w: float, sr: SensorRecord):
    """Robot i's odometry at step k of its applied [v, ω]: ``(1 + s_i) v + σ_v z_v`` and
    ``ω + ω_bias + σ_ω z_ω`` (s_i ~ N(0, scale_std²) once per robot: step 0, stream
    STREAM_ODOMETRY_SCALE; z counter-based normals of (k, i))."""
    if sr.odometry_scale_std > 0.0:
        v *= 1.0 + sr.odometry_scale_std * counter_normal(key, STREAM_ODOMETRY_SCALE, 0, i, 0)
    if sr.odometry_v_std > 0.0:
        v += sr.odometry_v_std * counter_normal(key, STREAM_ODOMETRY, k, i, 0)
    if sr.odometry_omega_std > 0.0:
        w += sr.odometry_omega_std * counter_normal(key, STREAM_ODOMETRY, k, i, 1)
    if sr.odometry_omega_bias != 0.0:
        w += sr.odometry_omega_bias
    return v, w


@kernel
def odometry_readings(
    key: np.uint64, steps: NDArray[np.int64], inputs: NDArray[np.float64], sr: SensorRecord
) -> NDArray[np.float64]:
    """Every robot's odometry at each of ``steps``: :func:`odometry_reading` of robot i's
    applied inputs ``inputs[a, i] = [v, ω]`` at step ``steps[a]``.

    Parameters
    ----------
    key : numpy.uint64
        The run's noise key (:func:`avtflock.sensing.noise.stream_key`).
    steps : numpy.ndarray of int64, shape (T,)
        The step k of each row.
    inputs : numpy.ndarray, shape (T, N, 2)
        Applied [v, ω] per row and robot, m/s and rad/s.
    sr : SensorRecord

    Returns
    -------
    numpy.ndarray, shape (T, N, 2)
        The measured [v, ω].
    """
    out = np.empty((inputs.shape[0], inputs.shape[1], 2))
    for a in range(inputs.shape[0]):
        for i in range(inputs.shape[1]):
            out[a, i, 0], out[a, i, 1] = odometry_reading(
                key, steps[a], i, inputs[a, i, 0], inputs[a, i, 1], sr
            )
    return out
