"""ROS 2 bag export (issue 15): the bag read back with an independent reader
(``mcap_ros2.reader.read_ros2_messages`` of mcap-ros2-support, not rosbags) equals the run's
arrays to 1e-9; topics, types and counts are what metadata.yaml and the documentation say;
the bag converts to ROS 1 (custom message included); a replay directory exports; the CLI."""

from __future__ import annotations

import csv
import math
import os
import re
import shutil
import subprocess
import sys
import warnings
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from helpers import SRC, invoke, one_error_line

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

with warnings.catch_warnings():  # its module docstring is a deprecation warning of mcap_ros1
    warnings.simplefilter("ignore", DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

from avtflock.io import rosbag2  # noqa: E402
from avtflock.io.config import load_scenario  # noqa: E402
from avtflock.io.export import rangelog_of  # noqa: E402
from avtflock.io.rundir import load_run, save_run  # noqa: E402
from avtflock.sim.engine import simulate  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LIBRSF = Path(__file__).parent / "data" / "librsf-indoor-uwb" / "Indoor_UWB_Input.txt"
ATOL = 1e-9
BIG = rosbag2.UNKNOWN_VARIANCE
MODE_NAMES = {0: "gps", 1: "multilateration", 2: "dead_reckoning"}

# 20 s of the paper, a sample at every step (so that the range-log export's odometry is there
# to compare with), robot 3 losing GPS at 8 s, noisy GPS fixes (σ = 0.01 m).
OVERRIDES = {
    "simulation.duration": 20.0,
    "simulation.settle_time": 2.0,
    "simulation.record_dt": 0.02,
    "sensors.gps.lost_at": {"3": 8.0},
    "sensors.gps.noise_std": 0.01,
}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rosrun") / "run"
    save_run(simulate(load_scenario("paper", OVERRIDES), seed=2), out)
    return out


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """3 s of the paper (31 samples): for the tests of output directories and the CLI."""
    out = tmp_path_factory.mktemp("tiny") / "run"
    sc = load_scenario("paper", {"simulation.duration": 3.0, "simulation.settle_time": 1.0})
    save_run(simulate(sc, seed=1), out)
    return out


@pytest.fixture(scope="module")
def result(run_dir):
    return load_run(run_dir)


@pytest.fixture(scope="module")
def bag(run_dir, tmp_path_factory) -> Path:
    return rosbag2.export_rosbag2(run_dir, tmp_path_factory.mktemp("rosbag") / "bag")


def _metadata(bag: Path) -> dict:
    from ruamel.yaml import YAML

    return YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def _read(bag: Path) -> list:
    """Every message of the bag's storage file, decoded by mcap_ros2 from the definitions the
    file embeds, in file order."""
    (name,) = _metadata(bag)["relative_file_paths"]
    return list(read_ros2_messages(str(bag / name), log_time_order=False))


@pytest.fixture(scope="module")
def messages(bag) -> list:
    return _read(bag)


@pytest.fixture(scope="module")
def by_topic(messages) -> dict[str, list]:
    out: dict[str, list] = defaultdict(list)
    for m in messages:
        out[m.channel.topic].append(m)
    return out


def _ns(t: np.ndarray) -> list[int]:
    return np.round(t * 1e9).astype(np.int64).tolist()


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _yaw(q) -> float:
    assert q.x == 0.0 and q.y == 0.0
    return 2.0 * math.atan2(q.z, q.w)


def _same_angle(a: np.ndarray, b: np.ndarray) -> None:
    d = np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))
    np.testing.assert_allclose(d, 0.0, rtol=0, atol=ATOL)


def _documented_topics() -> list[tuple[str, str, str]]:
    """(topic, type, messages) rows of the table in the module docstring of avtflock.io.rosbag2."""
    rows = []
    for line in rosbag2.__doc__.splitlines():
        m = re.fullmatch(r"(/\S+)\s+(\w+/msg/\w+)\s+(\S+)", line.strip())
        if m:
            rows.append(m.groups())
    return rows


