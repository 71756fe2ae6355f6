"""Scenario files: TOML in and out, validation of user input (pydantic), built-in registry.

This is the edge where user input enters: every key of a scenario file is declared here with
its allowed range; unknown keys are errors. One name per parameter, from TOML key to ``--set``
override (``--set flocking.pi.kp_alpha=3``) to sweep key. Robot ids are the paper's, 1-based.
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
import warnings
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import tomli_w
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictInt,
    ValidationError,
    field_validator,
    model_validator,
)

from avtflock.errors import InputError
from avtflock.model.flocking import FlockingParams, OlfatiSaberGains, PIGains
from avtflock.model.obstacles import Obstacles
from avtflock.model.reference import CircleSegment, PointSegment, Reference, WaypointSegment
from avtflock.model.unicycle import UnicycleParams
from avtflock.sensing.ranging import GPSParams, GPSSchedule, OdometryParams, RangeSensorParams
from avtflock.sim.scenario import (
    EstimatorKind,
    EstimatorParams,
    InitialConditions,
    RandomGPSEvents,
    RefineKind,
    Scenario,
)

PosFloat = Annotated[float, Field(gt=0)]
PosFloatOrInf = Annotated[float, Field(gt=0, allow_inf_nan=True)]  # inf means "no bound"
NonNegFloat = Annotated[float, Field(ge=0)]
Point = tuple[float, float]


MAX_STEPS = 1e9


class ScenarioError(InputError):
    """A scenario file or override that is not valid; the message is one line naming the key."""


class ScenarioWarning(UserWarning):
    """A valid but doubtful setting (e.g. AVT precision not well below the range noise)."""


class _Model(BaseModel):
    # NaN and ±inf are rejected everywhere except in fields typed PosFloatOrInf.
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SimulationConfig(_Model):
    duration: PosFloat = 1000.0
    dt: PosFloat = 0.01
    record_dt: PosFloat = 0.05
    settle_time: NonNegFloat = 100.0


class InitialConfig(_Model):
    kind: Literal["random", "given", "lattice"] = "random"
    x_range: Point = (-1.0, 1.0)
    y_range: Point = (-1.0, 1.0)
    min_spacing: NonNegFloat = 0.3
    spacing: PosFloat = 0.41
    center: Point = (0.0, 0.0)
    jitter: Annotated[float, Field(ge=0, lt=0.5)] = 0.05
    positions: list[Point] = []
    headings: list[float] = []

    @model_validator(mode="after")
    def _ranges(self) -> InitialConfig:
        for key in ("x_range", "y_range"):
            lo, hi = getattr(self, key)
            if not lo < hi:
                raise ValueError(f"{key}: need low < high (got [{lo}, {hi}])")
        return self


class RobotsConfig(_Model):
    count: Annotated[StrictInt, Field(ge=1, le=1_000_000)] = 6
    offset: Annotated[float, Field(gt=0)] = 0.01
    omega_max: PosFloat = math.pi
    speed_max: PosFloatOrInf = math.inf
    integrator: Literal["euler", "rk4"] = "euler"
    initial: InitialConfig = InitialConfig()


class PIConfig(_Model):
    kp_alpha: NonNegFloat = 5.5
    ki_alpha: NonNegFloat = 0.5
    kp_beta: NonNegFloat = 0.3
    kp_gamma: NonNegFloat = 0.4
    nav_limit: tuple[PosFloat, PosFloat] = (1.75, 1.75)
    integral_limit: PosFloatOrInf = math.inf
    repulsion: Literal["sigma", "unit"] = "sigma"
    share_obstacle_terms: bool = True


class OlfatiSaberConfig(_Model):
    c1_alpha: NonNegFloat = 1.0
    c2_alpha: NonNegFloat = 2.0
    c1_beta: NonNegFloat = 3.0
    c2_beta: NonNegFloat = 2.0 * math.sqrt(3.0)
    c1_gamma: NonNegFloat = 0.4
    c2_gamma: NonNegFloat = 2.0 * math.sqrt(0.4)
    speed_limit: PosFloat = 1.0


class FlockingConfig(_Model):
    controller: Literal["pi", "olfati-saber"] = "pi"
    a: PosFloat = 1.0
    b: PosFloat = 1.0
    epsilon: PosFloat = 0.1
    h: Annotated[float, Field(gt=0, lt=1)] = 0.2
    d: PosFloat = 0.41
    r: PosFloat = 0.6
    d_obstacle: PosFloat = 0.45
    r_obstacle: PosFloat = 0.6
    pi: PIConfig = PIConfig()
    olfati_saber: OlfatiSaberConfig = OlfatiSaberConfig()

    @model_validator(mode="after")
    def _order(self) -> FlockingConfig:
        if self.a > self.b:
            raise ValueError(f"a: need 0 < a <= b (got a = {self.a}, b = {self.b})")
        if self.d >= self.r:
            raise ValueError(f"d: need 0 < d < r (got d = {self.d}, r = {self.r})")
        return self


class CircleObstacleConfig(_Model):
    center: Point
    radius: PosFloat


class WallConfig(_Model):
    start: Point
    end: Point

    @model_validator(mode="after")
    def _length(self) -> WallConfig:
        if self.start == self.end:
            raise ValueError(f"end: a wall needs two distinct end points (got {self.start} twice)")
        return self


class ObstaclesConfig(_Model):
    circles: list[CircleObstacleConfig] = []
    walls: list[WallConfig] = []


class CircleSegmentConfig(_Model):
    kind: Literal["circle"]
    start: float = 0.0
    center: Point = (0.0, 0.0)
    radius: PosFloat = 4.0
    period: float = 400.0
    phase: float = 0.0

    @model_validator(mode="after")
    def _period(self) -> CircleSegmentConfig:
        if self.period == 0:
            raise ValueError("period: must be non-zero (negative: clockwise)")
        return self


class PointSegmentConfig(_Model):
    kind: Literal["point"]
    start: float = 0.0
    position: Point = (0.0, 0.0)


class WaypointSegmentConfig(_Model):
    kind: Literal["waypoints"]
    start: float = 0.0
    points: Annotated[list[Point], Field(min_length=1)]
    speed: PosFloat = 0.1


Segment = Annotated[
    CircleSegmentConfig | PointSegmentConfig | WaypointSegmentConfig, Field(discriminator="kind")
]


class ReferenceConfig(_Model):
    segments: Annotated[list[Segment], Field(min_length=1)]

    @model_validator(mode="after")
    def _sorted(self) -> ReferenceConfig:
        starts = [s.start for s in self.segments]
        if starts != sorted(starts):
            raise ValueError(f"segments: start times must increase (got {starts})")
        if starts[0] > 0:
            raise ValueError(f"segments: the first segment must start at 0 (got {starts[0]})")
        return self


class RangeConfig(_Model):
    noise_std: NonNegFloat = 0.05
    max_range: PosFloat = 5.0
    dropout: Annotated[float, Field(ge=0, lt=1)] = 0.0
    max_anchors: Annotated[StrictInt, Field(ge=1)] = 8


class GPSConfig(_Model):
    noise_std: NonNegFloat = 0.0
    never: list[StrictInt] = []
    lost_at: dict[int, NonNegFloat] = {}
    denied_fraction: Annotated[float, Field(ge=0, lt=1)] = 0.0
    loss_fraction: Annotated[float, Field(ge=0, le=1)] = 0.0
    loss_window: Point = (0.0, 0.0)

    @model_validator(mode="after")
    def _window(self) -> GPSConfig:
        lo, hi = self.loss_window
        if not 0 <= lo <= hi:
            raise ValueError(f"loss_window: need 0 <= start <= end (got [{lo}, {hi}])")
        return self


class OdometryConfig(_Model):
    v_noise_std: NonNegFloat = 0.0
    omega_noise_std: NonNegFloat = 0.0


class SensorsConfig(_Model):
    range: RangeConfig = RangeConfig()
    gps: GPSConfig = GPSConfig()
    odometry: OdometryConfig = OdometryConfig()


#: Largest moving-window length (readings): the compiled median ranks its window, O(W²).
MAX_WINDOW = 200


class AVTConfig(_Model):
    delta_min: PosFloat = 0.001
    delta_max: PosFloat = 0.05
    increase_factor: Annotated[float, Field(gt=1)] = 2.0
    decrease_factor: Annotated[float, Field(gt=1)] = 3.0
    boost_after_preserve: bool = False
    tolerance: NonNegFloat = 0.0

    @model_validator(mode="after")
    def _deltas(self) -> AVTConfig:
        if self.delta_min >= self.delta_max:
            raise ValueError(
                f"delta_min: need delta_min < delta_max (got {self.delta_min} >= {self.delta_max})"
            )
        return self


class MovingConfig(_Model):
    window: Annotated[StrictInt, Field(ge=1, le=MAX_WINDOW)] = 10


class KFConfig(_Model):
    process_noise: PosFloat = 0.01  # 0 would freeze the gain: channels live the whole run
    measurement_variance: PosFloat | None = None  # None: sensors.range.noise_std²
    initial_rate_std: NonNegFloat = 0.3


class EKFConfig(_Model):
    initial_std: NonNegFloat = 0.05
    process_noise: PosFloat = 1e-5  # > 0: with P = 0 the filter would ignore every range
    measurement_variance: PosFloat | None = None  # None: range + GPS noise variances
    odometry_v_std: NonNegFloat | None = None  # None: sensors.odometry.v_noise_std
    odometry_omega_std: NonNegFloat | None = None  # None: sensors.odometry.omega_noise_std


class EstimatorConfig(_Model):
    kind: EstimatorKind = "avt"
    max_condition: Annotated[float, Field(ge=1)] = 1e3
    reset_after: PosFloat = 1.0
    refine: RefineKind = "none"
    refine_iterations: Annotated[StrictInt, Field(ge=1, le=100)] = 5
    huber_scale: PosFloat | None = None  # None: HUBER_K × sensors.range.noise_std
    avt: AVTConfig = AVTConfig()
    moving: MovingConfig = MovingConfig()
    kf: KFConfig = KFConfig()
    ekf: EKFConfig = EKFConfig()

    @model_validator(mode="after")
    def _refine_range_level(self) -> EstimatorConfig:
        if self.refine != "none" and self.kind in ("ekf", "cooperative"):
            raise ValueError(
                f"refine: refines the multilateration of range-level estimators (raw, avt, "
                f"mean, median, kf); kind {self.kind!r} does not multilaterate"
            )
        return self


#: A scenario name: it names the default run directory, so no path separators, no leading dot.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


class ScenarioConfig(_Model):
    """The whole scenario file. Sections mirror the parameter dataclasses."""

    name: str

    @field_validator("name")
    @classmethod
    def _name_is_a_file_name(cls, value: str) -> str:
        if not NAME_PATTERN.fullmatch(value):
            raise ValueError(
                "must be 1 to 100 letters, digits, '.', '_' or '-', starting with a letter or "
                "digit (it names the run directory)"
            )
        return value

    description: str = ""
    simulation: SimulationConfig = SimulationConfig()
    robots: RobotsConfig = RobotsConfig()
    flocking: FlockingConfig = FlockingConfig()
    obstacles: ObstaclesConfig = ObstaclesConfig()
    reference: ReferenceConfig
    sensors: SensorsConfig = SensorsConfig()
    estimator: EstimatorConfig = EstimatorConfig()

    @model_validator(mode="after")
    def _cross(self) -> ScenarioConfig:
        n = self.robots.count
        sim = self.simulation
        if sim.dt > sim.duration:
            raise ValueError(f"simulation.dt: must be <= simulation.duration ({sim.duration})")
        if sim.record_dt < sim.dt:
            raise ValueError(f"simulation.record_dt: must be >= simulation.dt ({sim.dt})")
        if sim.duration / sim.dt > MAX_STEPS:
            raise ValueError(
                f"simulation.dt: duration / dt = {sim.duration / sim.dt:.3g} steps, "
                f"more than {MAX_STEPS:.0e}"
            )
        reset_after = self.estimator.reset_after
        if reset_after < sim.dt:
            raise ValueError(
                f"estimator.reset_after: must be >= simulation.dt ({sim.dt}), or every "
                f"reading would restart its tracker (got {reset_after})"
            )
        gps = self.sensors.gps
        for key, ids in (("never", gps.never), ("lost_at", list(gps.lost_at))):
            for i in ids:
                if not 1 <= i <= n:
                    raise ValueError(
                        f"sensors.gps.{key}: robot id {i} does not exist (ids are 1..{n})"
                    )
        both = set(gps.never) & set(gps.lost_at)
        if both:
            raise ValueError(f"sensors.gps.lost_at: robot {min(both)} is also in 'never'")
        init = self.robots.initial
        if init.kind == "given":
            if len(init.positions) != n:
                raise ValueError(
                    f"robots.initial.positions: need {n} positions (robots.count), "
                    f"got {len(init.positions)}"
                )
            if init.headings and len(init.headings) != n:
                raise ValueError(
                    f"robots.initial.headings: need {n} headings or none, got {len(init.headings)}"
                )
        return self


# ---------------------------------------------------------------- errors as one line


def _format_error(err: ValidationError) -> str:
    e = err.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-after"))
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        return f"{loc}: unknown key (not a scenario parameter; see `avtflock show`)"
    if e["type"] == "missing":
        return f"{loc}: required key is missing"
    # Cross-field messages already start with their key; prefix the section they came from.
    if msg.split(":")[0].replace("_", "").replace(".", "").isalnum() and ":" in msg:
        return f"{loc + '.' if loc else ''}{msg}"
    got = e.get("input")
    shown = "" if isinstance(got, dict | list) else f" (got {got!r})"
    return f"{loc}: {msg}{shown}"


# ---------------------------------------------------------------- overrides


def parse_value(text: str) -> Any:
    """Parse an override value as a TOML value (``3``, ``0.5``, ``true``, ``[6]``, ``"rk4"``).

    Bare words that are not TOML (``rk4``, ``unit``) are taken as strings.
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Copy of ``data`` with each ``dotted.key: value`` set (list items by 0-based index)."""
    out = copy.deepcopy(data)
    for key, value in overrides.items():
        parts = key.split(".")
        if not all(parts):
            raise ScenarioError(f"{key}: not a dotted key like flocking.pi.kp_alpha")
        node: Any = out
        for depth, part in enumerate(parts[:-1]):
            where = ".".join(parts[: depth + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ScenarioError(f"{where}: no list item {part} (0..{len(node) - 1})")
                node = node[int(part)]
            elif isinstance(node, dict):
                node = node.setdefault(part, {})
            else:
                raise ScenarioError(f"{where}: is a value, not a section")
        last = parts[-1]
        if isinstance(node, list):
            if not last.isdigit() or int(last) >= len(node):
                raise ScenarioError(f"{key}: no list item {last} (0..{len(node) - 1})")
            node[int(last)] = value
        elif isinstance(node, dict):
            if isinstance(value, dict) and isinstance(node.get(last), dict) and _is_section(parts):
                # --set 'simulation={duration=10}' sets duration and keeps the other keys
                _merge(node[last], value, parts)
            else:
                node[last] = value
        else:
            raise ScenarioError(f"{'.'.join(parts[:-1])}: is a value, not a section")
    return out


def _is_section(parts: list[str]) -> bool:
    """Whether the dotted key names a section of the scenario (a table of keys such as
    ``simulation``), not a parameter whose value is a table (``sensors.gps.lost_at``)."""
    model: Any = ScenarioConfig
    for part in parts:
        field = getattr(model, "model_fields", {}).get(part)
        if field is None:
            return False
        model = field.annotation
    return isinstance(model, type) and issubclass(model, BaseModel)


def _merge(into: dict[str, Any], table: Mapping[str, Any], parts: list[str]) -> None:
    """Set each key of ``table`` in the section ``into``, merging its sub-sections instead of
    replacing them (parameters whose values are tables are replaced)."""
    for k, v in table.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict) and _is_section([*parts, k]):
            _merge(into[k], v, [*parts, k])
        else:
            into[k] = copy.deepcopy(v)


# ---------------------------------------------------------------- registry and loading


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names → their one-line descriptions."""
    out = {}
    for entry in sorted(resources.files("avtflock.scenarios").iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name.removesuffix(".toml")] = data.get("description", "").split("\n")[0]
    return out


