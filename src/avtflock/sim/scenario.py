"""The scenario: a frozen composition of every parameter object a run needs.

No I/O here — TOML files, validation of user input and the registry of built-in scenarios
live in :mod:`avtflock.io.config`. Robot indices are 0-based in this module (the TOML files and
the metrics use the paper's 1-based robot ids).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from avtflock.estimation.registry import (
    ESTIMATOR_KINDS,
)
from avtflock.model.flocking import FlockingParams
from avtflock.model.obstacles import Obstacles
from avtflock.model.reference import Reference
from avtflock.model.unicycle import UnicycleParams
from avtflock.sensing.ranging import GPSParams, GPSSchedule, OdometryParams, RangeSensorParams

FloatArray = NDArray[np.float64]
#: The names ``estimator.kind`` takes (the registry's, in its order).
EstimatorKind = Literal[ESTIMATOR_KINDS]  # type: ignore[valid-type]
RefineKind = Literal["none", "gauss-newton", "huber"]


@dataclass(frozen=True)
class InitialConditions:
    """Initial poses: given, or drawn at random (from the run's seed) with a minimum spacing.

    Attributes
    ----------
    kind : {"random", "given", "lattice"}
    x_range, y_range : (low, high), m — the box random positions are drawn in.
    min_spacing : float, m — no two random robots closer than this.
    spacing, center, jitter : "lattice": a hexagonal patch of the N sites nearest ``center``
        at ``spacing`` m, each moved by a uniform random offset of up to ``jitter``·spacing
        (connected when spacing < r).
    positions : array (N, 2) — used when kind == "given".
    headings : array (N,) rad — used when kind == "given"; random headings are uniform.
    """

    kind: Literal["random", "given", "lattice"] = "random"
    x_range: tuple[float, float] = (-1.0, 1.0)
    y_range: tuple[float, float] = (-1.0, 1.0)
    min_spacing: float = 0.3
    spacing: float = 0.41
    center: tuple[float, float] = (0.0, 0.0)
    jitter: float = 0.05
    positions: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    headings: FloatArray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class RandomGPSEvents:
    """GPS outages drawn per run from the seed, on top of the fixed schedule.

    Attributes
    ----------
    denied_fraction : float in [0, 1) — this fraction of the robots with no fixed GPS event
        never has GPS.
    loss_fraction : float in [0, 1] — this fraction of the remaining GPS robots loses GPS at a
        time drawn uniformly in ``loss_window``.
    loss_window : (start, end), s.
    """

    denied_fraction: float = 0.0
    loss_fraction: float = 0.0
    loss_window: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class EstimatorParams:
    """How GPS-denied robots estimate their position (paper §4.2-4.3 and issue 4's rivals).

    Attributes
    ----------
    kind : one of ``ESTIMATOR_KINDS``
        Range level — each range channel is filtered, then multilateration (eq. 18-20):
        "raw" (readings as they are), "avt" (Adaptive Value Tracker, Algorithm 1), "mean" /
        "median" (moving mean / median of the channel's last ``window`` readings), "kf" (a
        Kalman filter per channel with a constant-velocity range model).
        Position level — "ekf": an extended Kalman filter per GPS-denied robot over its
        offset-point position, predicted with its odometry (applied v, ω plus odometry noise,
        heading known) and updated with each range to a GPS robot; "cooperative": the same
        filter, also ranging to GPS-denied neighbours (after the GPS robots in the
        ``max_anchors`` budget), whose broadcast prior estimate is used as an anchor with its
        covariance added to the range noise. Cross-correlations between robots' estimates
        are ignored (two robots ranging each other reuse each other's information, so the
        covariances are somewhat optimistic), and the default R (which includes the GPS
        noise) is also used for ranges to GPS-denied anchors.
    delta_min, delta_max : float, m — AVT step bounds (Δ_min is the precision).
    increase_factor, decrease_factor : float — AVT λ_inc, λ_dec.
    boost_after_preserve : bool — reference-library variant of the step rule (NOTES.md).
    tolerance : float, m — |error| ≤ tolerance gives PRESERVE feedback.
    reset_after : float, s — a range channel (any range-level filter) silent for longer
        restarts at its next reading; a filtered range is usable for this long after its
        last reading.
    max_condition : float — multilateration refuses anchor geometries with cond(X) above this.
    window : int ≥ 1 — readings in the moving mean / median.
    kf_process_noise : float > 0, m²/s³ — spectral density q of the range acceleration
        (white-noise-acceleration model) in the per-channel Kalman filter.
    kf_measurement_variance : float > 0, m² — R of the per-channel Kalman filter.
    kf_initial_rate_std : float ≥ 0, m/s — prior std of the range rate at a channel start.
    ekf_initial_std : float ≥ 0, m — prior std of a robot's position when it starts without
        GPS (the prior mean is its deployment point, which is known; the std only inflates
        the prior).
    ekf_process_noise : float > 0, m²/s — extra random-walk variance rate added to the
        odometry-driven process noise (> 0: a zero covariance would ignore every range).
    ekf_measurement_variance : float > 0, m² — R of a range update.
    odometry_v_std, odometry_omega_std : float ≥ 0 — the odometry noise the EKF assumes, m/s
        and rad/s (normally the simulated odometry noise).
    refine : {"none", "gauss-newton", "huber"}
        Range-level kinds only: after the linear solution of eq. 18-20, ``refine_iterations``
        Gauss–Newton steps on the range residuals Σ ρ(‖x − a_j‖ − r_j), ρ quadratic or
        Huber with scale ``huber_scale`` (iteratively reweighted).
    refine_iterations : int ≥ 1
    huber_scale : float > 0, m (from a scenario file: 1.345 × the range noise σ unless set)
    """

    kind: EstimatorKind = "avt"
    delta_min: float = 0.001
    delta_max: float = 0.05
    increase_factor: float = 2.0
    decrease_factor: float = 3.0
    boost_after_preserve: bool = False
    tolerance: float = 0.0
    reset_after: float = 1.0
    max_condition: float = 1e3
    window: int = 10
    kf_process_noise: float = 0.01
    kf_measurement_variance: float = 0.0025
    kf_initial_rate_std: float = 0.3
    ekf_initial_std: float = 0.05
    ekf_process_noise: float = 1e-5
    ekf_measurement_variance: float = 0.0025
    odometry_v_std: float = 0.0
    odometry_omega_std: float = 0.0
    refine: RefineKind = "none"
    refine_iterations: int = 5
    huber_scale: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ValueError(f"kind must be one of {', '.join(ESTIMATOR_KINDS)}, got {self.kind!r}")
        if self.refine not in ("none", "gauss-newton", "huber"):
            raise ValueError(f"refine must be none, gauss-newton or huber, got {self.refine!r}")
        for name in ("window", "refine_iterations"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        positive = (
            "delta_min", "delta_max", "reset_after", "kf_process_noise",
            "kf_measurement_variance", "ekf_process_noise", "ekf_measurement_variance",
            "huber_scale",
        )  # fmt: skip
        non_negative = (
            "tolerance", "kf_initial_rate_std", "ekf_initial_std", "odometry_v_std",
            "odometry_omega_std",
        )  # fmt: skip
        for name in positive + non_negative:
            value = float(getattr(self, name))
            low_ok = value > 0 if name in positive else value >= 0
            if not (np.isfinite(value) and low_ok):
                bound = "> 0" if name in positive else ">= 0"
                raise ValueError(f"{name} must be finite and {bound}, got {getattr(self, name)!r}")
        if not self.max_condition >= 1:
            raise ValueError(f"max_condition must be >= 1, got {self.max_condition!r}")


@dataclass(frozen=True)
class Scenario:
    """Everything one simulation needs (see :func:`avtflock.simulate`).

    Attributes
    ----------
    name, description : str
    n_robots : int
    duration, dt : float, s — run length and fixed step.
    record_every : int — keep one sample of the time series every this many steps.
    settle_time : float, s — lattice metrics are computed after this time.
    initial : InitialConditions
    unicycle : UnicycleParams
    flocking : FlockingParams
    obstacles : Obstacles
    reference : Reference
    range_sensor : RangeSensorParams
    gps : GPSParams
    odometry : OdometryParams — noise on the measured inputs (dead reckoning, EKF)
    gps_schedule : GPSSchedule (fixed events)
    gps_events : RandomGPSEvents (drawn per run)
    estimator : EstimatorParams
    source : str — the scenario's TOML text (written to the run directory; may be empty).
    """

    name: str
    n_robots: int
    duration: float
    dt: float
    reference: Reference
    gps_schedule: GPSSchedule
    description: str = ""
    record_every: int = 1
    settle_time: float = 0.0
    initial: InitialConditions = field(default_factory=InitialConditions)
    unicycle: UnicycleParams = field(default_factory=UnicycleParams)
    flocking: FlockingParams = field(default_factory=FlockingParams)
    obstacles: Obstacles = field(default_factory=Obstacles)
    range_sensor: RangeSensorParams = field(default_factory=RangeSensorParams)
    gps: GPSParams = field(default_factory=GPSParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)
    gps_events: RandomGPSEvents = field(default_factory=RandomGPSEvents)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    source: str = ""

    @property
    def n_steps(self) -> int:
        """Number of integration steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))