def _expected_counts(result) -> dict[str, tuple[str, int]]:
    """Topic → (type, message count) from the documented table and the run's arrays."""
    n_t, n = result.gps.shape
    readings = np.isfinite(result.range_measured) | np.isfinite(result.range_filtered)
    out = {}
    for pattern, msgtype, kind in _documented_topics():
        for rid in range(1, n + 1) if "<id>" in pattern else [None]:
            i = None if rid is None else rid - 1
            if kind == "T":
                count = n_t
            elif kind == "1":
                count = 1
            elif kind == "changes":
                count = 1 + int((np.diff(result.mode[:, i]) != 0).sum())
            elif kind == "readings":
                count = int(readings[:, i].sum())
            else:
                raise AssertionError(f"undocumented message count {kind!r}")
            if count:
                out[pattern.replace("<id>", str(rid))] = (msgtype, count)
    return out


# --- topics, types, counts ------------------------------------------------------------------


def test_topics_types_and_counts_are_as_documented_and_in_metadata(result, bag, messages):
    expected = _expected_counts(result)
    got = Counter(m.channel.topic for m in messages)
    types = {m.channel.topic: m.schema.name for m in messages}
    assert {t: (types[t], c) for t, c in got.items()} == expected
    meta = _metadata(bag)
    listed = {
        t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
        for t in meta["topics_with_message_count"]
    }
    assert listed == expected
    assert meta["message_count"] == len(messages) == sum(c for _, c in expected.values())
    assert meta["storage_identifier"] == "mcap"
    assert all(t["topic_metadata"]["serialization_format"] == "cdr"
               for t in meta["topics_with_message_count"])  # fmt: skip
    assert meta["custom_data"]["avtflock.scenario"] == "paper"
    assert meta["custom_data"]["avtflock.seed"] == "2"
    # robot 3 loses GPS at 8 s, robot 6 never has it: both measure ranges, the others not
    assert {t for t in expected if t.endswith("/ranges")} == {"/robot_3/ranges", "/robot_6/ranges"}
    assert expected["/robot_3/mode"][1] >= 2


def test_readme_lists_the_documented_topics():
    readme = (ROOT / "README.md").read_text()
    rows = re.findall(r"^\| `(/[^`]+)` +\| `(\w+/msg/\w+)` +\|", readme, flags=re.M)
    assert rows == [(topic, msgtype) for topic, msgtype, _ in _documented_topics()]
    assert rosbag2.RANGE_MSGTYPE in readme


def test_time_stamps_are_simulation_time_in_nanoseconds(result, messages, by_topic):
    ns = _ns(result.t)
    log = [m.log_time_ns for m in messages]
    assert log == sorted(log)  # written in time order
    for m in messages:
        assert m.publish_time_ns == m.log_time_ns
        header = getattr(m.ros_msg, "header", None)
        if header is not None:
            assert _stamp_ns(header) == m.log_time_ns
    assert [m.log_time_ns for m in by_topic["/robot_1/pose/true"]] == ns
    assert [m.log_time_ns for m in by_topic["/tf"]] == ns
    assert [m.log_time_ns for m in by_topic["/markers"]] == [ns[0]]


# --- values --------------------------------------------------------------------------------


def _xy(messages, attr: str = "pose") -> np.ndarray:
    out = []
    for m in messages:
        p = getattr(m.ros_msg, attr)
        p = p.pose if hasattr(p, "pose") else p  # PoseWithCovariance
        p = p.position if hasattr(p, "position") else p
        assert p.z == 0.0
        out.append((p.x, p.y))
    return np.array(out)


