"""Exports of a run: tidy CSV files that round-trip, an MCAP file read back with `mcap`."""

from __future__ import annotations

import csv
import json
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from helpers import invoke, one_error_line

from avtflock.io import export
from avtflock.io.config import load_scenario
from avtflock.io.rundir import load_run, save_run
from avtflock.sim.engine import simulate
from avtflock.sim.results import SERIES_KEYS


def _run(tmp_path_factory, name: str, overrides: dict) -> Path:
    out = tmp_path_factory.mktemp(name)
    save_run(simulate(load_scenario("paper", overrides), seed=2), out)
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """12 s of the paper scenario; robot 6 never has GPS, robot 3 loses it at 6 s."""
    return _run(
        tmp_path_factory,
        "exprun",
        {
            "simulation.duration": 12.0,
            "simulation.settle_time": 2.0,
            "sensors.gps.lost_at": {"3": 6.0},
        },
    )


@pytest.fixture(scope="module")
def result(run_dir):
    return load_run(run_dir)


@pytest.fixture(scope="module")
def result_all_gps(tmp_path_factory):
    """Every robot has GPS all the time, no obstacle."""
    d = _run(
        tmp_path_factory,
        "expgps",
        {
            "simulation.duration": 3.0,
            "simulation.settle_time": 1.0,
            "sensors.gps.never": [],
            "sensors.gps.lost_at": {},
            "obstacles.circles": [],
        },
    )
    return load_run(d)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --- CSV -----------------------------------------------------------------------------------


def test_csv_round_trips_into_the_same_arrays(result, tmp_path):
    paths = export.export_csv(result, tmp_path)
    assert [p.name for p in paths] == list(export.CSV_FILES)
    back = export.read_csv(tmp_path)
    assert set(back) == set(SERIES_KEYS)
    for key, value in result.series().items():
        assert back[key].dtype == value.dtype, key
        np.testing.assert_array_equal(back[key], value, err_msg=key)


def test_csv_is_tidy_long_format_with_1_based_robots(result, tmp_path):
    export.export_csv(result, tmp_path)
    n_t, n = result.gps.shape
    poses = _rows(tmp_path / "poses.csv")
    assert list(poses[0]) == ["t", "robot", "x", "y", "theta", "gps", "mode"]
    assert len(poses) == n_t * n
    assert {r["robot"] for r in poses} == {str(i) for i in range(1, n + 1)}
    assert {r["mode"] for r in poses} <= {"gps", "multilateration", "dead_reckoning"}
    # robot 6 never has GPS
    assert all(r["gps"] == "0" for r in poses if r["robot"] == "6")
    assert list(_rows(tmp_path / "beliefs.csv")[0]) == ["t", "robot", "x", "y"]
    assert list(_rows(tmp_path / "commands.csv")[0]) == ["t", "robot", "ux", "uy", "v", "omega"]
    ref = _rows(tmp_path / "reference.csv")
    assert list(ref[0]) == ["t", "x", "y"] and len(ref) == n_t
    ranges = _rows(tmp_path / "ranges.csv")
    assert list(ranges[0]) == ["t", "robot", "anchor", "measured", "filtered"]
    # one row per existing reading only; readers are the GPS-denied robots 3 and 6
    assert len(ranges) == int(np.isfinite(result.range_measured).sum())
    assert {r["robot"] for r in ranges} == {"3", "6"}
    assert all(r["measured"] != "" for r in ranges)


def test_csv_of_a_run_without_gps_denied_robot(result_all_gps, tmp_path):
    export.export_csv(result_all_gps, tmp_path)
    assert _rows(tmp_path / "ranges.csv") == []
    back = export.read_csv(tmp_path)
    np.testing.assert_array_equal(back["range_measured"], result_all_gps.range_measured)
    np.testing.assert_array_equal(back["q_true"], result_all_gps.q_true)


def test_read_csv_rejects_other_directories(tmp_path):
    with pytest.raises(export.ExportError, match="missing"):
        export.read_csv(tmp_path)


# --- MCAP ----------------------------------------------------------------------------------


def _read_mcap(path: Path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        messages = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=False)]
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return messages, summary, metadata, attachments


@pytest.fixture(scope="module")
def mcap_file(result, tmp_path_factory) -> Path:
    return export.export_mcap(result, tmp_path_factory.mktemp("mcap") / "run.mcap")


def test_mcap_message_counts_match_the_run(result, mcap_file):
    messages, summary, _, _ = _read_mcap(mcap_file)
    counts = Counter(c.topic for _, c, _ in messages)
    n_t = result.t.size
    no_gps = ~result.gps
    has_range = np.isfinite(result.range_measured).any(axis=2)
    expected = {"/reference": n_t, "/scene": 1}
    for i in range(result.n_robots):
        expected[f"/robot_{i + 1}/pose"] = n_t
        expected[f"/robot_{i + 1}/gps"] = n_t
        if no_gps[:, i].any():
            expected[f"/robot_{i + 1}/estimate"] = int(no_gps[:, i].sum())
        if has_range[:, i].any():
            expected[f"/robot_{i + 1}/ranges"] = int(has_range[:, i].sum())
    assert dict(counts) == expected == export.mcap_topics(result)
    assert {"/robot_3/estimate", "/robot_6/estimate", "/robot_6/ranges"} <= set(counts)
    assert "/robot_1/estimate" not in counts
    assert summary.statistics.message_count == sum(expected.values())


