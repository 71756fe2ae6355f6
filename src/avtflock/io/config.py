"""Scenario files: TOML in and out, validation of user input, the built-in scenarios.

This is the edge where user input enters. A scenario file is the tree of
:class:`~avtflock.sim.scenario.Scenario`: pydantic validates the parsed TOML against those
dataclasses, once, at load (each parameter is one field holding its default and limits;
unknown keys are errors). This module adds only what is about the input itself: checks
across keys (``d < r``, robot ids that exist, …), warnings about doubtful settings, the values
derived from other keys when a key is left unset, and error messages of one line naming the
key. One name per parameter, from TOML key to ``--set`` override
(``--set flocking.pi.kp_alpha=3``) to sweep key to attribute (``scenario.flocking.pi.kp_alpha``).
Robot ids are the paper's, 1-based.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import re
import tomllib
import typing
import warnings
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import TypeAdapter, ValidationError

from avtflock.errors import InputError
from avtflock.estimation import registry
from avtflock.estimation.registry import RANGE_LEVEL_KINDS
from avtflock.model.obstacles import Circle
from avtflock.model.reference import PointSegment, WaypointSegment
from avtflock.sim.scenario import Scenario

Point = tuple[float, float]

#: Most integration steps of a run (duration / dt).
MAX_STEPS = 1e9
#: A scenario name: it names the default run directory, so no path separators, no leading dot.
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


class ScenarioError(InputError):
    """A scenario file or override that is not valid; the message is one line naming the key."""


class ScenarioWarning(UserWarning):
    """A valid but doubtful setting (e.g. AVT precision not well below the range noise)."""


@functools.cache
def _adapter() -> TypeAdapter:
    return TypeAdapter(Scenario)


# ---------------------------------------------------------------- errors as one line

_UNKNOWN = ("extra_forbidden", "unexpected_keyword_argument")
_MISSING = ("missing", "missing_argument", "missing_keyword_only_argument")


def _key_of(e: Any) -> str:
    """The dotted key of a pydantic error, without the tags of validators and union members
    (``function-after[…]``, ``constrained-float``, ``literal['auto']``)."""
    return ".".join(str(p) for p in e["loc"] if not (isinstance(p, str) and ("-" in p or "[" in p)))


def _format_error(err: ValidationError) -> str:
    errors = err.errors(include_url=False)
    e = errors[0]
    loc = _key_of(e)
    msg = e["msg"].removeprefix("Value error, ").replace("Tuple should", "List should")
    union = [x for x in errors if _key_of(x) == loc]
    if len(union) > 1:  # a value of a union (a number or "auto"): what each member wanted
        msg = " or ".join(dict.fromkeys(x["msg"] for x in union))
    if e["type"] in _UNKNOWN:
        return f"{loc}: unknown key (not a scenario parameter; see `avtflock show`)"
    if e["type"] in _MISSING:
        return f"{loc}: required key is missing"
    if e["type"] == "dataclass_type":  # a value where a table of keys belongs
        msg = "Input should be a valid dictionary (a table of keys)"
    # The dataclasses' invariants (__post_init__) name their key first: prefix its section.
    if msg.split(":")[0].replace("_", "").replace(".", "").isalnum() and ":" in msg:
        return f"{loc + '.' if loc else ''}{msg}"
    got = e.get("input")
    shown = "" if isinstance(got, dict | list) else f" (got {got!r})"
    return f"{loc}: {msg}{shown}"


# ---------------------------------------------------------------- checks across keys


def _check_keys(sc: Scenario) -> str | None:
    """The first rule across keys that the scenario breaks, as its one-line message."""
    if not NAME_PATTERN.fullmatch(sc.name):
        return (
            "name: must be 1 to 100 letters, digits, '.', '_' or '-', starting with a letter or "
            f"digit (it names the run directory) (got {sc.name!r})"
        )
    init = sc.robots.initial
    for key in ("x_range", "y_range"):
        lo, hi = getattr(init, key)
        if not lo < hi:
            return f"robots.initial.{key}: need low < high (got [{lo}, {hi}])"
    fl = sc.flocking
    if fl.a > fl.b:
        return f"flocking.a: need 0 < a <= b (got a = {fl.a}, b = {fl.b})"
    if fl.d >= fl.r:
        return f"flocking.d: need 0 < d < r (got d = {fl.d}, r = {fl.r})"
    gps = sc.sensors.gps
    lo, hi = gps.loss_window
    if not 0 <= lo <= hi:
        return f"sensors.gps.loss_window: need 0 <= start <= end (got [{lo}, {hi}])"
    est = sc.estimator
    if not est.avt.auto and est.avt.delta_min >= est.avt.delta_max:
        return (
            "estimator.avt.delta_min: need delta_min < delta_max "
            f"(got {est.avt.delta_min} >= {est.avt.delta_max})"
        )
    if est.refine != "none" and est.kind not in RANGE_LEVEL_KINDS:
        return (
            "estimator.refine: refines the multilateration of range-level estimators "
            f"({', '.join(RANGE_LEVEL_KINDS)}); kind {est.kind!r} does not multilaterate"
        )
    return _check_run(sc)


def _check_run(sc: Scenario) -> str | None:
    n = sc.robots.count
    sim = sc.simulation
    if sim.dt > sim.duration:
        return f"simulation.dt: must be <= simulation.duration ({sim.duration})"
    if sim.record_dt < sim.dt:
        return f"simulation.record_dt: must be >= simulation.dt ({sim.dt})"
    if sim.duration / sim.dt > MAX_STEPS:
        return (
            f"simulation.dt: duration / dt = {sim.duration / sim.dt:.3g} steps, "
            f"more than {MAX_STEPS:.0e}"
        )
    reset_after = sc.estimator.reset_after
    if reset_after < sim.dt:
        return (
            f"estimator.reset_after: must be >= simulation.dt ({sim.dt}), or every "
            f"reading would restart its tracker (got {reset_after})"
        )
    gps = sc.sensors.gps
    for key, ids in (("never", gps.never), ("lost_at", list(gps.lost_at))):
        for i in ids:
            if not 1 <= i <= n:
                return f"sensors.gps.{key}: robot id {i} does not exist (ids are 1..{n})"
    both = set(gps.never) & set(gps.lost_at)
    if both:
        return f"sensors.gps.lost_at: robot {min(both)} is also in 'never'"
    init = sc.robots.initial
    if init.kind == "given":
        if len(init.positions) != n:
            return (
                f"robots.initial.positions: need {n} positions (robots.count), "
                f"got {len(init.positions)}"
            )
        if init.headings and len(init.headings) != n:
            return f"robots.initial.headings: need {n} headings or none, got {len(init.headings)}"
    return None


# ---------------------------------------------------------------- keys derived when unset

#: Default Huber scale in units of the range noise σ (95 % efficiency under Gaussian noise),
#: and its floor (m) for a noise-free sensor.
HUBER_K = 1.345
MIN_HUBER_SCALE = 1e-3
#: Floor of a filter's measurement variance when the sensor is noise-free (m²): a Kalman gain
#: needs R > 0.
MIN_MEASUREMENT_VARIANCE = 1e-6


def _range_variance(sc: Scenario) -> float:
    return max(sc.sensors.range.noise_std**2, MIN_MEASUREMENT_VARIANCE)


def _range_gps_variance(sc: Scenario) -> float:
    s = sc.sensors
    return max(s.range.noise_std**2 + s.gps.noise_std**2, MIN_MEASUREMENT_VARIANCE)


#: Keys that a scenario file may leave unset: what they then derive from (for the comments of
#: :func:`to_toml`) and how, from the validated scenario.
DERIVED_KEYS: dict[str, tuple[str, Callable[[Scenario], float]]] = {
    "estimator.huber_scale": (
        f"{HUBER_K} × sensors.range.noise_std",
        lambda sc: max(HUBER_K * sc.sensors.range.noise_std, MIN_HUBER_SCALE),
    ),
    "estimator.kf.measurement_variance": ("sensors.range.noise_std²", _range_variance),
    "safety.min_distance": (
        "0.5 × flocking.d",
        lambda sc: sc.safety.resolve_min_distance(sc.flocking.d),
    ),
    "safety.margin_max": ("no cap (inf)", lambda sc: math.inf),
    "estimator.avt.max_rate": (
        "2 × robots.speed_max (2 m/s if unbounded)",
        lambda sc: 2.0 * sc.robots.speed_max if math.isfinite(sc.robots.speed_max) else 2.0,
    ),
    "estimator.ekf.measurement_variance": (
        "sensors.range.noise_std² + sensors.gps.noise_std²",
        _range_gps_variance,
    ),
    "estimator.pose_ekf.measurement_variance": (
        "sensors.range.noise_std² + sensors.gps.noise_std²",
        _range_gps_variance,
    ),
    "estimator.ekf.odometry_v_std": (
        "sensors.odometry.v_noise_std",
        lambda sc: sc.sensors.odometry.v_noise_std,
    ),
    "estimator.ekf.odometry_omega_std": (
        "sensors.odometry.omega_noise_std",
        lambda sc: sc.sensors.odometry.omega_noise_std,
    ),
}


def _given(data: Any, key: str) -> bool:
    """Whether the dotted key is set in the input (an object given whole sets all its keys)."""
    for part in key.split("."):
        if not isinstance(data, Mapping):
            return True
        if part not in data:
            return False
        data = data[part]
    return True


def _replaced(obj: Any, key: str, value: Any) -> Any:
    """``obj`` with the dotted key set to ``value`` (frozen dataclasses all the way down)."""
    head, _, rest = key.partition(".")
    inner = _replaced(getattr(obj, head), rest, value) if rest else value
    return dataclasses.replace(obj, **{head: inner})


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
    node: Any = Scenario
    for part in parts:
        hints = _field_types(node) if dataclasses.is_dataclass(node) else {}
        if part not in hints:
            return False
        node = hints[part]
    return isinstance(node, type) and dataclasses.is_dataclass(node)


@functools.cache
def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.name != "source"}


def _merge(into: dict[str, Any], table: Mapping[str, Any], parts: list[str]) -> None:
    """Set each key of ``table`` in the section ``into``, merging its sub-sections instead of
    replacing them (parameters whose values are tables are replaced)."""
    for k, v in table.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict) and _is_section([*parts, k]):
            _merge(into[k], v, [*parts, k])
        else:
            into[k] = copy.deepcopy(v)


# ---------------------------------------------------------------- built-ins and reading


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


def validate_config(data: Mapping[str, Any]) -> Scenario:
    """Validate a scenario mapping (a parsed scenario file) into the :class:`Scenario`, with
    the keys left unset derived (:data:`DERIVED_KEYS`) and ``source`` its full TOML text;
    raise :class:`ScenarioError` with a one-line message."""
    if isinstance(data, Mapping) and "source" in data:  # a field of the object, not a key
        raise ScenarioError("source: unknown key (not a scenario parameter; see `avtflock show`)")
    try:
        sc = _adapter().validate_python(data)
    except ValidationError as exc:
        raise ScenarioError(_format_error(exc)) from None
    problem = _check_keys(sc)
    if problem:
        raise ScenarioError(problem)
    _warn_doubtful(sc)
    unset = [key for key in _leaf_keys(_plain(sc)) if key in DERIVED_KEYS and not _given(data, key)]
    for key in unset:
        sc = _replaced(sc, key, DERIVED_KEYS[key][1](sc))
    return dataclasses.replace(sc, source=_toml_text(sc, unset))


def _warn(message: str) -> None:
    warnings.warn(message, ScenarioWarning, stacklevel=4)


def _inside_circle(point: Point, circles: tuple[Circle, ...]) -> Circle | None:
    for c in circles:
        if math.dist(point, c.center) < c.radius:
            return c
    return None


def _start_area_obstacles(sc: Scenario) -> list[int]:
    """1-based ids of the circle obstacles that given initial positions lie inside (random
    and lattice placement skip the obstacles by themselves)."""
    init = sc.robots.initial
    if init.kind != "given":
        return []
    circles = sc.obstacles.circles
    return sorted(
        {
            i + 1
            for p in init.positions
            for i, c in enumerate(circles)
            if math.dist(p, c.center) < c.radius
        }
    )


def _warn_doubtful(sc: Scenario) -> None:
    sim = sc.simulation
    steps = sim.record_dt / sim.dt
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        every = max(1, round(steps))
        _warn(
            f"simulation.record_dt = {sim.record_dt} s is not a multiple of simulation.dt = "
            f"{sim.dt} s: samples are recorded every {every} steps ({every * sim.dt:g} s)"
        )
    gps = sc.sensors.gps
    repeated = sorted({i for i in gps.never if gps.never.count(i) > 1})
    if repeated:
        _warn(f"sensors.gps.never: robot ids listed twice: {repeated} (each robot counts once)")
    hit = _start_area_obstacles(sc)
    if hit:
        _warn(
            f"obstacles.circles: obstacle{'s' * (len(hit) > 1)} {', '.join(map(str, hit))} "
            f"(1-based) contain{'s' * (len(hit) == 1)} some of robots.initial.positions: "
            "those robots start inside an obstacle"
        )
    last = sc.reference.segments[-1]
    goal = last.position if isinstance(last, PointSegment) else None
    if isinstance(last, WaypointSegment):
        goal = last.points[-1]
    inside = _inside_circle(goal, sc.obstacles.circles) if goal is not None else None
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
    avt, noise = sc.estimator.avt, sc.sensors.range.noise_std
    if sc.estimator.kind == "avt" and noise > 0 and avt.delta_min > 0.2 * noise:
        warnings.warn(
            f"estimator.avt.delta_min = {avt.delta_min} m is not well below "
            f"sensors.range.noise_std = {noise} m: the sign-based AVT can then be worse than "
            "the raw ranges (keep delta_min <= 0.2 x noise_std)",
            ScenarioWarning,
            stacklevel=3,
        )
    _warn_ranging_schedule(sc)


def _warn_ranging_schedule(sc: Scenario) -> None:
    """Ranging slower than the estimator expects: channels that restart, raw without ranges."""
    rng, dt, kind = sc.sensors.range, sc.simulation.dt, sc.estimator.kind
    robin = rng.schedule == "round-robin"
    level = registry.get(kind).level
    if robin and level == "raw":
        _warn(
            f'sensors.range.schedule = "round-robin" reads one partner per slot, but estimator.'
            f"kind = {kind!r} multilaterates one step's readings: robots dead-reckon throughout"
        )
    gap = max(dt, 1.0 / rng.rate_hz) * (rng.max_anchors if robin else 1)
    if level == "range" and gap >= sc.estimator.reset_after:
        _warn(
            f"sensors.range: a partner is read every {'up to ' * robin}{gap:g} s (rate_hz, "
            f"schedule), not less than estimator.reset_after = {sc.estimator.reset_after} s: "
            "range channels restart at every reading"
        )


# ---------------------------------------------------------------- scenarios out


def _plain(x: Any) -> Any:
    """A scenario (or any part of it) as TOML-ready plain data: tables, lists, numbers."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        out = {f.name: _plain(getattr(x, f.name)) for f in dataclasses.fields(x)}
        if isinstance(x, Scenario):
            del out["source"]
        return out
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def _leaf_keys(data: Mapping[str, Any], prefix: str = "") -> list[str]:
    out = []
    for k, v in data.items():
        key = f"{prefix}{k}"
        out += _leaf_keys(v, key + ".") if isinstance(v, Mapping) else [key]
    return out


