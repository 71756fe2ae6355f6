"""Export a run (or a replay) as a ROS 2 bag: a directory of ``metadata.yaml`` and one MCAP
file of CDR-serialised messages, written with the pure-Python ``rosbags`` library (no ROS
install needed; message definitions of ROS 2 Jazzy, bag format version 9, zstd chunks).

Conventions (REP 103 / REP 105): metres, radians, ENU, everything in the fixed frame ``map``
(z = 0); robot ids are the paper's 1-based ids; header stamps and bag time stamps are the
simulation time (t s → ``builtin_interfaces/Time`` of round(t · 10⁹) ns). Topics of a run
(messages: T = one per recorded sample; changes = at t0 and at each change; readings = one
per range reading; 1 = once, at t0, latched):

=========================================  ===========================================  ========
topic                                      type                                         messages
=========================================  ===========================================  ========
/robot_<id>/pose/true                      geometry_msgs/msg/PoseStamped                T
/robot_<id>/pose/estimate                  geometry_msgs/msg/PoseStamped                T
/robot_<id>/pose/estimate_with_covariance  geometry_msgs/msg/PoseWithCovarianceStamped  T
/robot_<id>/odom                           nav_msgs/msg/Odometry                        T
/robot_<id>/cmd_vel                        geometry_msgs/msg/Twist                      T
/robot_<id>/mode                           std_msgs/msg/String                          changes
/robot_<id>/ranges                         avtflock_msgs/msg/Range                      readings
/reference                                 geometry_msgs/msg/PointStamped               T
/tf                                        tf2_msgs/msg/TFMessage                       T
/markers                                   visualization_msgs/msg/MarkerArray           1
=========================================  ===========================================  ========

What they hold:

- ``pose/true``: the true offset point q (``q_true``) and heading θ; ``pose/estimate``: what
  the robot believes and broadcasts (``q_belief``: its GPS fix, estimate or dead-reckoned
  position) with the true heading (a run directory keeps no believed heading θ̂).
- ``pose/estimate_with_covariance``: the same pose with a 6×6 row-major covariance over
  (x, y, z, roll, pitch, yaw). Its x/y block is the estimator's 2×2 covariance where the run
  recorded one (the optional ``timeseries.npz`` key :data:`COVARIANCE_KEY`), else at samples
  with GPS the fix's σ_gps² I (``sensors.gps.noise_std``, as the EKF takes it), else unknown:
  :data:`UNKNOWN_VARIANCE` on x and y. z, roll and pitch are not modelled (a planar
  simulation): :data:`UNKNOWN_VARIANCE`, the ROS convention for an axis a source does not
  measure (robot_localization, planar ``diff_drive_controller``). Yaw: 0 with
  ``sensors.odometry.heading = "known"`` (the true heading, exact), else unknown.
- ``odom``: ``child_frame_id`` ``robot_<id>``; pose the true pose (covariance: 0 on x, y,
  yaw, unknown on z, roll, pitch); twist the *measured* odometry [v, ω] of step round(t/dt)
  (applied inputs plus the run's counter-based odometry noise, what the robot dead-reckons
  with; the same readings as the range-log export) in the robot frame (linear.x, angular.z),
  covariance σ_v², σ_ω² (``sensors.odometry``; the lateral speed is 0, the other axes unknown).
- ``cmd_vel``: the applied [v, ω] after saturation (``inputs``), m/s and rad/s (the
  offset-point command u_p is in the CSV export).
- ``mode``: ``gps``, ``multilateration`` or ``dead_reckoning`` (``mode``; GPS available iff
  ``gps``).
- ``ranges``: one ``avtflock_msgs/msg/Range`` (:data:`RANGE_MSGDEF`) per range robot i
  measured to robot j at a sample (``range_measured``, ``range_filtered``); ``valid`` false
  when only a filtered value exists; the peer position is its GPS fix (NaN for a peer without
  GPS: the run keeps no broadcast prediction). Only robots that measured a range have the topic.
- ``/tf``: ``map`` → ``robot_<id>`` (true pose) and ``map`` → ``robot_<id>_estimate``
  (``q_belief``, true heading) for every robot, one message per sample.
- ``/markers``: obstacles (circles as ``CYLINDER``, walls as ``CUBE``, 0.5 m high) and the
  reference path (``LINE_STRIP``), offered with transient-local durability (latched).

``metadata.yaml`` ``custom_data`` holds the scenario name, seed, estimator, controller, robot
count and the scenario TOML. A replay output directory (``metrics.json`` and
``estimates.csv`` of ``avtflock replay``) exports too, per estimator:
``/replay/<estimator>/robot_<id>/estimate`` (``geometry_msgs/msg/PointStamped``, the estimated
position; the replay writes no heading) and ``/replay/<estimator>/robot_<id>/mode``
(``std_msgs/msg/String``, at the first epoch and each change), on the log's own time stamps
(estimator names with ``-`` written with ``_``, as ROS names allow).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.io.export import MODE_NAMES, ExportError, _version

#: The fixed frame of every pose (REP 105).
FRAME_ID = "map"
#: Variance (m², rad²) written for an axis that is not modelled or whose covariance the run
#: did not record; the ROS convention of a large value for "not measured".
UNKNOWN_VARIANCE = 1e6
#: Optional ``timeseries.npz`` key with the estimator's position covariance, (T, N, 3)
#: ``[P_xx, P_xy, P_yy]`` in m² (NaN rows: none at that sample), as the EKF keeps it.
COVARIANCE_KEY = "belief_cov"
#: The custom message of one range reading, registered from this definition (so that the bag
#: embeds it, and tools without avtflock_msgs read it).
RANGE_MSGTYPE = "avtflock_msgs/msg/Range"
RANGE_MSGDEF = """\
# One range a robot measured to a peer (avtflock).
std_msgs/Header header             # stamp: simulation time; frame_id: robot_<id>
uint32 robot                       # id of the robot that measured (paper ids, 1-based)
uint32 peer                        # id of the robot it measured the range to
float64 range                      # measured range, m (NaN when valid is false)
float64 filtered_range             # the range after the robot's estimator, m (NaN: none)
geometry_msgs/Point peer_position  # the peer's position as the robot knows it, map (NaN: unknown)
bool valid                         # true: range holds a reading of this sample
"""
#: A bag directory ``DIR`` holds this file and its storage file ``<name of DIR>.mcap``.
METADATA_FILE = "metadata.yaml"
#: The most robots a bag holds: rosbags' writer spends ~10 ms per topic (a 1 000-robot bag
#: takes a minute before its first message).
MAX_ROBOTS = 1000


class Rosbag2Error(ExportError):
    """A ROS 2 bag that cannot be written (one line)."""


# --- output directory ----------------------------------------------------------------------


def _is_earlier_bag(path: Path) -> bool:
    """Whether ``path`` holds exactly a bag this exporter wrote (``metadata.yaml`` naming
    avtflock, plus ``.mcap`` files): the only non-empty directory an export replaces."""
    try:
        names = [p.name for p in path.iterdir()]
        if METADATA_FILE not in names or not all(
            n == METADATA_FILE or n.endswith(".mcap") for n in names
        ):
            return False
        text = (path / METADATA_FILE).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    return "rosbag2_bagfile_information" in text and "avtflock.version" in text


def _check_out(out: Path) -> Path:
    """The real path of the bag directory ``out``, or :class:`Rosbag2Error`: ``out`` must be
    absent, an empty directory or an earlier avtflock bag (nothing else is replaced)."""
    from avtflock.io.staging import OutputDirectoryError, check_target

    try:
        real = check_target(out)
    except OutputDirectoryError as exc:
        raise Rosbag2Error(str(exc)) from None
    if real.is_dir():
        try:
            empty = not any(real.iterdir())
        except OSError as exc:
            raise Rosbag2Error(f"{out}: cannot read ({exc.strerror or exc})") from None
        if not empty and not _is_earlier_bag(real):
            raise Rosbag2Error(
                f"{out}: exists and is not empty (not a ROS 2 bag written by avtflock); not "
                "replacing it, choose another --out"
            )
    return real


@contextlib.contextmanager
def _staged(out: Path) -> Iterator[Path]:
    """A fresh path to write the bag to, swapped in for ``out`` when the block succeeds (an
    earlier bag there is replaced as a whole); nothing of a failed export is left behind."""
    from avtflock._signals import signals_deferred

    real = _check_out(out)
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{real.name}.tmp-", dir=real.parent))
    except OSError as exc:
        raise Rosbag2Error(
            f"{out}: cannot write in {real.parent} ({exc.strerror or exc})"
        ) from None
    try:
        # rosbags names the storage file after the bag directory: stage it under its own name.
        yield tmp / real.name
        with signals_deferred():
            if real.exists():  # an earlier bag (checked above): moved into tmp, deleted with it
                os.rename(real, tmp / ".replaced")
            os.rename(tmp / real.name, real)
    except OSError as exc:
        raise Rosbag2Error(f"{out}: cannot write the bag ({exc.strerror or exc})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# --- messages ------------------------------------------------------------------------------


def typestore() -> Any:
    """The ``rosbags`` type store of the bag: ROS 2 Jazzy plus :data:`RANGE_MSGTYPE`."""
    try:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    except ImportError:
        raise Rosbag2Error(
            "--format rosbag2 needs the rosbags package: pip install 'rosbags>=0.11'"
        ) from None
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(RANGE_MSGDEF, RANGE_MSGTYPE))
    return store


class _Bag:
    """An open ``rosbags`` writer with a type store: topics by name, messages serialised."""

    def __init__(self, writer: Any, store: Any) -> None:
        self.writer = writer
        self.store = store
        self.types = store.types

    def topic(self, name: str, msgtype: str, latched: bool = False) -> tuple[Any, str]:
        """Add the topic ``name`` of ``msgtype`` (``latched``: transient-local durability)."""
        qos = ()
        if latched:
            from rosbags.interfaces import (
                Qos,
                QosDurability,
                QosHistory,
                QosLiveliness,
                QosReliability,
                QosTime,
            )

            unset = QosTime(0, 0)  # RMW_DURATION_UNSPECIFIED: the default
            qos = (
                Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                    QosDurability.TRANSIENT_LOCAL, unset, unset, QosLiveliness.AUTOMATIC,
                    unset, False),
            )  # fmt: skip
        conn = self.writer.add_connection(
            name, msgtype, typestore=self.store, offered_qos_profiles=qos
        )
        return conn, msgtype

    def put(self, topic: tuple[Any, str], ns: int, msg: Any) -> None:
        """Write ``msg`` on ``topic`` (what :meth:`topic` returned) at ``ns``."""
        self.writer.write(topic[0], ns, self.store.serialize_cdr(msg, topic[1]))


def _nanoseconds(t: np.ndarray, where: str) -> list[int]:
    if t.size and (not np.isfinite(t).all() or t.min() < 0):
        raise Rosbag2Error(f"{where}: times must be finite and >= 0 s to be bag time stamps")
    return [int(round(x * 1e9)) for x in t.tolist()]


def _covariance(*diagonal: float) -> np.ndarray:
    """A 6×6 row-major covariance over (x, y, z, roll, pitch, yaw) with this diagonal."""
    return np.diag(np.asarray(diagonal, dtype=np.float64)).ravel()


def _pose_covariances(result: Any, cov: np.ndarray | None) -> np.ndarray:
    """(T, N, 36) covariances of ``pose/estimate_with_covariance`` (module docstring)."""
    n_t, n = result.gps.shape
    sc = result.scenario
    yaw = 0.0 if sc.sensors.odometry.heading == "known" else UNKNOWN_VARIANCE
    out = np.zeros((n_t, n, 36))
    out[..., 0] = out[..., 7] = UNKNOWN_VARIANCE
    out[..., 14] = out[..., 21] = out[..., 28] = UNKNOWN_VARIANCE
    out[..., 35] = yaw
    gps_var = float(sc.sensors.gps.noise_std) ** 2
    out[result.gps, 0] = out[result.gps, 7] = gps_var
    if cov is not None:
        have = np.isfinite(cov).all(axis=-1)
        out[have, 0] = cov[have, 0]
        out[have, 1] = out[have, 6] = cov[have, 1]
        out[have, 7] = cov[have, 2]
    return out


def _measured_odometry(result: Any) -> np.ndarray:
    """(T, N, 2) odometry [v, ω] each robot measured at the step of each sample."""
    from avtflock.sensing.noise import stream_key
    from avtflock.sensing.ranging import odometry_readings, sensor_record

    sc = result.scenario
    steps = np.rint(result.t / sc.simulation.dt).astype(np.int64)
    sr = sensor_record(sc.sensors.range, sc.sensors.gps, sc.sensors.odometry)
    inputs = np.ascontiguousarray(result.inputs, dtype=np.float64)
    return odometry_readings(np.uint64(stream_key(result.seed)), steps, inputs, sr)


def _load_covariance(run_dir: Path, shape: tuple[int, int]) -> np.ndarray | None:
    """The optional :data:`COVARIANCE_KEY` array of ``timeseries.npz``, checked, or None."""
    path = run_dir / "timeseries.npz"
    with np.load(path, allow_pickle=False) as data:
        if COVARIANCE_KEY not in data.files:
            return None
        cov = data[COVARIANCE_KEY]
    if cov.shape != (*shape, 3) or cov.dtype.kind != "f":
        raise Rosbag2Error(
            f"{path}: {COVARIANCE_KEY} has shape {cov.shape} ({cov.dtype}), expected "
            f"(T, N, 3) = {(*shape, 3)} floats"
        )
    return cov.astype(np.float64, copy=False)


def _markers(bag: _Bag, result: Any, ns: int) -> Any:
    """The obstacles and the reference path as one MarkerArray (module docstring)."""
    T = bag.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    Marker, Pose = T["visualization_msgs/msg/Marker"], T["geometry_msgs/msg/Pose"]
    Point, Quaternion = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Vector3, Color = T["geometry_msgs/msg/Vector3"], T["std_msgs/msg/ColorRGBA"]
    Duration = T["builtin_interfaces/msg/Duration"]
    image = T["sensor_msgs/msg/CompressedImage"]
    mesh = T["visualization_msgs/msg/MeshFile"]
    header = Header(Time(ns // 1_000_000_000, ns % 1_000_000_000), FRAME_ID)
    grey, dark = Color(0.6, 0.6, 0.6, 1.0), Color(0.2, 0.2, 0.2, 0.8)
    height = 0.5

    def marker(
        ns_: str, id_: int, kind: int, pose: Any, scale: Any, color: Any, points: list[Any]
    ) -> Any:
        return Marker(
            header=header, ns=ns_, id=id_, type=kind, action=Marker.ADD, pose=pose,
            scale=scale, color=color, lifetime=Duration(0, 0), frame_locked=False,
            points=points, colors=[], texture_resource="",
            texture=image(header, "", np.zeros(0, np.uint8)), uv_coordinates=[], text="",
            mesh_resource="", mesh_file=mesh("", np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False,
        )  # fmt: skip

    def pose(x: float, y: float, z: float, yaw: float) -> Any:
        return Pose(Point(x, y, z), Quaternion(0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))

    obs = result.scenario.obstacles
    markers = [
        marker("obstacles", k, Marker.CYLINDER, pose(float(c[0]), float(c[1]), height / 2, 0.0),
               Vector3(2 * float(r), 2 * float(r), height), grey, [])
        for k, (c, r) in enumerate(zip(obs.circle_centers, obs.circle_radii, strict=True))
    ]  # fmt: skip
    for k, (s, e) in enumerate(zip(obs.wall_starts, obs.wall_ends, strict=True)):
        mid, d = (s + e) / 2, e - s
        yaw = math.atan2(float(d[1]), float(d[0]))
        markers.append(
            marker("walls", k, Marker.CUBE, pose(float(mid[0]), float(mid[1]), height / 2, yaw),
                   Vector3(float(np.hypot(*d)), 0.05, height), grey, [])
        )  # fmt: skip
    step = max(1, math.ceil(result.t.size / 2000))
    path = [Point(float(p[0]), float(p[1]), 0.0) for p in result.q_ref[::step]]
    markers.append(
        marker("reference_path", 0, Marker.LINE_STRIP, pose(0.0, 0.0, 0.0, 0.0),
               Vector3(0.02, 0.0, 0.0), dark, path)
    )  # fmt: skip
    return T["visualization_msgs/msg/MarkerArray"](markers)


# --- a run ---------------------------------------------------------------------------------


def _write_run(bag: _Bag, result: Any, cov: np.ndarray | None) -> None:
    """Every topic of a run (module docstring), in time order."""
    T = bag.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Point, Quaternion = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]
    Pose, PoseStamped = T["geometry_msgs/msg/Pose"], T["geometry_msgs/msg/PoseStamped"]
    PoseCov = T["geometry_msgs/msg/PoseWithCovariance"]
    PoseCovStamped = T["geometry_msgs/msg/PoseWithCovarianceStamped"]
    Vector3, Twist = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Twist"]
    TwistCov, Odometry = T["geometry_msgs/msg/TwistWithCovariance"], T["nav_msgs/msg/Odometry"]
    PointStamped, Transform = T["geometry_msgs/msg/PointStamped"], T["geometry_msgs/msg/Transform"]
    TransformStamped, TFMessage = (
        T["geometry_msgs/msg/TransformStamped"],
        T["tf2_msgs/msg/TFMessage"],
    )
    String, Range = T["std_msgs/msg/String"], T[RANGE_MSGTYPE]

    sc = result.scenario
    n_t, n = result.gps.shape
    times = _nanoseconds(result.t, "the run")
    meas, filt = result.range_measured, result.range_filtered
    has_range = np.isfinite(meas) | np.isfinite(filt)  # (T, N, K); K = 0 in cell-list runs
    rids = [i + 1 for i in range(n)]
    frames = [f"robot_{rid}" for rid in rids]

    topics = []  # per robot: true, estimate, estimate with covariance, odom, cmd_vel, mode, ranges
    for rid in rids:
        r = f"/robot_{rid}"
        topics.append((
            bag.topic(f"{r}/pose/true", "geometry_msgs/msg/PoseStamped"),
            bag.topic(f"{r}/pose/estimate", "geometry_msgs/msg/PoseStamped"),
            bag.topic(
                f"{r}/pose/estimate_with_covariance", "geometry_msgs/msg/PoseWithCovarianceStamped"
            ),
            bag.topic(f"{r}/odom", "nav_msgs/msg/Odometry"),
            bag.topic(f"{r}/cmd_vel", "geometry_msgs/msg/Twist"),
            bag.topic(f"{r}/mode", "std_msgs/msg/String"),
            bag.topic(f"{r}/ranges", RANGE_MSGTYPE) if has_range[:, rid - 1].any() else None,
        ))  # fmt: skip
    reference = bag.topic("/reference", "geometry_msgs/msg/PointStamped")
    tf = bag.topic("/tf", "tf2_msgs/msg/TFMessage")
    markers = bag.topic("/markers", "visualization_msgs/msg/MarkerArray", latched=True)

    # Plain Python lists: indexing them is several times faster than indexing arrays.
    q, belief = result.q_true.tolist(), result.q_belief.tolist()
    half = 0.5 * result.theta
    qz, qw = np.sin(half).tolist(), np.cos(half).tolist()
    inputs, ref = result.inputs.tolist(), result.q_ref.tolist()
    odo = _measured_odometry(result).tolist()
    mode, gps = result.mode.tolist(), result.gps.tolist()
    pose_cov = _pose_covariances(result, cov)
    truth_cov = _covariance(0.0, 0.0, *(UNKNOWN_VARIANCE,) * 3, 0.0)
    o = sc.sensors.odometry
    twist_cov = _covariance(
        float(o.v_noise_std) ** 2, 0.0, *(UNKNOWN_VARIANCE,) * 3, float(o.omega_noise_std) ** 2
    )
    # The readings in (sample, robot, peer) order, and where each (sample, robot) starts.
    rk, ri, rj = np.nonzero(has_range)
    r_meas, r_filt = meas[rk, ri, rj].tolist(), filt[rk, ri, rj].tolist()
    r_start = np.searchsorted(rk * n + ri, np.arange(n_t * n + 1)).tolist()
    rj = rj.tolist()
    last_mode = [-1] * n
    put = bag.put

    for k in range(n_t):
        ns = times[k]
        stamp = Time(ns // 1_000_000_000, ns % 1_000_000_000)
        header = Header(stamp, FRAME_ID)
        if k == 0:
            put(markers, ns, _markers(bag, result, ns))
        put(reference, ns, PointStamped(header, Point(ref[k][0], ref[k][1], 0.0)))
        transforms = []
        covs = pose_cov[k]
        for i in range(n):
            true_t, est_t, cov_t, odom_t, cmd_t, mode_t, range_t = topics[i]
            rot = Quaternion(0.0, 0.0, qz[k][i], qw[k][i])
            x, y = q[k][i]
            bx, by = belief[k][i]
            true_pose = Pose(Point(x, y, 0.0), rot)
            est_pose = Pose(Point(bx, by, 0.0), rot)
            put(true_t, ns, PoseStamped(header, true_pose))
            put(est_t, ns, PoseStamped(header, est_pose))
            put(cov_t, ns, PoseCovStamped(header, PoseCov(est_pose, covs[i])))
            vm, wm = odo[k][i]
            twist = Twist(Vector3(vm, 0.0, 0.0), Vector3(0.0, 0.0, wm))
            odom = Odometry(
                header, frames[i], PoseCov(true_pose, truth_cov), TwistCov(twist, twist_cov)
            )
            put(odom_t, ns, odom)
            v, w = inputs[k][i]
            put(cmd_t, ns, Twist(Vector3(v, 0.0, 0.0), Vector3(0.0, 0.0, w)))
            if mode[k][i] != last_mode[i]:
                last_mode[i] = mode[k][i]
                put(mode_t, ns, String(MODE_NAMES.get(mode[k][i], str(mode[k][i]))))
            a, b = r_start[k * n + i], r_start[k * n + i + 1]
            if a < b:
                rh = Header(stamp, frames[i])
                for e in range(a, b):
                    j, m = rj[e], r_meas[e]
                    px, py = belief[k][j] if gps[k][j] else (math.nan, math.nan)
                    put(
                        range_t,
                        ns,
                        Range(rh, i + 1, j + 1, m, r_filt[e], Point(px, py, 0.0), m == m),
                    )
            transforms.append(
                TransformStamped(header, frames[i], Transform(Vector3(x, y, 0.0), rot))
            )
            transforms.append(
                TransformStamped(
                    header, f"{frames[i]}_estimate", Transform(Vector3(bx, by, 0.0), rot)
                )
            )
        put(tf, ns, TFMessage(transforms))


# --- a replay ------------------------------------------------------------------------------

_REPLAY_COLUMNS = ["estimator", "t", "robot", "x", "y", "mode", "error"]


@dataclass(frozen=True)
class _ReplayRows:
    """estimates.csv of a replay directory as columns (E rows)."""

    estimator: list[str]
    t: np.ndarray
    robot: list[int]
    x: list[float]
    y: list[float]
    mode: list[str]


def _read_estimates(path: Path) -> _ReplayRows:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or exc
        raise Rosbag2Error(f"{path}: cannot read ({reason})") from None
    if not rows or rows[0] != _REPLAY_COLUMNS:
        raise Rosbag2Error(f"{path}: expected columns {', '.join(_REPLAY_COLUMNS)}")
    body = rows[1:]
    try:
        if any(len(r) != len(_REPLAY_COLUMNS) for r in body):
            raise ValueError("a row of another length")
        t = np.array([float(r[1]) for r in body], dtype=np.float64)
        robot = [int(r[2]) for r in body]
        x, y = [float(r[3]) for r in body], [float(r[4]) for r in body]
    except ValueError as exc:
        raise Rosbag2Error(f"{path}: not a replay's estimates ({exc})") from None
    if any(r < 0 for r in robot):
        raise Rosbag2Error(f"{path}: robot ids must be >= 0")
    return _ReplayRows([r[0] for r in body], t, robot, x, y, [r[5] for r in body])


def _ros_name(text: str) -> str:
    """``text`` as a ROS name token (letters, digits, ``_``; not starting with a digit)."""
    token = re.sub(r"[^A-Za-z0-9_]", "_", text) or "_"
    return token if not token[0].isdigit() else f"_{token}"


def _write_replay(bag: _Bag, rows: _ReplayRows, where: str) -> None:
    """The replay's topics (module docstring), in time order."""
    T = bag.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Point, PointStamped = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/PointStamped"]
    String = T["std_msgs/msg/String"]
    times = _nanoseconds(rows.t, where)
    topics = {}
    for est, rid in dict.fromkeys(zip(rows.estimator, rows.robot, strict=True)):
        p = f"/replay/{_ros_name(est)}/robot_{rid}"
        topics[est, rid] = (
            bag.topic(f"{p}/estimate", "geometry_msgs/msg/PointStamped"),
            bag.topic(f"{p}/mode", "std_msgs/msg/String"),
        )
    last_mode: dict[tuple[str, int], str] = {}
    for e in np.argsort(rows.t, kind="stable").tolist():
        key = (rows.estimator[e], rows.robot[e])
        estimate, mode = topics[key]
        ns = times[e]
        header = Header(Time(ns // 1_000_000_000, ns % 1_000_000_000), FRAME_ID)
        bag.put(estimate, ns, PointStamped(header, Point(rows.x[e], rows.y[e], 0.0)))
        if last_mode.get(key) != rows.mode[e]:
            last_mode[key] = rows.mode[e]
            bag.put(mode, ns, String(rows.mode[e]))


def is_replay_directory(path: Path) -> bool:
    """Whether ``path`` is an ``avtflock replay`` output directory (``estimates.csv`` and
    ``metrics.json``, no ``timeseries.npz``)."""
    return (
        (path / "estimates.csv").is_file()
        and (path / "metrics.json").is_file()
        and not (path / "timeseries.npz").exists()
    )


# --- entry point ---------------------------------------------------------------------------


def export_rosbag2(run_dir: str | Path, out_dir: str | Path) -> Path:
    """Write the run (or replay) directory ``run_dir`` as a ROS 2 bag directory ``out_dir``.

    Parameters
    ----------
    run_dir : str or Path
        A run directory of ``avtflock run`` (``timeseries.npz``), or a replay directory of
        ``avtflock replay`` (``estimates.csv``). Topics and conventions: module docstring.
    out_dir : str or Path
        The bag directory to write: absent, empty, or a bag an earlier export wrote (replaced
        as a whole). It holds ``metadata.yaml`` and ``<name of out_dir>.mcap``.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    Rosbag2Error
        ``rosbags`` is not installed, ``out_dir`` cannot be written or is another non-empty
        directory, or a replay's ``estimates.csv`` is malformed (one line).
    RunDirectoryError
        ``run_dir`` is neither a complete run directory nor a replay directory.
    """
    from avtflock.io.rundir import load_run

    src, out = Path(run_dir), Path(out_dir)
    store = typestore()
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    from rosbags.rosbag2.errors import WriterError

    meta = {"avtflock.version": _version(), "avtflock.source": str(src)}
    if src.is_dir() and is_replay_directory(src):
        rows = _read_estimates(src / "estimates.csv")
        try:
            metrics = json.loads((src / "metrics.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            metrics = {}
        log = metrics.get("log") if isinstance(metrics, dict) else None
        meta.update({"avtflock.kind": "replay", "avtflock.log": str(log or "")})

        def write(bag: _Bag) -> None:
            _write_replay(bag, rows, str(src / "estimates.csv"))

    else:
        result = load_run(src)
        if result.n_robots > MAX_ROBOTS:
            raise Rosbag2Error(
                f"{src}: {result.n_robots:,} robots; a ROS 2 bag has 6 or 7 topics per robot and "
                f"holds at most {MAX_ROBOTS:,} robots (use --format mcap or csv for this run)"
            )
        cov = _load_covariance(src, result.gps.shape)
        sc = result.scenario
        meta.update({
            "avtflock.kind": "run",
            "avtflock.scenario": sc.name,
            "avtflock.seed": str(result.seed),
            "avtflock.estimator": sc.estimator.kind,
            "avtflock.controller": sc.flocking.controller,
            "avtflock.n_robots": str(result.n_robots),
            "avtflock.robot_ids": "1-based (paper ids)",
            "avtflock.frame_id": FRAME_ID,
        })  # fmt: skip

        def write(bag: _Bag) -> None:
            _write_run(bag, result, cov)

    with _staged(out) as path:
        writer = Writer(path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in meta.items():
            writer.set_custom_data(key, value)
        try:
            with writer:
                write(_Bag(writer, store))
        except WriterError as exc:
            raise Rosbag2Error(f"{out}: {exc}") from None
    return out


__all__ = [
    "COVARIANCE_KEY",
    "FRAME_ID",
    "RANGE_MSGDEF",
    "RANGE_MSGTYPE",
    "UNKNOWN_VARIANCE",
    "Rosbag2Error",
    "export_rosbag2",
    "is_replay_directory",
    "typestore",
]
