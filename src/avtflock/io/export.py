"""Export a run to tidy CSV files or to an MCAP file (for Foxglove and other robotics tools).

CSV (long format, one row per sample and robot; robots are the paper's 1-based ids; numbers
written with the shortest representation that reads back to the same float)::

    poses.csv      t, robot, x, y, theta, gps, mode     true pose, GPS (1/0), estimator mode
    beliefs.csv    t, robot, x, y                       what the robot believes (q_belief)
    ranges.csv     t, robot, anchor, measured, filtered only where robot measured a range
    commands.csv   t, robot, ux, uy, v, omega           command u_p and applied [v, ω]
    reference.csv  t, x, y                              reference q_d

``mode`` is ``gps``, ``multilateration`` or ``dead_reckoning``; an empty field in
``ranges.csv`` is a missing value. :func:`read_csv` reads a directory back into the arrays of
:class:`~avtflock.sim.results.SimulationResult` (the ``timeseries.npz`` keys).

MCAP: JSON messages described by JSON schemas (``jsonschema`` encoding), with log_time =
publish_time = round(t · 10⁹) ns, in time order. Topics (robot ids 1-based, valid ROS 2 names):

==========================  ==========================  ===========================================
topic                       schema                      messages
==========================  ==========================  ===========================================
``/robot_<id>/pose``        ``foxglove.PoseInFrame``    true pose, every sample
``/robot_<id>/estimate``    ``foxglove.PoseInFrame``    q_belief (heading: the true one) at every
                                                        sample without GPS; only robots that lack
                                                        GPS at some sample
``/robot_<id>/ranges``      ``avtflock.Ranges``         samples where it measured ≥ 1 range
``/robot_<id>/gps``         ``avtflock.GpsState``       GPS available and estimator mode, every
                                                        sample
``/reference``              ``foxglove.PoseInFrame``    q_d, every sample
``/scene``                  ``foxglove.SceneUpdate``    once at t0: obstacles, reference path
==========================  ==========================  ===========================================

Everything is in frame ``world`` (z = 0). The file also holds a metadata record ``avtflock``
(scenario name, seed, estimator, …), one ``metrics`` record and the scenario TOML as the
attachment ``scenario.toml``. The live view (:mod:`avtflock.io.live`) publishes the same
topics, schemas and messages: both are built here, by :class:`SampleMessages`,
:func:`scene_msg` and the tables :data:`ROBOT_KINDS`, :data:`WORLD_TOPICS`, :data:`SCHEMAS`.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from avtflock.errors import InputError
from avtflock.io._foxglove import (
    FRAME_ID,
    MESSAGE_ENCODING,
    MODE_NAMES,
    REFERENCE_TOPIC,
    ROBOT_KINDS,
    SCENE_TOPIC,
    SCHEMA_ENCODING,
    SCHEMAS,
    SampleMessages,
    _version,
    robot_topic,
    scene_msg,
    schema_data,
    topic_schema,
)
from avtflock.io.staging import atomic_file
from avtflock.sim.results import (
    SimulationResult,
)

CSV_FILES = ("poses.csv", "beliefs.csv", "ranges.csv", "commands.csv", "reference.csv")
MCAP_FILE = "run.mcap"


class ExportError(InputError):
    """An export that cannot be done or read back (one line)."""


# --- CSV -----------------------------------------------------------------------------------


def _write_rows(path: Path, header: Sequence[str], columns: Sequence[Iterable[Any]]) -> Path:
    """Write columns (equal-length iterables of Python scalars) via a temporary file."""
    with atomic_file(path, "w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(zip(*columns, strict=True))
    return path


def _floats(a: NDArray[Any]) -> list[float]:
    # Python's float repr (used by csv for floats) is the shortest string that round-trips.
    return np.asarray(a, dtype=np.float64).ravel().tolist()


def _optional(a: NDArray[np.float64]) -> list[float | str]:
    return ["" if not math.isfinite(x) else x for x in _floats(a)]


def export_csv(result: SimulationResult, out_dir: str | Path) -> list[Path]:
    """Write the CSV files of :data:`CSV_FILES` (columns in the module docstring) into ``out_dir``.

    Returns
    -------
    list of Path
        The files written, in the order of :data:`CSV_FILES`.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    n_t, n = result.gps.shape
    t_rows = np.repeat(result.t, n)  # (T·N,), time-major like the arrays
    robot_rows = np.tile(np.arange(1, n + 1), n_t)
    t_list, robot_list = _floats(t_rows), robot_rows.tolist()
    modes = [MODE_NAMES.get(int(m), str(int(m))) for m in result.mode.ravel().tolist()]
    paths = [
        _write_rows(
            out / "poses.csv",
            ("t", "robot", "x", "y", "theta", "gps", "mode"),
            (
                t_list,
                robot_list,
                _floats(result.q_true[..., 0]),
                _floats(result.q_true[..., 1]),
                _floats(result.theta),
                result.gps.astype(np.int8).ravel().tolist(),
                modes,
            ),
        ),
        _write_rows(
            out / "beliefs.csv",
            ("t", "robot", "x", "y"),
            (
                t_list,
                robot_list,
                _floats(result.q_belief[..., 0]),
                _floats(result.q_belief[..., 1]),
            ),
        ),
    ]
    has = np.isfinite(result.range_measured) | np.isfinite(result.range_filtered)
    k, i, j = np.nonzero(has)
    paths.append(
        _write_rows(
            out / "ranges.csv",
            ("t", "robot", "anchor", "measured", "filtered"),
            (
                _floats(result.t[k]),
                (i + 1).tolist(),
                (j + 1).tolist(),
                _optional(result.range_measured[k, i, j]),
                _optional(result.range_filtered[k, i, j]),
            ),
        )
    )
    paths.append(
        _write_rows(
            out / "commands.csv",
            ("t", "robot", "ux", "uy", "v", "omega"),
            (
                t_list,
                robot_list,
                _floats(result.command[..., 0]),
                _floats(result.command[..., 1]),
                _floats(result.inputs[..., 0]),
                _floats(result.inputs[..., 1]),
            ),
        )
    )
    paths.append(
        _write_rows(
            out / "reference.csv",
            ("t", "x", "y"),
            (_floats(result.t), _floats(result.q_ref[:, 0]), _floats(result.q_ref[:, 1])),
        )
    )
    return paths