def _without(data: dict[str, Any], key: str) -> None:
    head, _, rest = key.partition(".")
    if rest:
        _without(data[head], rest)
    else:
        del data[head]


def _unset_keys(sc: Scenario) -> list[str]:
    """The derived keys the scenario's source text leaves unset (none without a source)."""
    try:
        source = tomllib.loads(sc.source) if sc.source else None
    except tomllib.TOMLDecodeError:
        source = None
    if source is None:
        return []
    return [k for k in _leaf_keys(_plain(sc)) if k in DERIVED_KEYS and not _given(source, k)]


def _data(sc: Scenario, unset: list[str]) -> dict[str, Any]:
    data = _plain(sc)
    for key in unset:
        _without(data, key)
    return data


def config_to_dict(scenario: Scenario) -> dict[str, Any]:
    """Every key of a scenario, as TOML-ready plain data (what :func:`validate_config` takes
    back). Keys its file left unset (derived from the sensor model, e.g. a filter's measurement
    variance) are omitted — reading the data back derives them again."""
    return _data(scenario, _unset_keys(scenario))


def _toml_text(sc: Scenario, unset: list[str]) -> str:
    text = tomli_w.dumps(_data(sc, unset))
    for key in reversed(unset):  # keep their order
        table, _, name = key.rpartition(".")
        comment = f"# {name}: unset, = {DERIVED_KEYS[key][0]} (set it to override)\n"
        header = f"[{table}]\n"
        if header in text:
            text = text.replace(header, header + comment, 1)
    return text


def to_toml(scenario: Scenario) -> str:
    """The full scenario as TOML text (every key, defaults included; keys its file left unset
    appear as a comment under their table saying what they derive from)."""
    return _toml_text(scenario, _unset_keys(scenario))


def load_config(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read a built-in name or a TOML file, apply ``dotted.key: value`` overrides (values as
    they are), validate: the :class:`Scenario`."""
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
    return load_config(name_or_path, parsed)
