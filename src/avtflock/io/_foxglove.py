"""The Foxglove messages of a run — JSON schemas, topics and the per-sample message builders —
written once for the MCAP export (:func:`avtflock.io.export.export_mcap`) and the live view
(:mod:`avtflock.io.live`). Topics and schemas: :mod:`avtflock.io.export`'s docstring."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.sim.results import MODE_DEAD_RECKONING, MODE_GPS, MODE_MULTILATERATION

FRAME_ID = "world"
MODE_NAMES = {
    MODE_GPS: "gps",
    MODE_MULTILATERATION: "multilateration",
    MODE_DEAD_RECKONING: "dead_reckoning",
}

# --- MCAP ----------------------------------------------------------------------------------

_NUMBER = {"type": "number"}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_VECTOR3 = {"type": "object", "properties": {k: _NUMBER for k in "xyz"}}
_QUATERNION = {"type": "object", "properties": {k: _NUMBER for k in "xyzw"}}
_POSE = {
    "type": "object",
    "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
}
_COLOR = {"type": "object", "properties": {k: _NUMBER for k in "rgba"}}

SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame",
        "description": "A timestamped pose in a named coordinate frame",
        "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    },
    "avtflock.Ranges": {
        "title": "avtflock.Ranges",
        "description": "Ranges one GPS-denied robot measured to GPS anchors at one sample, m",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "robot": {"type": "integer", "description": "paper robot id (1-based)"},
            "readings": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "anchor": {"type": "integer", "description": "anchor robot id"},
                        "measured": {"type": ["number", "null"], "description": "raw range"},
                        "filtered": {
                            "type": ["number", "null"],
                            "description": "after the estimator (AVT value or raw)",
                        },
                    },
                },
            },
        },
    },
    "avtflock.GpsState": {
        "title": "avtflock.GpsState",
        "description": "Whether a robot has GPS, and how it obtains its position",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "robot": {"type": "integer", "description": "paper robot id (1-based)"},
            "available": {"type": "boolean"},
            "mode": {"type": "string", "enum": list(MODE_NAMES.values())},
        },
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate",
        "description": "Obstacles (cylinders, walls as cubes) and the reference path (line)",
        "type": "object",
        "properties": {
            "deletions": {"type": "array", "items": {"type": "object"}},
            "entities": {
                "type": "array",
                "items": {
                    "type": "object",
                    "properties": {
                        "timestamp": _TIME,
                        "frame_id": {"type": "string"},
                        "id": {"type": "string"},
                        "lifetime": _TIME,
                        "frame_locked": {"type": "boolean"},
                        "metadata": {"type": "array", "items": {"type": "object"}},
                        "cubes": {"type": "array", "items": {"type": "object"}},
                        "cylinders": {"type": "array", "items": {"type": "object"}},
                        "lines": {"type": "array", "items": {"type": "object"}},
                    },
                },
            },
        },
    },
}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("avtflock")
    except PackageNotFoundError:
        return "(source tree)"


# --- Foxglove messages: one definition for the MCAP file and the live view ------------------

#: Message and schema encodings of every topic.
MESSAGE_ENCODING, SCHEMA_ENCODING = "json", "jsonschema"
REFERENCE_TOPIC, SCENE_TOPIC = "/reference", "/scene"
#: The topics that are not per robot and their schemas.
WORLD_TOPICS = {REFERENCE_TOPIC: "foxglove.PoseInFrame", SCENE_TOPIC: "foxglove.SceneUpdate"}
#: The per-robot topics ``/robot_<id>/<kind>`` and their schemas, in the order their messages
#: are written at a sample (after ``/reference``).
ROBOT_KINDS = {
    "pose": "foxglove.PoseInFrame",
    "gps": "avtflock.GpsState",
    "estimate": "foxglove.PoseInFrame",
    "ranges": "avtflock.Ranges",
}


def robot_topic(robot: int, kind: str) -> str:
    """The topic of a robot's ``kind`` of message (a key of :data:`ROBOT_KINDS`); robot ids
    are 1-based (the paper's)."""
    return f"/robot_{robot}/{kind}"


def topic_schema(topic: str) -> str:
    """The schema name (a key of :data:`SCHEMAS`) of one of the topics."""
    return WORLD_TOPICS.get(topic) or ROBOT_KINDS[topic.rsplit("/", 1)[1]]


def schema_data(name: str) -> bytes:
    """The JSON schema ``name`` as written into the MCAP file and advertised live."""
    return json.dumps(SCHEMAS[name]).encode()


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _quaternion(theta: float) -> dict[str, float]:
    """Rotation by ``theta`` about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def _pose_msg(ns: int, x: float, y: float, theta: float) -> bytes:
    return json.dumps(
        {
            "timestamp": _stamp(ns),
            "frame_id": FRAME_ID,
            "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quaternion(theta)},
        },
        separators=(",", ":"),
    ).encode()


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def scene_msg(obstacles: Any, q_ref: NDArray[np.float64], ns: int) -> bytes:
    """The ``/scene`` message (at ``ns``): the ``obstacles`` (a scenario's) and the reference
    path ``q_ref`` (T, 2) of the whole run, at most 2 000 of its points."""
    obs = obstacles
    grey = {"r": 0.6, "g": 0.6, "b": 0.6, "a": 1.0}
    identity = _quaternion(0.0)
    cylinders = [
        {
            "pose": {
                "position": {"x": float(c[0]), "y": float(c[1]), "z": 0.25},
                "orientation": identity,
            },
            "size": {"x": 2 * float(r), "y": 2 * float(r), "z": 0.5},
            "bottom_scale": 1.0,
            "top_scale": 1.0,
            "color": grey,
        }
        for c, r in zip(obs.circle_centers, obs.circle_radii, strict=True)
    ]
    cubes = []
    for s, e in zip(obs.wall_starts, obs.wall_ends, strict=True):
        mid, d = (s + e) / 2, e - s
        cubes.append(
            {
                "pose": {
                    "position": {"x": float(mid[0]), "y": float(mid[1]), "z": 0.25},
                    "orientation": _quaternion(math.atan2(float(d[1]), float(d[0]))),
                },
                "size": {"x": float(np.hypot(*d)), "y": 0.05, "z": 0.5},
                "color": grey,
            }
        )
    step = max(1, math.ceil(len(q_ref) / 2000))
    path = q_ref[::step]
    lines = [
        {
            "type": 0,  # LINE_STRIP
            "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": identity},
            "thickness": 0.02,
            "scale_invariant": False,
            "points": [{"x": float(p[0]), "y": float(p[1]), "z": 0.0} for p in path],
            "color": {"r": 0.2, "g": 0.2, "b": 0.2, "a": 0.8},
            "colors": [],
            "indices": [],
        }
    ]
    entity = {
        "timestamp": _stamp(ns),
        "frame_id": FRAME_ID,
        "id": "arena",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": True,
        "metadata": [],
        "arrows": [],
        "cubes": cubes,
        "spheres": [],
        "cylinders": cylinders,
        "lines": lines,
        "triangles": [],
        "texts": [],
        "models": [],
    }
    return json.dumps({"deletions": [], "entities": [entity]}, separators=(",", ":")).encode()


class SampleMessages:
    """The messages of samples ``start … stop − 1`` of a run's series: what the MCAP file
    holds and the live view publishes (one definition for both).

    ``series`` maps the names of :data:`~avtflock.sim.results.SERIES_KEYS` to arrays (a
    :meth:`SimulationResult.series` or the buffers of a running
    :class:`~avtflock.sim.engine.Simulation`, whose rows below ``stop`` are written). A
    sample is addressed by ``j``, its index within the slice (sample ``start + j``), and a
    robot by its 0-based index ``i``. Rows are converted to Python floats once per slice and
    per array, at the first message that needs them.
    """

    def __init__(
        self, series: Mapping[str, NDArray[Any]], start: int = 0, stop: int | None = None
    ) -> None:
        self.start = start
        self.stop = int(series["t"].shape[0]) if stop is None else stop
        self._series = series
        #: Log time of each sample of the slice: round(t · 10⁹) ns.
        self.ns = [_ns(t) for t in series["t"][start : self.stop].tolist()]
        self._lists: dict[str, list[Any]] = {}
        self._has: NDArray[np.bool_] | None = None
        #: kind (a key of :data:`ROBOT_KINDS`) → ``build(j, i)``: the message, or None where
        #: the robot has none at that sample.
        self.build: dict[str, Callable[[int, int], bytes | None]] = {
            "pose": self.pose,
            "gps": self.gps,
            "estimate": self.estimate,
            "ranges": self.ranges,
        }

    def _rows(self, key: str) -> list[Any]:
        rows = self._lists.get(key)
        if rows is None:
            rows = self._lists[key] = self._series[key][self.start : self.stop].tolist()
        return rows

    def reference(self, j: int) -> bytes:
        """``/reference``: q_d, heading 0."""
        x, y = self._rows("q_ref")[j]
        return _pose_msg(self.ns[j], x, y, 0.0)

    def pose(self, j: int, i: int) -> bytes:
        """``/robot_<id>/pose``: the true pose."""
        x, y = self._rows("q_true")[j][i]
        return _pose_msg(self.ns[j], x, y, self._rows("theta")[j][i])

    def gps(self, j: int, i: int) -> bytes:
        """``/robot_<id>/gps``: GPS available and the estimator mode."""
        mode = self._rows("mode")[j][i]
        return json.dumps(
            {
                "timestamp": _stamp(self.ns[j]),
                "robot": i + 1,
                "available": self._rows("gps")[j][i],
                "mode": MODE_NAMES.get(mode, str(mode)),
            },
            separators=(",", ":"),
        ).encode()

    def estimate(self, j: int, i: int) -> bytes | None:
        """``/robot_<id>/estimate``: q_belief with the true heading, at samples without GPS."""
        if self._rows("gps")[j][i]:
            return None
        x, y = self._rows("q_belief")[j][i]
        return _pose_msg(self.ns[j], x, y, self._rows("theta")[j][i])

    def has_ranges(self) -> NDArray[np.bool_]:
        """(stop − start, N, N or 0): where a robot measured (or filtered) a range."""
        if self._has is None:
            sl = slice(self.start, self.stop)
            meas, filt = self._series["range_measured"][sl], self._series["range_filtered"][sl]
            self._has = np.isfinite(meas) | np.isfinite(filt)
        return self._has

    def ranges(self, j: int, i: int) -> bytes | None:
        """``/robot_<id>/ranges``: the robot's readings, at samples where it has any."""
        anchors = np.flatnonzero(self.has_ranges()[j, i])
        if not anchors.size:
            return None
        k = self.start + j
        meas, filt = self._series["range_measured"], self._series["range_filtered"]
        readings = [
            {
                "anchor": int(a) + 1,
                "measured": _finite(float(meas[k, i, a])),
                "filtered": _finite(float(filt[k, i, a])),
            }
            for a in anchors
        ]
        msg = {"timestamp": _stamp(self.ns[j]), "robot": i + 1, "readings": readings}
        return json.dumps(msg).encode()