def test_poses_true_and_estimated(result, by_topic):
    for i in range(result.n_robots):
        r = f"/robot_{i + 1}"
        true = by_topic[f"{r}/pose/true"]
        est = by_topic[f"{r}/pose/estimate"]
        assert {m.ros_msg.header.frame_id for m in true + est} == {"map"}
        np.testing.assert_allclose(_xy(true), result.q_true[:, i], rtol=0, atol=ATOL)
        np.testing.assert_allclose(_xy(est), result.q_belief[:, i], rtol=0, atol=ATOL)
        for msgs in (true, est):
            _same_angle([_yaw(m.ros_msg.pose.orientation) for m in msgs], result.theta[:, i])


def _expected_covariance(result, i: int, cov: np.ndarray | None = None) -> np.ndarray:
    """(T, 6, 6) covariance of robot i's estimate, as documented, built here independently."""
    n_t = result.t.size
    var = result.scenario.sensors.gps.noise_std**2
    out = np.zeros((n_t, 6, 6))
    for a in (2, 3, 4):
        out[:, a, a] = BIG
    out[:, 5, 5] = 0.0  # the heading is known in this scenario
    gps = result.gps[:, i]
    out[:, 0, 0] = out[:, 1, 1] = np.where(gps, var, BIG)
    if cov is not None:
        have = np.isfinite(cov[:, i]).all(axis=1)
        out[have, 0, 0] = cov[have, i, 0]
        out[have, 0, 1] = out[have, 1, 0] = cov[have, i, 1]
        out[have, 1, 1] = cov[have, i, 2]
    return out


def _covariances(msgs) -> np.ndarray:
    return np.array([np.reshape(m.ros_msg.pose.covariance, (6, 6)) for m in msgs])


def test_estimates_with_covariance(result, by_topic):
    assert result.scenario.sensors.odometry.heading == "known"
    for i in range(result.n_robots):
        msgs = by_topic[f"/robot_{i + 1}/pose/estimate_with_covariance"]
        np.testing.assert_allclose(_xy(msgs), result.q_belief[:, i], rtol=0, atol=ATOL)
        _same_angle([_yaw(m.ros_msg.pose.pose.orientation) for m in msgs], result.theta[:, i])
        np.testing.assert_allclose(
            _covariances(msgs), _expected_covariance(result, i), rtol=0, atol=ATOL
        )
    # robot 3: the fix's variance while it has GPS, unknown after
    c = _covariances(by_topic["/robot_3/pose/estimate_with_covariance"])
    gps = result.gps[:, 2]
    assert gps.any() and (~gps).any()
    assert np.all(c[gps, 0, 0] == pytest.approx(1e-4)) and np.all(c[~gps, 0, 0] == BIG)


def test_a_recorded_covariance_fills_the_xy_block(tiny_run, tmp_path):
    """Where timeseries.npz holds the optional covariance, it is the x/y block (NaN rows:
    the documented fallbacks)."""
    d = tmp_path / "run"
    shutil.copytree(tiny_run, d)
    result = load_run(d)
    rng = np.random.default_rng(0)
    n_t, n = result.gps.shape
    cov = np.full((n_t, n, 3), np.nan)
    cov[:, 5] = np.stack([rng.uniform(0.01, 0.1, n_t), rng.uniform(-0.005, 0.005, n_t),
                          rng.uniform(0.01, 0.1, n_t)], axis=1)  # fmt: skip
    cov[10:20, 2] = [0.02, 0.001, 0.03]
    with np.load(d / "timeseries.npz") as data:
        arrays = {k: data[k] for k in data.files}
    np.savez_compressed(d / "timeseries.npz", **arrays, **{rosbag2.COVARIANCE_KEY: cov})
    got = defaultdict(list)
    for m in _read(rosbag2.export_rosbag2(d, tmp_path / "bag")):
        got[m.channel.topic].append(m)
    for i in range(n):
        np.testing.assert_allclose(
            _covariances(got[f"/robot_{i + 1}/pose/estimate_with_covariance"]),
            _expected_covariance(result, i, cov),
            rtol=0,
            atol=ATOL,
        )
    arrays[rosbag2.COVARIANCE_KEY] = cov[:, :, :2]
    np.savez_compressed(d / "timeseries.npz", **arrays)
    with pytest.raises(rosbag2.Rosbag2Error, match="belief_cov has shape"):
        rosbag2.export_rosbag2(d, tmp_path / "bag2")


