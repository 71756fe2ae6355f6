"""The scenario: a frozen composition of every parameter object a run needs.

No I/O here — TOML files, validation of user input and the registry of built-in scenarios
live in :mod:`avtflock.config`. Robot indices are 0-based in this module (the TOML files and
the metrics use the paper's 1-based robot ids).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from avtflock.flocking import FlockingParams
from avtflock.obstacles import Obstacles
from avtflock.reference import Reference
from avtflock.sensing import GPSParams, GPSSchedule, RangeSensorParams
from avtflock.unicycle import UnicycleParams

FloatArray = NDArray[np.float64]
EstimatorKind = Literal["avt", "raw"]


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
    """How GPS-denied robots estimate their position (paper §4.2-4.3).

    Attributes
    ----------
    kind : {"avt", "raw"}
        "avt": each range channel filtered by its own Adaptive Value Tracker (Algorithm 1);
        "raw": measured ranges go straight to multilateration.
    delta_min, delta_max : float, m — AVT step bounds (Δ_min is the precision).
    increase_factor, decrease_factor : float — AVT λ_inc, λ_dec.
    boost_after_preserve : bool — reference-library variant of the step rule (NOTES.md).
    tolerance : float, m — |error| ≤ tolerance gives PRESERVE feedback.
    reset_after : float, s — a channel silent for longer restarts at its next reading.
    max_condition : float — multilateration refuses anchor geometries with cond(X) above this.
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
    gps_events: RandomGPSEvents = field(default_factory=RandomGPSEvents)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    source: str = ""

    @property
    def n_steps(self) -> int:
        """Number of integration steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))