def read_text_file(
    path: str | Path, error: type[InputError] = InputError, *, where: str | None = None
) -> str:
    """The text of a UTF-8 file, or ``error`` with one line naming the file and what is wrong
    (a directory, unreadable, not UTF-8 text). ``where``: how to name the file (default: its
    path as given)."""
    name = where if where is not None else str(path)
    p = Path(path)
    if p.is_dir():
        raise error(f"{name}: is a directory, not a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise error(f"{name}: cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        byte = data[exc.start]
        raise error(
            f"{name}: not a UTF-8 text file (byte 0x{byte:02x} at position {exc.start})"
        ) from None
    if "\x00" in text:
        raise error(f"{name}: not a text file (NUL byte at position {text.index(chr(0))})")
    return text


def parse_toml(text: str, error: type[InputError] = InputError, *, where: str) -> dict[str, Any]:
    """``tomllib.loads(text)``, or ``error`` with one line: ``WHERE: not valid TOML (line L,
    column C: what)``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.fullmatch(r"(.*) \(at line (\d+), column (\d+)\)", msg, flags=re.S)
        if m:
            msg = f"line {m[2]}, column {m[3]}: {m[1][:1].lower()}{m[1][1:]}"
        elif msg.endswith(" (at end of document)"):
            what = msg.removesuffix(" (at end of document)")
            msg = f"at the end of the file: {what[:1].lower()}{what[1:]}"
        raise error(f"{where}: not valid TOML ({msg})") from None
    except RecursionError:
        raise error(f"{where}: not valid TOML (nested too deeply)") from None


def read_toml_file(
    path: str | Path, error: type[InputError] = InputError, *, where: str | None = None
) -> tuple[str, dict[str, Any]]:
    """The text of a TOML file and its parsed content; ``error`` with one line otherwise."""
    name = where if where is not None else str(path)
    text = read_text_file(path, error, where=name)
    return text, parse_toml(text, error, where=name)


def _read_source(name_or_path: str | Path) -> dict[str, Any]:
    name = str(name_or_path)
    path = Path(name)
    if name in builtin_scenarios():
        text = resources.files("avtflock.scenarios").joinpath(f"{name}.toml").read_text()
        return parse_toml(text, ScenarioError, where=name)
    if path.is_dir():
        raise ScenarioError(f"scenario: {name!r} is a directory, not a scenario file")
    if not path.is_file():
        known = ", ".join(builtin_scenarios())
        raise ScenarioError(f"scenario: {name!r} is neither a built-in ({known}) nor a file")
    return read_toml_file(path, ScenarioError, where=name)[1]


def validate_config(data: Mapping[str, Any]) -> ScenarioConfig:
    """Validate a scenario mapping; raise :class:`ScenarioError` with a one-line message."""
    try:
        cfg = ScenarioConfig.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(_format_error(exc)) from None
    _warn_doubtful(cfg)
    return cfg


def _warn(message: str) -> None:
    warnings.warn(message, ScenarioWarning, stacklevel=4)


def _inside_circle(
    point: Point, circles: list[CircleObstacleConfig]
) -> CircleObstacleConfig | None:
    for c in circles:
        if math.dist(point, c.center) < c.radius:
            return c
    return None


def _start_area_obstacles(cfg: ScenarioConfig) -> list[int]:
    """1-based ids of the circle obstacles that given initial positions lie inside (random
    and lattice placement skip the obstacles by themselves)."""
    init = cfg.robots.initial
    if init.kind != "given":
        return []
    circles = cfg.obstacles.circles
    return sorted(
        {
            i + 1
            for p in init.positions
            for i, c in enumerate(circles)
            if math.dist(p, c.center) < c.radius
        }
    )


def _warn_doubtful(cfg: ScenarioConfig) -> None:
    sim = cfg.simulation
    steps = sim.record_dt / sim.dt
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        every = max(1, round(steps))
        _warn(
            f"simulation.record_dt = {sim.record_dt} s is not a multiple of simulation.dt = "
            f"{sim.dt} s: samples are recorded every {every} steps ({every * sim.dt:g} s)"
        )
    gps = cfg.sensors.gps
    repeated = sorted({i for i in gps.never if gps.never.count(i) > 1})
    if repeated:
        _warn(f"sensors.gps.never: robot ids listed twice: {repeated} (each robot counts once)")
    hit = _start_area_obstacles(cfg)
    if hit:
        _warn(
            f"obstacles.circles: obstacle{'s' * (len(hit) > 1)} {', '.join(map(str, hit))} "
            f"(1-based) contain{'s' * (len(hit) == 1)} some of robots.initial.positions: "
            "those robots start inside an obstacle"
        )
    last = cfg.reference.segments[-1]
    goal = last.position if isinstance(last, PointSegmentConfig) else None
    if isinstance(last, WaypointSegmentConfig):
        goal = last.points[-1]
    inside = _inside_circle(goal, cfg.obstacles.circles) if goal is not None else None
    if inside is not None:
        _warn(
            f"reference.segments: the final reference point {tuple(goal)} lies inside the "
            f"obstacle at {tuple(inside.center)} (radius {inside.radius} m): the flock cannot "
            "reach it"
        )
    if sim.settle_time >= sim.duration:
        warnings.warn(
            f"simulation.settle_time = {sim.settle_time} s is not below simulation.duration = "
            f"{sim.duration} s: the after-settling metrics (min distance, lattice deviation, "
            "connectivity) will be empty",
            ScenarioWarning,
            stacklevel=3,
        )
    avt, noise = cfg.estimator.avt, cfg.sensors.range.noise_std
    if cfg.estimator.kind == "avt" and noise > 0 and avt.delta_min > 0.2 * noise:
        warnings.warn(
            f"estimator.avt.delta_min = {avt.delta_min} m is not well below "
            f"sensors.range.noise_std = {noise} m: the sign-based AVT can then be worse than "
            "the raw ranges (keep delta_min <= 0.2 x noise_std)",
            ScenarioWarning,
            stacklevel=3,
        )


#: Default Huber scale in units of the range noise σ (95 % efficiency under Gaussian noise),
#: and its floor (m) for a noise-free sensor.
HUBER_K = 1.345
MIN_HUBER_SCALE = 1e-3
#: Floor of a filter's measurement variance when the sensor is noise-free (m²): a Kalman gain
#: needs R > 0.
MIN_MEASUREMENT_VARIANCE = 1e-6


def _variance(given: float | None, sensor: float) -> float:
    """A filter's measurement variance: the one given, else the sensor's (floored)."""
    return given if given is not None else max(sensor, MIN_MEASUREMENT_VARIANCE)


def _default(given: float | None, fallback: float) -> float:
    return given if given is not None else fallback


def config_to_dict(cfg: ScenarioConfig) -> dict[str, Any]:
    """Every key of a validated scenario, as TOML-ready plain data.

    Keys left unset (``None``: "derive from the sensor model", e.g. a filter's measurement
    variance) are omitted — TOML has no null, and reading the text back derives them again.
    """

    def clean(x: Any) -> Any:
        if isinstance(x, dict):
            return {str(k): clean(v) for k, v in x.items() if v is not None}
        if isinstance(x, list | tuple):
            return [clean(v) for v in x]
        return x

    return clean(cfg.model_dump(mode="python"))


#: What an unset (None) key derives from, for the comments of :func:`to_toml`.
DERIVED_KEYS = {
    "estimator.kf.measurement_variance": "sensors.range.noise_std²",
    "estimator.ekf.measurement_variance": "sensors.range.noise_std² + sensors.gps.noise_std²",
    "estimator.ekf.odometry_v_std": "sensors.odometry.v_noise_std",
    "estimator.ekf.odometry_omega_std": "sensors.odometry.omega_noise_std",
    "estimator.huber_scale": f"{HUBER_K} × sensors.range.noise_std",
}


def _unset_keys(data: Any, prefix: str = "") -> list[str]:
    if not isinstance(data, dict):
        return []
    out = []
    for k, v in data.items():
        key = f"{prefix}{k}"
        out += [key] if v is None else _unset_keys(v, key + ".")
    return out


def to_toml(cfg: ScenarioConfig) -> str:
    """The full scenario as TOML text (every key, defaults included; keys left unset appear
    as a comment under their table saying what they derive from)."""
    text = tomli_w.dumps(config_to_dict(cfg))
    for key in reversed(_unset_keys(cfg.model_dump(mode="python"))):  # keep their order
        table, _, name = key.rpartition(".")
        rule = DERIVED_KEYS.get(key, "derived from the sensors")
        comment = f"# {name}: unset, = {rule} (set it to override)\n"
        header = f"[{table}]\n"
        if header in text:
            text = text.replace(header, header + comment, 1)
    return text


def load_config(
    name_or_path: str | Path, overrides: Mapping[str, Any] | None = None
) -> ScenarioConfig:
    """Read a built-in name or a TOML file, apply ``dotted.key: value`` overrides, validate."""
    data = _read_source(name_or_path)
    if overrides:
        data = apply_overrides(data, overrides)
    return validate_config(data)


def _leaves(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping):
            out.update(_leaves(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def changed_keys(scenario: Scenario) -> dict[str, Any]:
    """The keys in which a scenario differs from the built-in of the same name, as
    ``{"dotted.key": value}`` (the ``--set`` overrides that would make it); empty when it is
    not named after a built-in or its source is unknown. For figure titles and reports."""
    if not scenario.source or scenario.name not in builtin_scenarios():
        return {}
    try:
        mine = _leaves(tomllib.loads(scenario.source))
        base = _leaves(config_to_dict(load_config(scenario.name)))
    except (tomllib.TOMLDecodeError, ScenarioError):
        return {}
    return {k: v for k, v in mine.items() if k != "description" and base.get(k) != v}


def describe_changes(changes: Mapping[str, Any], limit: int = 4) -> str:
    """``key=value, …`` of at most ``limit`` changed keys (then "+k more")."""
    items = [f"{k}={json.dumps(v, default=str)}" for k, v in changes.items()]
    more = f" +{len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


def load_scenario(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load a scenario ready for :func:`avtflock.simulate`.

    Parameters
    ----------
    name_or_path : str or Path
        A built-in name (``avtflock scenarios`` lists them) or a TOML file.
    overrides : mapping, optional
        ``{"dotted.key": value}``, keys exactly as in the TOML file, e.g.
        ``{"estimator.kind": "raw", "sensors.range.noise_std": 0.1}``. String values are parsed
        as TOML values when they look like one.

    Raises
    ------
    ScenarioError
        One line naming the offending key and what is allowed.
    """
    parsed = {k: parse_value(v) if isinstance(v, str) else v for k, v in (overrides or {}).items()}
    return build_scenario(load_config(name_or_path, parsed))


def _as_scenario_error(func):
    """Parameter classes validate too; surface their ValueErrors as one-line ScenarioErrors."""

    def wrapper(cfg: ScenarioConfig) -> Scenario:
        try:
            return func(cfg)
        except ScenarioError:
            raise
        except ValueError as exc:
            raise ScenarioError(f"{cfg.name}: {exc}") from None

    wrapper.__doc__ = func.__doc__
    wrapper.__name__ = func.__name__
    return wrapper


@_as_scenario_error
def build_scenario(cfg: ScenarioConfig) -> Scenario:
    """Turn a validated config into the frozen :class:`Scenario` the engine runs."""
    n = cfg.robots.count
    sim = cfg.simulation
    fl = cfg.flocking
    init = cfg.robots.initial
    segments = []
    for s in cfg.reference.segments:
        if isinstance(s, CircleSegmentConfig):
            segments.append(CircleSegment(s.start, s.center, s.radius, s.period, s.phase))
        elif isinstance(s, PointSegmentConfig):
            segments.append(PointSegment(s.start, s.position))
        else:
            segments.append(WaypointSegment(s.start, tuple(s.points), s.speed))
    obstacles = Obstacles(
        circle_centers=np.array([c.center for c in cfg.obstacles.circles]).reshape(-1, 2),
        circle_radii=np.array([c.radius for c in cfg.obstacles.circles]),
        wall_starts=np.array([w.start for w in cfg.obstacles.walls]).reshape(-1, 2),
        wall_ends=np.array([w.end for w in cfg.obstacles.walls]).reshape(-1, 2),
    )
    gps = cfg.sensors.gps
    est = cfg.estimator
    noise_var = cfg.sensors.range.noise_std**2
    odo = cfg.sensors.odometry
    return Scenario(
        name=cfg.name,
        description=cfg.description,
        n_robots=n,
        duration=sim.duration,
        dt=sim.dt,
        record_every=max(1, int(round(sim.record_dt / sim.dt))),
        settle_time=sim.settle_time,
        initial=InitialConditions(
            kind=init.kind,
            x_range=init.x_range,
            y_range=init.y_range,
            min_spacing=init.min_spacing,
            spacing=init.spacing,
            center=init.center,
            jitter=init.jitter,
            positions=np.array(init.positions, dtype=float).reshape(-1, 2),
            headings=np.array(init.headings, dtype=float),
        ),
        unicycle=UnicycleParams(
            offset=cfg.robots.offset,
            omega_max=cfg.robots.omega_max,
            speed_max=cfg.robots.speed_max,
            integrator=cfg.robots.integrator,
        ),
        flocking=FlockingParams(
            a=fl.a,
            b=fl.b,
            epsilon=fl.epsilon,
            h=fl.h,
            d=fl.d,
            r=fl.r,
            d_obstacle=fl.d_obstacle,
            r_obstacle=fl.r_obstacle,
            controller=fl.controller,
            pi=PIGains(**fl.pi.model_dump()),
            olfati_saber=OlfatiSaberGains(**fl.olfati_saber.model_dump()),
        ),
        obstacles=obstacles,
        reference=Reference(tuple(segments)),
        range_sensor=RangeSensorParams(**cfg.sensors.range.model_dump()),
        gps=GPSParams(noise_std=gps.noise_std),
        gps_events=RandomGPSEvents(
            denied_fraction=gps.denied_fraction,
            loss_fraction=gps.loss_fraction,
            loss_window=gps.loss_window,
        ),
        gps_schedule=GPSSchedule.from_events(
            n, never=[i - 1 for i in gps.never], lost_at={i - 1: t for i, t in gps.lost_at.items()}
        ),
        odometry=OdometryParams(v_noise_std=odo.v_noise_std, omega_noise_std=odo.omega_noise_std),
        estimator=EstimatorParams(
            kind=est.kind,
            max_condition=est.max_condition,
            reset_after=est.reset_after,
            refine=est.refine,
            refine_iterations=est.refine_iterations,
            huber_scale=_default(
                est.huber_scale, max(HUBER_K * cfg.sensors.range.noise_std, MIN_HUBER_SCALE)
            ),
            **est.avt.model_dump(),
            window=est.moving.window,
            kf_process_noise=est.kf.process_noise,
            kf_measurement_variance=_variance(est.kf.measurement_variance, noise_var),
            kf_initial_rate_std=est.kf.initial_rate_std,
            ekf_initial_std=est.ekf.initial_std,
            ekf_process_noise=est.ekf.process_noise,
            ekf_measurement_variance=_variance(
                est.ekf.measurement_variance, noise_var + cfg.sensors.gps.noise_std**2
            ),
            odometry_v_std=_default(est.ekf.odometry_v_std, odo.v_noise_std),
            odometry_omega_std=_default(est.ekf.odometry_omega_std, odo.omega_noise_std),
        ),
        source=to_toml(cfg),
    )