def _read_table(path: Path, header: Sequence[str]) -> list[list[str]]:
    if not path.is_file():
        raise ExportError(f"{path}: missing (not an avtflock CSV export)")
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or tuple(rows[0]) != tuple(header):
        raise ExportError(f"{path}: expected columns {', '.join(header)}")
    return rows[1:]


def _column(rows: list[list[str]], k: int) -> NDArray[np.float64]:
    return np.array([float(r[k]) if r[k] != "" else np.nan for r in rows], dtype=np.float64)


def read_csv(csv_dir: str | Path) -> dict[str, np.ndarray]:
    """Read a directory written by :func:`export_csv` back into the run's arrays.

    Returns
    -------
    dict
        The ``timeseries.npz`` keys (``t``, ``q_true``, ``theta``, ``q_belief``, ``gps``,
        ``mode``, ``range_measured``, ``range_filtered``, ``command``, ``inputs``,
        ``q_ref``) with the shapes of :class:`~avtflock.sim.results.SimulationResult`.
    """
    d = Path(csv_dir)
    ref = _read_table(d / "reference.csv", ("t", "x", "y"))
    t = _column(ref, 0)
    n_t = t.size
    poses = _read_table(d / "poses.csv", ("t", "robot", "x", "y", "theta", "gps", "mode"))
    if n_t == 0 or len(poses) % n_t:
        raise ExportError(f"{d}: poses.csv has {len(poses)} rows for {n_t} samples")
    n = len(poses) // n_t
    codes = {name: code for code, name in MODE_NAMES.items()}

    def grid(col: NDArray[np.float64]) -> NDArray[np.float64]:
        return col.reshape(n_t, n)

    beliefs = _read_table(d / "beliefs.csv", ("t", "robot", "x", "y"))
    commands = _read_table(d / "commands.csv", ("t", "robot", "ux", "uy", "v", "omega"))
    ranges = _read_table(d / "ranges.csv", ("t", "robot", "anchor", "measured", "filtered"))
    measured = np.full((n_t, n, n), np.nan)
    filtered = np.full((n_t, n, n), np.nan)
    if ranges:
        k = np.searchsorted(t, _column(ranges, 0))
        i = np.array([int(r[1]) - 1 for r in ranges])
        j = np.array([int(r[2]) - 1 for r in ranges])
        measured[k, i, j] = _column(ranges, 3)
        filtered[k, i, j] = _column(ranges, 4)
    return {
        "t": t,
        "q_true": np.stack([grid(_column(poses, 2)), grid(_column(poses, 3))], axis=-1),
        "theta": grid(_column(poses, 4)),
        "q_belief": np.stack([grid(_column(beliefs, 2)), grid(_column(beliefs, 3))], axis=-1),
        "gps": np.array([r[5] == "1" for r in poses]).reshape(n_t, n),
        "mode": np.array([codes.get(r[6], -1) for r in poses], dtype=np.int8).reshape(n_t, n),
        "range_measured": measured,
        "range_filtered": filtered,
        "command": np.stack([grid(_column(commands, 2)), grid(_column(commands, 3))], axis=-1),
        "inputs": np.stack([grid(_column(commands, 4)), grid(_column(commands, 5))], axis=-1),
        "q_ref": np.stack([_column(ref, 1), _column(ref, 2)], axis=-1),
    }