def test_mcap_timestamps_are_t_in_nanoseconds(result, mcap_file):
    messages, summary, _, _ = _read_mcap(mcap_file)
    ns = np.round(result.t * 1e9).astype(np.int64)
    by_topic: dict[str, list[int]] = {}
    for _, c, m in messages:
        assert m.publish_time == m.log_time
        by_topic.setdefault(c.topic, []).append(m.log_time)
    assert by_topic["/robot_1/pose"] == ns.tolist()
    assert by_topic["/reference"] == ns.tolist()
    assert by_topic["/robot_3/estimate"] == ns[~result.gps[:, 2]].tolist()
    assert summary.statistics.message_start_time == ns[0]
    assert summary.statistics.message_end_time == ns[-1]
    log_times = [m.log_time for _, _, m in messages]  # file order
    assert log_times == sorted(log_times)


def test_mcap_message_content(result, mcap_file):
    messages, _, metadata, attachments = _read_mcap(mcap_file)
    k = result.t.size // 2
    ns = int(round(result.t[k] * 1e9))
    at_k = {c.topic: (s, c, json.loads(m.data)) for s, c, m in messages if m.log_time == ns}
    schema, channel, pose = at_k["/robot_2/pose"]
    assert schema.name == "foxglove.PoseInFrame" and schema.encoding == "jsonschema"
    assert channel.message_encoding == "json"
    assert pose["frame_id"] == "world"
    assert pose["timestamp"] == {"sec": ns // 10**9, "nsec": ns % 10**9}
    assert pose["pose"]["position"]["x"] == result.q_true[k, 1, 0]
    assert pose["pose"]["position"]["y"] == result.q_true[k, 1, 1]
    o = pose["pose"]["orientation"]
    yaw = 2 * np.arctan2(o["z"], o["w"])  # rotation about z, compared modulo 2π
    assert np.cos(yaw - result.theta[k, 1]) == pytest.approx(1.0)
    assert np.sin(yaw - result.theta[k, 1]) == pytest.approx(0.0, abs=1e-9)
    est = at_k["/robot_6/estimate"][2]["pose"]["position"]
    assert (est["x"], est["y"]) == tuple(result.q_belief[k, 5])
    gps = at_k["/robot_6/gps"][2]
    assert gps["available"] is False and gps["robot"] == 6
    ranges = at_k["/robot_6/ranges"][2]
    assert at_k["/robot_6/ranges"][0].name == "avtflock.Ranges"
    anchors = [r["anchor"] for r in ranges["readings"]]
    assert anchors == (np.flatnonzero(np.isfinite(result.range_measured[k, 5])) + 1).tolist()
    for r in ranges["readings"]:
        assert r["measured"] == result.range_measured[k, 5, r["anchor"] - 1]
        assert r["filtered"] == result.range_filtered[k, 5, r["anchor"] - 1]
    ref = at_k["/reference"][2]["pose"]["position"]
    assert (ref["x"], ref["y"]) == tuple(result.q_ref[k])
    assert metadata["avtflock"]["scenario"] == "paper"
    assert json.loads(metadata["metrics"]["n_robots"]) == result.n_robots
    assert b"[simulation]" in attachments["scenario.toml"]
    scene = json.loads(next(m.data for _, c, m in messages if c.topic == "/scene"))
    assert len(scene["entities"][0]["cylinders"]) == 1  # the paper's obstacle


def test_mcap_of_a_run_without_gps_denied_robot(result_all_gps, tmp_path):
    path = export.export_mcap(result_all_gps, tmp_path / "a.mcap")
    messages, _, _, _ = _read_mcap(path)
    topics = {c.topic for _, c, _ in messages}
    assert not any(t.endswith(("/estimate", "/ranges")) for t in topics)
    assert "/robot_6/pose" in topics


# --- CLI -----------------------------------------------------------------------------------


_cli = invoke
_one_error_line = one_error_line


def test_cli_export_csv_and_mcap(run_dir, tmp_path):
    res = _cli("export", str(run_dir), "--format", "csv", "--out", str(tmp_path / "c"))
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == sorted(export.CSV_FILES)
    res = _cli("export", str(run_dir), "--format", "mcap")
    assert res.exit_code == 0, res.output
    assert (run_dir / "export" / "run.mcap").is_file()


def test_cli_export_errors(run_dir, tmp_path):
    assert "--format 'xls'" in _one_error_line(_cli("export", str(run_dir), "--format", "xls"))
    assert "no such run directory" in _one_error_line(_cli("export", str(tmp_path / "nope")))
    old = tmp_path / "old"
    shutil.copytree(run_dir, old)
    (old / "timeseries.npz").unlink()
    assert "missing timeseries.npz" in _one_error_line(_cli("export", str(old)))
    with np.load(run_dir / "timeseries.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["format_version"] = np.array(7)
    with open(old / "timeseries.npz", "wb") as fh:
        np.savez_compressed(fh, **arrays)
    line = _one_error_line(_cli("export", str(old), "--format", "mcap"))
    assert "format version 7" in line
