"""The scenario: a frozen tree of parameter dataclasses, the tree of the scenario file.

``scenario.estimator.kf.process_noise`` is the key ``estimator.kf.process_noise`` of the TOML
file and of ``--set``; ``scenario.robots.count`` is ``robots.count``. Each parameter is one
dataclass field — its default, its limits (``Annotated``, see :mod:`avtflock.model.limits`) and,
in its class docstring, its meaning — in the module it belongs to: the unicycle's in
:mod:`avtflock.model.unicycle`, the flocking law's in :mod:`avtflock.model.flocking`, the sensors'
in :mod:`avtflock.sensing.ranging`, each estimator's in its module (the sections of
``[estimator]`` come from the estimator registry). This module composes them.

No I/O here: reading TOML files, validating them against this tree (pydantic, once, at load),
the checks across keys and the built-in scenarios live in :mod:`avtflock.io.config`. Robot ids in
the tree are the paper's, 1-based, as in the files; the arrays of a run are 0-based.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Annotated, Any, Literal

from annotated_types import Ge, Gt, Le, Lt

from avtflock.estimation import registry
from avtflock.estimation.registry import ESTIMATOR_KINDS
from avtflock.model.flocking import FlockingParams
from avtflock.model.limits import STRICT
from avtflock.model.obstacles import Obstacles
from avtflock.model.reference import Reference
from avtflock.model.safety import SafetyParams
from avtflock.model.unicycle import UnicycleParams
from avtflock.sensing.ranging import GPSParams, GPSSchedule, OdometryParams, RangeSensorParams

#: The names ``estimator.kind`` takes (the registry's, in its order).
EstimatorKind = Literal[ESTIMATOR_KINDS]  # type: ignore[valid-type]
RefineKind = Literal["none", "gauss-newton", "huber"]
Point = tuple[float, float]


@dataclass(frozen=True)
class Simulation:
    """``[simulation]``: time.

    Attributes
    ----------
    duration : float > 0, s — run length.
    dt : float > 0, s — fixed step (≤ duration).
    record_dt : float > 0, s — one sample of the time series every this long (≥ dt; rounded
        to a whole number of steps, :attr:`Scenario.record_every`).
    settle_time : float ≥ 0, s — the lattice metrics are computed after this time.
    threads : "auto" or int ≥ 1 — threads of the compiled loop: "auto" one below
        :data:`~avtflock.sim.threads.THREADS_FROM` robots, else one or every core numba may
        use, whichever the run measures faster (a sweep's workers: one each); a number,
        exactly that many. Results do not depend on it (:mod:`avtflock.sim.threads`).
    """

    duration: Annotated[float, Gt(0)] = 1000.0
    dt: Annotated[float, Gt(0)] = 0.01
    record_dt: Annotated[float, Gt(0)] = 0.05
    settle_time: Annotated[float, Ge(0)] = 100.0
    threads: Literal["auto"] | Annotated[int, Ge(1)] = "auto"


@dataclass(frozen=True)
class InitialConditions:
    """``[robots.initial]``: initial poses, given or drawn from the run's seed.

    Attributes
    ----------
    kind : {"random", "given", "lattice"}
    x_range, y_range : (low, high), m, low < high — the box random positions are drawn in.
    min_spacing : float ≥ 0, m — no two random robots closer than this.
    spacing : float > 0, m; center : (x, y), m; jitter : float in [0, 0.5) — "lattice": a
        hexagonal patch of the N sites nearest ``center`` at ``spacing`` m, numbered row by
        row (increasing y, then x), each moved by a uniform random offset of up to
        ``jitter``·spacing (connected when spacing < r).
    positions : list of (x, y), m — "given": one per robot.
    headings : list of float, rad — "given": one per robot, or none (all 0); random
        headings are uniform.
    """

    kind: Literal["random", "given", "lattice"] = "random"
    x_range: Point = (-1.0, 1.0)
    y_range: Point = (-1.0, 1.0)
    min_spacing: Annotated[float, Ge(0)] = 0.3
    spacing: Annotated[float, Gt(0)] = 0.41
    center: Point = (0.0, 0.0)
    jitter: Annotated[float, Ge(0), Lt(0.5)] = 0.05
    positions: tuple[Point, ...] = ()
    headings: tuple[float, ...] = ()


@dataclass(frozen=True)
class _RobotCount:
    count: Annotated[int, STRICT, Ge(1), Le(1_000_000)] = 6


@dataclass(frozen=True)
class Robots(UnicycleParams, _RobotCount):
    """``[robots]``: how many, their unicycle model and where they start.

    Attributes
    ----------
    count : int, 1 … 1 000 000 — N.
    offset, omega_max, speed_max, integrator : the :class:`UnicycleParams` (this class is
        one: ``robots.record()`` is what the step loop takes).
    initial : InitialConditions
    """

    # (``_RobotCount`` is a base only so that ``count`` comes first, as in the files.)
    initial: InitialConditions = field(default_factory=InitialConditions)


@dataclass(frozen=True)
class Sensors:
    """``[sensors]``.

    Attributes
    ----------
    range : RangeSensorParams
    gps : GPSParams
    odometry : OdometryParams — noise on the measured inputs (dead reckoning, EKF).
    """

    range: RangeSensorParams = field(default_factory=RangeSensorParams)
    gps: GPSParams = field(default_factory=GPSParams)
    odometry: OdometryParams = field(default_factory=OdometryParams)


@dataclass(frozen=True)
class EstimatorSettings:
    """The keys of ``[estimator]`` every estimator shares (the class :class:`EstimatorParams`
    adds one field per parameter section of the registry).

    Attributes
    ----------
    kind : one of ``ESTIMATOR_KINDS`` (:mod:`avtflock.estimation.registry`)
        Range level — each range channel is filtered, then multilateration (eq. 18-20):
        "raw" (readings as they are), "avt" (Adaptive Value Tracker, Algorithm 1), "mean" /
        "median" (moving mean / median of the channel's last ``moving.window`` readings),
        "kf" (a Kalman filter per channel with a constant-velocity range model).
        Position level — "ekf": an extended Kalman filter per GPS-denied robot over its
        offset-point position, predicted with its odometry (applied v, ω plus odometry noise,
        heading known) and updated with each range to a GPS robot; "cooperative": the same
        filter, also ranging to GPS-denied neighbours (after the GPS robots in the
        ``max_anchors`` budget), whose broadcast prior estimate is used as an anchor with its
        covariance added to the range noise. Cross-correlations between robots' estimates
        are ignored (two robots ranging each other reuse each other's information, so the
        covariances are somewhat optimistic), and the default R (which includes the GPS
        noise) is also used for ranges to GPS-denied anchors.
    max_condition : float ≥ 1 — multilateration refuses anchor geometries with cond(X) above
        this.
    reset_after : float > 0, s (≥ simulation.dt) — a range channel (any range-level filter)
        silent for longer restarts at its next reading; a filtered range is usable for this
        long after its last reading.
    refine : {"none", "gauss-newton", "huber"}
        Range-level kinds only: after the linear solution of eq. 18-20, ``refine_iterations``
        Gauss–Newton steps on the range residuals Σ ρ(‖x − a_j‖ − r_j), ρ quadratic or
        Huber with scale ``huber_scale`` (iteratively reweighted).
    refine_iterations : int, 1 … 100
    huber_scale : float > 0, m (from a scenario file: 1.345 × the range noise σ unless set)
    range_bias : bool
        Range-level kinds only: then also estimate a range bias common to all of a robot's
        links, by Gauss–Newton on (x, y, b) with ≥ 4 anchors
        (:func:`~avtflock.estimation.multilateration.refine_with_bias_row`; after
        ``refine``, with its iterations and Huber scale). Real UWB ranges are biased.
    """

    kind: EstimatorKind = "avt"
    max_condition: Annotated[float, Ge(1)] = 1e3
    reset_after: Annotated[float, Gt(0)] = 1.0
    refine: RefineKind = "none"
    refine_iterations: Annotated[int, STRICT, Ge(1), Le(100)] = 5
    huber_scale: Annotated[float, Gt(0)] = 0.05
    range_bias: bool = False


def _estimator_class() -> type:
    """:class:`EstimatorSettings` plus one field per section of the registry, named after the
    section and holding its dataclass (``estimator.kf`` → ``RangeKFParams``): a new estimator
    with a new section needs no edit here."""
    sections = [
        (name, cls, field(default_factory=cls)) for name, cls in registry.sections().items()
    ]
    names = ", ".join(f"``{name}``" for name, _, _ in sections)
    return dataclasses.make_dataclass(
        "EstimatorParams",
        sections,
        bases=(EstimatorSettings,),
        frozen=True,
        namespace={
            "__module__": __name__,
            "__doc__": f"``[estimator]``: :class:`EstimatorSettings` and the parameter "
            f"sections of the registry, {names} (each the dataclass of its estimator "
            "module, :func:`avtflock.estimation.registry.sections`).",
        },
    )


EstimatorParams: Any = _estimator_class()


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """Everything one simulation needs (see :func:`avtflock.simulate`), as the scenario file
    says it: the fields are its sections.

    Attributes
    ----------
    name : str — names the default run directory.
    description : str
    simulation : Simulation
    robots : Robots
    flocking : FlockingParams
    obstacles : Obstacles
    reference : Reference
    sensors : Sensors
    estimator : EstimatorParams
    safety : SafetyParams — the CBF safety filter (off by default)
    source : str — the scenario's TOML text (written to the run directory; may be empty).
        Not a key of the file.
    """

    #: How pydantic validates a scenario file against this tree (:mod:`avtflock.io.config`);
    #: the dataclasses below declare no config of their own and inherit this one: unknown keys
    #: are errors, NaN and ±inf are refused (except where a field says INF_ALLOWED).
    __pydantic_config__ = {"extra": "forbid", "allow_inf_nan": False}

    name: str
    description: str = ""
    simulation: Simulation = field(default_factory=Simulation)
    robots: Robots = field(default_factory=Robots)
    flocking: FlockingParams = field(default_factory=FlockingParams)
    obstacles: Obstacles = field(default_factory=Obstacles)
    reference: Reference
    sensors: Sensors = field(default_factory=Sensors)
    estimator: EstimatorParams = field(default_factory=EstimatorParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    source: str = ""

    @property
    def n_steps(self) -> int:
        """Number of integration steps, round(duration / dt)."""
        return int(round(self.simulation.duration / self.simulation.dt))

    @property
    def record_every(self) -> int:
        """Steps between two recorded samples, round(record_dt / dt) (at least 1)."""
        return max(1, int(round(self.simulation.record_dt / self.simulation.dt)))

    @cached_property
    def fixed_gps_schedule(self) -> GPSSchedule:
        """When each robot has GPS by ``sensors.gps.never`` and ``lost_at`` (0-based rows);
        the random events of ``denied_fraction`` / ``loss_fraction`` are added per run
        (:func:`avtflock.sim.engine.resolve_gps_schedule`)."""
        return self.sensors.gps.fixed_schedule(self.robots.count)