# --- MCAP ----------------------------------------------------------------------------------


def mcap_topics(result: SimulationResult) -> dict[str, int]:
    """Topic → number of messages :func:`export_mcap` writes for this run."""
    gps = result.gps
    has_range = (np.isfinite(result.range_measured) | np.isfinite(result.range_filtered)).any(
        axis=2
    )
    topics: dict[str, int] = {}
    for i in range(result.n_robots):
        rid = i + 1
        topics[robot_topic(rid, "pose")] = int(result.t.size)
        if (~gps[:, i]).any():
            topics[robot_topic(rid, "estimate")] = int((~gps[:, i]).sum())
        if has_range[:, i].any():
            topics[robot_topic(rid, "ranges")] = int(has_range[:, i].sum())
        topics[robot_topic(rid, "gps")] = int(result.t.size)
    topics[REFERENCE_TOPIC] = int(result.t.size)
    topics[SCENE_TOPIC] = 1
    return topics


def export_mcap(result: SimulationResult, path: str | Path) -> Path:
    """Write the run as an MCAP file (topics and schemas in the module docstring).

    Written via a temporary file and renamed. Messages are in time order; at each sample the
    order is ``/reference``, then per robot pose, gps, estimate, ranges.
    """
    from mcap.writer import CompressionType, Writer

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    sc = result.scenario
    n_t, n = result.gps.shape
    topics = mcap_topics(result)
    msgs = SampleMessages(result.series())
    times = msgs.ns
    builders = list(msgs.build.values())
    robot_topics = [[robot_topic(i + 1, kind) for kind in ROBOT_KINDS] for i in range(n)]

    with atomic_file(out) as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library=f"avtflock {_version()}")
        schema_ids = {
            name: w.register_schema(name, SCHEMA_ENCODING, schema_data(name)) for name in SCHEMAS
        }
        channel = {
            topic: w.register_channel(topic, MESSAGE_ENCODING, schema_ids[topic_schema(topic)])
            for topic in topics
        }
        seq = dict.fromkeys(topics, 0)

        def put(topic: str, ns: int, data: bytes) -> None:
            w.add_message(
                channel[topic], log_time=ns, data=data, publish_time=ns, sequence=seq[topic]
            )
            seq[topic] += 1

        if n_t:
            put(SCENE_TOPIC, times[0], scene_msg(sc.obstacles, result.q_ref, times[0]))
        for j in range(n_t):
            ns = times[j]
            put(REFERENCE_TOPIC, ns, msgs.reference(j))
            for i in range(n):
                for build, topic in zip(builders, robot_topics[i], strict=True):
                    data = build(j, i)
                    if data is not None:
                        put(topic, ns, data)
        w.add_metadata(
            "avtflock",
            {
                "scenario": sc.name,
                "seed": str(result.seed),
                "estimator": sc.estimator.kind,
                "controller": sc.flocking.controller,
                "n_robots": str(n),
                "frame_id": FRAME_ID,
                "robot_ids": "1-based (paper ids)",
            },
        )
        w.add_metadata(
            "metrics",
            {k: json.dumps(v) for k, v in result.metrics.items()},
        )
        if sc.source:
            w.add_attachment(
                create_time=0,
                log_time=times[0] if times else 0,
                name="scenario.toml",
                media_type="application/toml",
                data=sc.source.encode(),
            )
        w.finish()
    return out