def test_odometry_commands_and_reference(result, by_topic):
    log = rangelog_of(result)  # the range-log export's odometry: what the robots measured
    n_t, n = result.gps.shape
    measured = np.stack([log.odom_v, log.odom_omega], axis=1).reshape(n_t, n, 2)
    sd = result.scenario.sensors.odometry
    for i in range(n):
        r = f"/robot_{i + 1}"
        odom = by_topic[f"{r}/odom"]
        assert {(m.ros_msg.header.frame_id, m.ros_msg.child_frame_id) for m in odom} == {
            ("map", f"robot_{i + 1}")
        }
        np.testing.assert_allclose(_xy(odom), result.q_true[:, i], rtol=0, atol=ATOL)
        _same_angle([_yaw(m.ros_msg.pose.pose.orientation) for m in odom], result.theta[:, i])
        twist = np.array([(m.ros_msg.twist.twist.linear.x, m.ros_msg.twist.twist.angular.z)
                          for m in odom])  # fmt: skip
        np.testing.assert_allclose(twist, measured[:, i], rtol=0, atol=ATOL)
        assert not np.allclose(twist, result.inputs[:, i])  # measured, with noise
        for m in odom:
            tw = m.ros_msg.twist.twist
            assert (tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y) == (0, 0, 0, 0)
        tc = np.reshape(odom[0].ros_msg.twist.covariance, (6, 6))
        np.testing.assert_allclose(
            tc, np.diag([sd.v_noise_std**2, 0, BIG, BIG, BIG, sd.omega_noise_std**2]), atol=ATOL
        )
        pc = np.reshape(odom[0].ros_msg.pose.covariance, (6, 6))
        np.testing.assert_array_equal(pc, np.diag([0, 0, BIG, BIG, BIG, 0]))
        cmd = by_topic[f"{r}/cmd_vel"]
        got = np.array([(m.ros_msg.linear.x, m.ros_msg.angular.z) for m in cmd])
        np.testing.assert_allclose(got, result.inputs[:, i], rtol=0, atol=ATOL)
        assert all(m.ros_msg.linear.y == m.ros_msg.angular.x == 0.0 for m in cmd)
        # the mode at t0 and at each change
        mode = result.mode[:, i]
        changes = [0, *(np.flatnonzero(np.diff(mode)) + 1).tolist()]
        assert [(m.log_time_ns, m.ros_msg.data) for m in by_topic[f"{r}/mode"]] == [
            (_ns(result.t)[k], MODE_NAMES[int(mode[k])]) for k in changes
        ]
    np.testing.assert_allclose(_xy(by_topic["/reference"], "point"), result.q_ref, atol=ATOL)


def test_ranges(result, by_topic):
    meas, filt = result.range_measured, result.range_filtered
    has = np.isfinite(meas) | np.isfinite(filt)
    k_of = {ns: k for k, ns in enumerate(_ns(result.t))}
    for i in range(result.n_robots):
        msgs = by_topic.get(f"/robot_{i + 1}/ranges", [])
        seen = []
        for m in msgs:
            r = m.ros_msg
            k, j = k_of[m.log_time_ns], r.peer - 1
            assert (r.robot, r.header.frame_id) == (i + 1, f"robot_{i + 1}")
            seen.append((k, j))
            assert r.valid == bool(np.isfinite(meas[k, i, j]))
            np.testing.assert_allclose(
                [r.range, r.filtered_range], [meas[k, i, j], filt[k, i, j]], rtol=0, atol=ATOL
            )
            fix = result.q_belief[k, j] if result.gps[k, j] else np.array([np.nan, np.nan])
            np.testing.assert_allclose(
                [r.peer_position.x, r.peer_position.y], fix, rtol=0, atol=ATOL
            )
            assert r.peer_position.z == 0.0
        assert seen == list(zip(*np.nonzero(has[:, i]), strict=True))
    assert len(by_topic["/robot_6/ranges"]) > 0


def test_tf_tree(result, by_topic):
    n = result.n_robots
    for k, m in enumerate(by_topic["/tf"]):
        tf = m.ros_msg.transforms
        assert [t.child_frame_id for t in tf] == [
            f for i in range(n) for f in (f"robot_{i + 1}", f"robot_{i + 1}_estimate")
        ]
        assert {t.header.frame_id for t in tf} == {"map"}
        xy = np.array([(t.transform.translation.x, t.transform.translation.y) for t in tf])
        np.testing.assert_allclose(xy[0::2], result.q_true[k], rtol=0, atol=ATOL)
        np.testing.assert_allclose(xy[1::2], result.q_belief[k], rtol=0, atol=ATOL)
        yaw = [_yaw(t.transform.rotation) for t in tf]
        _same_angle(yaw[0::2], result.theta[k])
        assert all(t.transform.translation.z == 0.0 for t in tf)


def test_markers(result, bag, by_topic):
    (m,) = by_topic["/markers"]
    markers = m.ros_msg.markers
    obs = result.scenario.obstacles
    cylinders = [x for x in markers if x.ns == "obstacles"]
    assert len(cylinders) == len(obs.circle_radii) == 1
    c = cylinders[0]
    assert c.type == 3 and c.header.frame_id == "map"  # CYLINDER
    assert (c.pose.position.x, c.pose.position.y) == tuple(obs.circle_centers[0])
    assert c.scale.x == c.scale.y == 2 * obs.circle_radii[0]
    (path,) = [x for x in markers if x.ns == "reference_path"]
    assert path.type == 4  # LINE_STRIP
    assert result.t.size <= 2000  # the whole path (longer ones are thinned to ~2000 points)
    np.testing.assert_array_equal([(p.x, p.y) for p in path.points], result.q_ref)
    (topic,) = [t for t in _metadata(bag)["topics_with_message_count"]
                if t["topic_metadata"]["name"] == "/markers"]  # fmt: skip
    assert "transient_local" in str(topic["topic_metadata"]["offered_qos_profiles"])


def test_the_range_message_definition_is_embedded(messages):
    (schema,) = {m.schema.data for m in messages if m.schema.name == rosbag2.RANGE_MSGTYPE}
    text = schema.decode()
    fields = ("uint32 robot", "uint32 peer", "float64 range", "float64 filtered_range",
              "geometry_msgs/Point peer_position", "bool valid")  # fmt: skip
    for field in (*fields, "MSG: std_msgs/Header"):
        assert field in text


# --- ROS 1 ---------------------------------------------------------------------------------


def test_converts_to_a_ros1_bag(result, bag, messages, tmp_path):
    from rosbags.convert import convert
    from rosbags.rosbag1 import Reader
    from rosbags.typesys import Stores, get_typestore

    dst = tmp_path / "run.bag"
    noetic = get_typestore(Stores.ROS1_NOETIC)
    convert([bag], dst, "sqlite3", 8, None, "file", None, noetic, [], [], [], [])
    with Reader(dst) as reader:
        assert reader.message_count == len(messages)
        counts = Counter()
        for c in reader.connections:
            counts[c.topic] += c.msgcount
        assert counts == Counter(m.channel.topic for m in messages)
        latched = {c.topic for c in reader.connections if c.ext.latching}
        assert latched == {"/markers"}
        conn = next(c for c in reader.connections if c.topic == "/robot_6/ranges")
        assert conn.msgtype == rosbag2.RANGE_MSGTYPE and "bool valid" in conn.msgdef.data
        store = get_typestore(Stores.EMPTY)
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        first = next(reader.messages(connections=[conn]))
        r = store.deserialize_ros1(first[2], conn.msgtype)
    want = next(m.ros_msg for m in messages if m.channel.topic == "/robot_6/ranges")
    assert (r.robot, r.peer, r.range, r.valid) == (want.robot, want.peer, want.range, want.valid)