# ---------------------------------------------------------------------------------------------
# Range log (the avtflock range-log format of avtflock.io.rangelog, for `avtflock replay`)
# ---------------------------------------------------------------------------------------------


def rangelog_of(result: SimulationResult) -> Any:
    """The run as a :class:`~avtflock.io.rangelog.RangeLog`: every range a robot measured
    (with the peer's GPS fix as the position it knows), the odometry each robot measured
    (its applied inputs plus the run's own counter-based odometry noise, so a replay
    dead-reckons exactly as the engine did; heading as known to the robots: the true one, NaN
    with ``sensors.odometry.heading = "estimated"``),
    the GPS fixes (the beliefs of robots with GPS) and the truth (offset points, heading).
    Robot ids are 1-based. Needs a sample at every step (``simulation.record_dt`` =
    ``simulation.dt``) and the ranges recorded (at most the dense-mode robot count)."""
    from avtflock.io.rangelog import RangeLog
    from avtflock.sensing.noise import stream_key
    from avtflock.sensing.ranging import odometry_readings, sensor_record

    sc = result.scenario
    dt = sc.simulation.dt
    if sc.record_every != 1:
        raise InputError(
            f"a range log needs a sample at every step: simulation.record_dt = "
            f"{sc.simulation.record_dt:g} s, simulation.dt = {dt:g} s (rerun with "
            f"--set simulation.record_dt={dt:g})"
        )
    n = result.n_robots
    if result.range_measured.shape[2] != n:
        raise InputError(
            f"this run recorded no ranges ({n} robots: large swarms do not record them); "
            "a range log needs them"
        )
    t = result.t
    k = np.rint(t / dt).astype(np.int64)
    ti, ri, pj = np.nonzero(np.isfinite(result.range_measured))
    fix = result.q_belief  # a robot with GPS believes its fix
    ranges_xy = np.where(result.gps[ti, pj][:, None], fix[ti, pj], np.nan)
    sr = sensor_record(sc.sensors.range, sc.sensors.gps, sc.sensors.odometry)
    key = np.uint64(stream_key(result.seed))
    odo = odometry_readings(key, k, np.ascontiguousarray(result.inputs, dtype=np.float64), sr)
    gt, gr = np.nonzero(result.gps)
    tt = np.repeat(t, n)
    rr = np.tile(np.arange(n), t.size)
    start = {
        int(i + 1): [float(result.q_true[0, i, 0]), float(result.q_true[0, i, 1]),
                     float(result.theta[0, i])]
        for i in range(n)
    }  # fmt: skip
    return RangeLog(
        source=f"avtflock run: scenario {sc.name!r}, seed {result.seed}, estimator "
        f"{sc.estimator.kind}",
        ranges_t=t[ti], ranges_robot=ri + 1, ranges_peer=pj + 1,
        ranges_value=result.range_measured[ti, ri, pj], ranges_peer_xy=ranges_xy,
        odom_t=tt, odom_robot=rr + 1, odom_v=odo[:, :, 0].ravel(),
        odom_omega=odo[:, :, 1].ravel(), odom_heading=result.odometry_heading.ravel(),
        gps_t=t[gt], gps_robot=gr + 1, gps_xy=fix[gt, gr],
        truth_t=tt, truth_robot=rr + 1, truth_xy=result.q_true.reshape(-1, 2),
        truth_theta=result.theta.ravel(), offset=sc.robots.offset,
        meta={
            "start": start,
            "gps_timeout": 0.5 * dt,  # a fix holds for its own step only, as in the engine
            "integrator": sc.robots.integrator,
            "range_variance": sc.sensors.range.noise_std**2,
            "gps_std": sc.sensors.gps.noise_std,
        },
    )  # fmt: skip


def export_rangelog(result: SimulationResult, out_dir: str | Path) -> list[Path]:
    """Write the run as an avtflock range log (:func:`rangelog_of`) into ``out_dir``."""
    from avtflock.io.rangelog import write_rangelog

    out = write_rangelog(rangelog_of(result), out_dir)
    return sorted(p for p in Path(out).iterdir() if p.is_file())