# --- a replay directory --------------------------------------------------------------------


@pytest.fixture(scope="module")
def replay_dir(tmp_path_factory) -> Path:
    from avtflock.experiments import replay as rp
    from avtflock.io.rangelog import read_librsf

    log = read_librsf(LIBRSF)
    p = rp.prepare(log)
    results = []
    for kind in ("raw", "pose-ekf"):
        sc, _ = rp.scenario_for(log, p, kind, "paper", {})
        results.append(rp.replay_log(log, sc, p))
    scores = {r.estimator: rp.score(log, r) for r in results}
    out = tmp_path_factory.mktemp("replay")
    rp.write_replay(out, log, p, results, scores, rp.link_residuals(log), {})
    return out


def test_a_replay_directory_exports_its_estimates(replay_dir, tmp_path):
    assert rosbag2.is_replay_directory(replay_dir)
    bag = rosbag2.export_rosbag2(replay_dir, tmp_path / "bag")
    with open(replay_dir / "estimates.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    got = defaultdict(list)
    for m in _read(bag):
        got[m.channel.topic].append(m)
    want = defaultdict(list)
    for r in rows:
        want[f"/replay/{r['estimator'].replace('-', '_')}/robot_{r['robot']}"].append(r)
    assert set(want) == {"/replay/raw/robot_0", "/replay/pose_ekf/robot_0"}
    assert set(got) == {f"{p}/{kind}" for p in want for kind in ("estimate", "mode")}
    for prefix, rs in want.items():
        msgs = got[f"{prefix}/estimate"]
        assert [m.log_time_ns for m in msgs] == _ns(np.array([float(r["t"]) for r in rs]))
        assert all(m.schema.name == "geometry_msgs/msg/PointStamped" for m in msgs)
        np.testing.assert_allclose(
            _xy(msgs, "point"), [(float(r["x"]), float(r["y"])) for r in rs], rtol=0, atol=ATOL
        )
        modes = [r["mode"] for r in rs]
        changes = [k for k in range(len(modes)) if k == 0 or modes[k] != modes[k - 1]]
        assert [m.ros_msg.data for m in got[f"{prefix}/mode"]] == [modes[k] for k in changes]
    meta = _metadata(bag)
    assert meta["custom_data"]["avtflock.kind"] == "replay"


# --- output directory ----------------------------------------------------------------------


def test_an_earlier_bag_is_replaced_anything_else_refused(tiny_run, tmp_path):
    run_dir = tiny_run
    out = tmp_path / "b"
    rosbag2.export_rosbag2(run_dir, out)
    first = sorted(p.name for p in out.iterdir())
    assert first == ["b.mcap", "metadata.yaml"]
    rosbag2.export_rosbag2(run_dir, out)  # an earlier bag of ours: replaced as a whole
    assert sorted(p.name for p in out.iterdir()) == first
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no staging left
    (out / "notes.txt").write_text("mine")
    with pytest.raises(rosbag2.Rosbag2Error, match="not empty"):
        rosbag2.export_rosbag2(run_dir, out)
    assert (out / "notes.txt").read_text() == "mine"
    with pytest.raises(rosbag2.Rosbag2Error, match="not empty"):
        rosbag2.export_rosbag2(run_dir, run_dir)  # the run directory itself
    assert (run_dir / "timeseries.npz").is_file()
    (tmp_path / "empty").mkdir()
    rosbag2.export_rosbag2(run_dir, tmp_path / "empty")
    assert (tmp_path / "empty" / "empty.mcap").is_file()


# --- CLI -----------------------------------------------------------------------------------


def test_cli_export_rosbag2(tiny_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(tiny_run, run_dir)
    res = invoke("export", str(run_dir), "--format", "rosbag2")
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"Wrote in {run_dir / 'rosbag2'}: metadata.yaml, rosbag2.mcap"
    assert (run_dir / "rosbag2" / "rosbag2.mcap").is_file()


def test_cli_export_rosbag2_errors(tiny_run, tmp_path):
    run_dir = tiny_run
    line = one_error_line(invoke("export", str(run_dir), "--format", "xls"))
    assert "must be one of csv, mcap, rangelog, rosbag2" in line
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "a.txt").write_text("x")
    line = one_error_line(invoke("export", str(run_dir), "--format", "rosbag2", "--out", str(busy)))
    assert "exists and is not empty" in line
    (tmp_path / "file").write_text("x")
    args = ("export", str(run_dir), "--format", "rosbag2", "--out", str(tmp_path / "file" / "b"))
    assert "is a file, not a directory" in one_error_line(invoke(*args))
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    (old / "timeseries.npz").unlink()
    line = one_error_line(invoke("export", str(old), "--format", "rosbag2"))
    assert "missing timeseries.npz" in line
    assert not (old / "rosbag2").exists()
    line = one_error_line(invoke("export", str(tmp_path / "nope"), "--format", "rosbag2"))
    assert "no such run directory" in line


def _python(code: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )


def test_rosbags_is_imported_only_for_a_rosbag2_export(tiny_run, tmp_path):
    run_dir = tiny_run
    out = tmp_path / "csv"
    code = (
        "import sys; from typer.testing import CliRunner; from avtflock.cli import app\n"
        f"res = CliRunner().invoke(app, ['export', {str(run_dir)!r}, '--out', {str(out)!r}])\n"
        "assert res.exit_code == 0, res.output\n"
        "print('rosbags' in sys.modules, 'avtflock.io.rosbag2' in sys.modules)"
    )
    proc = _python(code)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False"]


def test_without_rosbags_the_export_says_what_to_install(tiny_run, tmp_path):
    run_dir = tiny_run
    code = (
        "import sys; sys.modules['rosbags'] = None\n"
        "from avtflock.cli import main; sys.argv = ['avtflock', 'export', "
        f"{str(run_dir)!r}, '--format', 'rosbag2', '--out', {str(tmp_path / 'b')!r}]; main()"
    )
    proc = _python(code)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "needs the rosbags package" in lines[0], proc.stderr


def test_refused_inputs_are_one_line_errors(tiny_run, tmp_path, monkeypatch):
    monkeypatch.setattr(rosbag2, "MAX_ROBOTS", 5)
    with pytest.raises(rosbag2.Rosbag2Error, match="6 robots; .* at most 5 robots"):
        rosbag2.export_rosbag2(tiny_run, tmp_path / "b")
    assert not (tmp_path / "b").exists()
    rep = tmp_path / "replay"
    rep.mkdir()
    (rep / "metrics.json").write_text("{}")
    (rep / "estimates.csv").write_text("estimator,t,robot,x\nraw,0.0,1,2.0\n")
    with pytest.raises(rosbag2.Rosbag2Error, match="expected columns estimator, t, robot"):
        rosbag2.export_rosbag2(rep, tmp_path / "b")
    header = "estimator,t,robot,x,y,mode,error\n"
    (rep / "estimates.csv").write_text(header + "raw,zero,1,2.0,3.0,gps,\n")
    with pytest.raises(rosbag2.Rosbag2Error, match="not a replay's estimates"):
        rosbag2.export_rosbag2(rep, tmp_path / "b")
    (rep / "estimates.csv").write_text(header + "raw,-1.5,1,2.0,3.0,gps,\n")
    with pytest.raises(rosbag2.Rosbag2Error, match=">= 0 s to be bag time stamps"):
        rosbag2.export_rosbag2(rep, tmp_path / "b")
    assert not (tmp_path / "b").exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
