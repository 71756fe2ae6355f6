"""Reading and writing ranging logs (avtflock.io.rangelog): the vendored libRSF log, the
avtflock range-log directory, round trips and every bad-input case."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from avtflock.errors import InputError
from avtflock.io.rangelog import (
    RangeLog,
    RangeLogError,
    load_log,
    read_librsf,
    read_rangelog,
    write_rangelog,
)

DATA = Path(__file__).parent / "data" / "librsf-indoor-uwb"
INPUT = DATA / "Indoor_UWB_Input.txt"
GT = DATA / "Indoor_UWB_GT.txt"

ARRAYS = (
    "ranges_t",
    "ranges_robot",
    "ranges_peer",
    "ranges_value",
    "ranges_peer_xy",
    "odom_t",
    "odom_robot",
    "odom_v",
    "odom_omega",
    "odom_heading",
    "gps_t",
    "gps_robot",
    "gps_xy",
    "truth_t",
    "truth_robot",
    "truth_xy",
    "truth_theta",
)


def assert_same_arrays(a: RangeLog, b: RangeLog) -> None:
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype, name
        assert x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), name


def raises_at(fn, *args, where: str, line: int | None, contains: str = "") -> str:
    """Call ``fn``; it must raise a one-line RangeLogError naming ``where`` (and ``line``)."""
    with pytest.raises(RangeLogError) as info:
        fn(*args)
    msg = str(info.value)
    assert isinstance(info.value, InputError)
    assert "\n" not in msg
    prefix = f"{where}:{line}:" if line is not None else f"{where}:"
    assert msg.startswith(prefix), msg
    assert contains in msg, msg
    return msg


# --------------------------------------------------------------------------------------------
# the vendored libRSF log


@pytest.fixture(scope="module")
def indoor() -> RangeLog:
    return read_librsf(INPUT)


def test_vendored_files_and_attribution_present() -> None:
    for name in ("Indoor_UWB_Input.txt", "Indoor_UWB_GT.txt", "LICENSE.txt", "readme.txt"):
        assert (DATA / name).is_file(), name
    attribution = (DATA / "ATTRIBUTION.md").read_text(encoding="utf-8")
    for fact in ("TUC-ProAut/libRSF", "datasets/Indoor_UWB", "d54801a", "Tim Pfeifer", "4.0"):
        assert fact in attribution
    assert "Attribution-ShareAlike 4.0" in (DATA / "LICENSE.txt").read_text(encoding="utf-8")


def test_librsf_counts_and_anchors(indoor: RangeLog) -> None:
    assert len(indoor.ranges_t) == 233
    assert len(indoor.odom_t) == 233
    assert len(indoor.truth_t) == 233
    assert indoor.has_truth
    assert indoor.robots == (0,)
    assert indoor.skipped == {}
    assert indoor.offset == 0.0
    assert indoor.anchors() == {
        105: (-0.02, -0.01),
        107: (-0.02, 2.365),
        108: (2.385, 2.36),
        109: (2.385, -0.005),
    }
    assert set(np.unique(indoor.ranges_peer).tolist()) == {105, 107, 108, 109}
    assert len(indoor.gps_t) == 0
    assert np.isnan(indoor.odom_heading).all()
    assert np.isnan(indoor.truth_theta).all()
    assert indoor.meta["format"] == "librsf"
    assert indoor.meta["wheel_base"] == 0.0785
    assert "odom2diff: wheel base 0.0785 m as printed" in indoor.notes
    for name in ("ranges_t", "odom_t", "truth_t"):
        t = getattr(indoor, name)
        assert np.all(np.diff(t) >= 0), name


def test_librsf_first_lines_as_printed(indoor: RangeLog) -> None:
    # range2 0.127943992614746 2.95522014829822 0.01 -0.02 -0.01 105 0
    assert indoor.ranges_t[0] == 0.127943992614746
    assert indoor.ranges_value[0] == 2.95522014829822
    assert indoor.ranges_peer[0] == 105
    assert tuple(indoor.ranges_peer_xy[0]) == (-0.02, -0.01)
    # point2 0.127943992614746 1.65205474853516 2.2191780090332 0 0 0 0
    assert indoor.truth_t[0] == 0.127943992614746
    assert tuple(indoor.truth_xy[0]) == (1.65205474853516, 2.2191780090332)


def test_librsf_odometry_hand_checked(indoor: RangeLog) -> None:
    lines = INPUT.read_text(encoding="utf-8").splitlines()
    odom = [line.split() for line in lines if line.startswith("odom2diff")]
    # pick the row where the wheels differ most, check it against the printed text
    i = max(range(len(odom)), key=lambda k: abs(float(odom[k][2]) - float(odom[k][3])))
    words = odom[i]
    t, right, left, base = float(words[1]), float(words[2]), float(words[3]), float(words[5])
    assert base == 0.0785
    assert indoor.odom_t[i] == t
    assert indoor.odom_v[i] == (right + left) / 2
    assert indoor.odom_omega[i] == (right - left) / 0.0785
    assert abs(indoor.odom_omega[i]) > 1.0  # a real turn, not a zero row


def test_librsf_truth_sibling_and_explicit(tmp_path: Path, indoor: RangeLog) -> None:
    explicit = read_librsf(INPUT, GT)
    assert_same_arrays(explicit, indoor)
    lone = tmp_path / "Run_Input.txt"
    lone.write_bytes(INPUT.read_bytes())
    no_truth = read_librsf(lone)
    assert not no_truth.has_truth
    assert no_truth.truth_xy.shape == (0, 2)
    assert len(no_truth.ranges_t) == 233


def test_librsf_skips_unknown_record_types(tmp_path: Path) -> None:
    path = tmp_path / "log.txt"
    path.write_text(
        "# a comment\n"
        "\n"
        "range2 0.1 1.0 0.01 0 0 1 0\n"
        "foo2 1.0 2 3\n"
        "range2 0.2 1.0 0.01 1 0 2 0\n"
        "foo2 1.0 2 3\n"
        "bar 7\n"
        "range2 0.3 1.0 0.01 0 1 3 0\n"
    )
    log = read_librsf(path)
    assert log.skipped == {"bar": 1, "foo2": 2}
    assert len(log.ranges_t) == 3
    assert len(log.odom_t) == 0
    assert not log.has_truth


# --------------------------------------------------------------------------------------------
# round trips


def test_round_trip_librsf_through_rangelog(tmp_path: Path, indoor: RangeLog) -> None:
    out = write_rangelog(indoor, tmp_path / "indoor")
    assert out == tmp_path / "indoor"
    back = read_rangelog(out)
    assert_same_arrays(indoor, back)
    assert back.offset == 0.0
    assert back.meta["source"] == indoor.source
    assert back.anchors() == indoor.anchors()
    meta = json.loads((out / "rangelog.json").read_text())
    assert meta == {
        "format": "avtflock-rangelog",
        "version": 1,
        "offset": 0.0,
        "source": indoor.source,
        "range_variance": 0.01,  # the libRSF log's stated variance, kept as a replay hint
    }
    # and a second write of what was read gives the same text
    again = write_rangelog(back, tmp_path / "again")
    for name in ("ranges.csv", "odometry.csv", "gps.csv", "truth.csv"):
        assert (again / name).read_text() == (out / name).read_text(), name


def synthetic_log(offset: float = 0.25) -> RangeLog:
    """Two robots, three anchors and a GPS robot (7) as peer; awkward floats."""
    rng = np.random.default_rng(3)
    n = 60
    robot = np.arange(n) % 2
    peer = np.array([100, 101, 102, 7])[(np.arange(n) // 2) % 4]
    xy = {100: (0.1, 0.2), 101: (1 / 3, -2e-17), 102: (5.0, 1e300)}
    peer_xy = np.array([xy.get(int(p), (np.nan, np.nan)) for p in peer])
    return RangeLog(
        source="synthetic",
        ranges_t=np.sort(rng.uniform(0, 10, n)),
        ranges_robot=robot,
        ranges_peer=peer,
        ranges_value=rng.uniform(0.1, 5, n),
        ranges_peer_xy=peer_xy,
        odom_t=np.arange(10) * 0.1,
        odom_robot=np.tile([0, 1], 5),
        odom_v=rng.normal(size=10),
        odom_omega=rng.normal(size=10),
        odom_heading=np.where(np.arange(10) % 3 == 0, np.nan, rng.normal(size=10)),
        gps_t=np.array([0.0, 1.0, 2.0]),
        gps_robot=np.array([7, 7, 7]),
        gps_xy=rng.normal(size=(3, 2)),
        truth_t=np.array([0.5, 0.5, 1.5]),
        truth_robot=np.array([0, 1, 0]),
        truth_xy=rng.normal(size=(3, 2)),
        truth_theta=np.array([0.1, np.nan, -3.0]),
        offset=offset,
    )


def test_round_trip_synthetic(tmp_path: Path) -> None:
    log = synthetic_log()
    back = read_rangelog(write_rangelog(log, tmp_path / "log"))
    assert_same_arrays(log, back)
    assert back.offset == 0.25
    assert back.robots == (0, 1)
    assert back.anchors() == {100: (0.1, 0.2), 101: (1 / 3, -2e-17), 102: (5.0, 1e300)}
    assert 7 not in back.anchors()
    # load_log dispatch: the directory, its rangelog.json, and a libRSF file
    assert_same_arrays(load_log(tmp_path / "log"), log)
    assert_same_arrays(load_log(tmp_path / "log" / "rangelog.json"), log)
    assert len(load_log(INPUT).ranges_t) == 233


def test_writer_removes_stale_truth(tmp_path: Path) -> None:
    log = synthetic_log()
    write_rangelog(log, tmp_path / "log")
    assert (tmp_path / "log" / "truth.csv").is_file()
    no_truth = RangeLog(
        source="s",
        ranges_t=log.ranges_t,
        ranges_robot=log.ranges_robot,
        ranges_peer=log.ranges_peer,
        ranges_value=log.ranges_value,
        ranges_peer_xy=log.ranges_peer_xy,
        gps_t=log.gps_t,
        gps_robot=log.gps_robot,
        gps_xy=log.gps_xy,
    )
    write_rangelog(no_truth, tmp_path / "log")
    assert not (tmp_path / "log" / "truth.csv").exists()
    back = read_rangelog(tmp_path / "log")
    assert not back.has_truth
    assert len(back.odom_t) == 0


# --------------------------------------------------------------------------------------------
# the range-log directory: small hand-written ones

RANGES_HEADER = "t,robot,peer,range,peer_x,peer_y\n"
GOOD_RANGES = [
    "0.0,0,1,1.5,0.0,0.0",
    "0.1,0,2,1.5,3.0,0.0",
    "0.2,0,3,1.5,0.0,3.0",
    "0.3,0,1,1.4,0.0,0.0",
]


def make_dir(
    tmp_path: Path,
    ranges: list[str] | None = None,
    meta: dict | str | None = None,
    extra: dict[str, str] | None = None,
) -> Path:
    d = tmp_path / "log"
    d.mkdir(parents=True, exist_ok=True)
    if meta is None:
        meta = {"format": "avtflock-rangelog", "version": 1, "offset": 0.0, "source": "hand"}
    text = meta if isinstance(meta, str) else json.dumps(meta, indent=2)
    (d / "rangelog.json").write_text(text)
    rows = GOOD_RANGES if ranges is None else ranges
    (d / "ranges.csv").write_text(RANGES_HEADER + "".join(r + "\n" for r in rows))
    for name, body in (extra or {}).items():
        (d / name).write_text(body)
    return d


def test_minimal_directory(tmp_path: Path) -> None:
    log = read_rangelog(make_dir(tmp_path))
    assert len(log.ranges_t) == 4
    assert log.robots == (0,)
    assert not log.has_truth
    assert log.odom_t.shape == (0,) and log.gps_xy.shape == (0, 2)
    assert log.anchors() == {1: (0.0, 0.0), 2: (3.0, 0.0), 3: (0.0, 3.0)}
    assert log.meta == {"format": "avtflock-rangelog", "version": 1, "source": "hand"}


def test_robots_interleave_and_are_sorted_by_time(tmp_path: Path) -> None:
    # robot 0's rows, then robot 1's: each robot's time goes forwards
    rows = [f"{t},0,{p},1.0,{p},0" for t, p in ((0.0, 1), (0.2, 2), (0.4, 3))]
    rows += [f"{t},1,{p},1.0,{p},0" for t, p in ((0.1, 1), (0.3, 2), (0.5, 3))]
    log = read_rangelog(make_dir(tmp_path, rows))
    assert log.ranges_t.tolist() == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    assert log.ranges_robot.tolist() == [0, 1, 0, 1, 0, 1]
    assert log.robots == (0, 1)


def test_blank_lines_and_spaces_read_like_the_fast_path(tmp_path: Path) -> None:
    clean = read_rangelog(make_dir(tmp_path / "a"))
    rows = [GOOD_RANGES[0], "", GOOD_RANGES[1], " 0.2, 0, 3, 1.5, 0.0, 3.0", GOOD_RANGES[3], ""]
    spaced = read_rangelog(make_dir(tmp_path / "b", rows))
    assert_same_arrays(clean, spaced)


def test_peer_with_gps_needs_no_position(tmp_path: Path) -> None:
    rows = GOOD_RANGES[:2] + ["0.2,0,9,2.0,,"]
    gps = "t,robot,x,y\n0.0,9,1.0,2.0\n"
    log = read_rangelog(make_dir(tmp_path, rows, extra={"gps.csv": gps}))
    assert np.isnan(log.ranges_peer_xy[2]).all()
    assert log.anchors() == {1: (0.0, 0.0), 2: (3.0, 0.0)}
    assert log.robots == (0,)  # robot 9 only has GPS


def test_unknown_heading_and_theta_are_nan(tmp_path: Path) -> None:
    odom = "t,robot,v,omega,heading\n0.0,0,0.1,0.0,\n0.1,0,0.1,0.0,1.5\n"
    truth = "t,robot,x,y,theta\n0.0,0,1.0,1.0,\n"
    log = read_rangelog(make_dir(tmp_path, extra={"odometry.csv": odom, "truth.csv": truth}))
    assert np.isnan(log.odom_heading[0]) and log.odom_heading[1] == 1.5
    assert log.has_truth and np.isnan(log.truth_theta[0])


# --------------------------------------------------------------------------------------------
# bad input: libRSF


def test_librsf_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope_Input.txt"
    raises_at(read_librsf, path, where=str(path), line=None, contains="no such file")
    raises_at(load_log, path, where=str(path), line=None, contains="no such file")
    raises_at(read_librsf, INPUT, tmp_path / "gt.txt", where=str(tmp_path / "gt.txt"), line=None)


@pytest.mark.parametrize(
    ("bad", "contains"),
    [
        ("range2 0.2 1.0 0.01 1 0 2", "7 fields"),
        ("range2 0.2 1.0 0.01 1 0 2 0 9", "7 fields"),
        ("range2 0.2 one 0.01 1 0 2 0", "'one' is not a number"),
        ("range2 0.2 1.0 0.01 1 0 2.5 0", "anchor id '2.5' is not an integer"),
        ("odom2diff 0.2 0.1 0.1 0 0.08 0 0", "8 fields"),
        ("odom2diff 0.2 0.1 0.1 0 0 0 0 0", "wheel base"),
        ("point2 0.2 x 0 0 0 0 0", "'x' is not a number"),
    ],
)
def test_librsf_malformed_line(tmp_path: Path, bad: str, contains: str) -> None:
    path = tmp_path / "log.txt"
    path.write_text("range2 0.1 1.0 0.01 0 0 1 0\n\n" + bad + "\nrange2 0.3 1.0 0.01 0 1 3 0\n")
    raises_at(read_librsf, path, where=str(path), line=3, contains=contains)


def test_librsf_time_backwards(tmp_path: Path) -> None:
    path = tmp_path / "log.txt"
    path.write_text(
        "range2 0.1 1.0 0.01 0 0 1 0\n"
        "odom2diff 0.05 0.1 0.1 0 0.08 0 0 0\n"  # other record type: its own order
        "range2 0.3 1.0 0.01 1 0 2 0\n"
        "range2 0.2 1.0 0.01 0 1 3 0\n"
    )
    raises_at(read_librsf, path, where=str(path), line=4, contains="time goes backwards")


@pytest.mark.parametrize("value", ["0", "-1.0", "nan", "inf"])
def test_librsf_bad_range(tmp_path: Path, value: str) -> None:
    path = tmp_path / "log.txt"
    path.write_text(
        "range2 0.1 1.0 0.01 0 0 1 0\n"
        f"range2 0.2 {value} 0.01 1 0 2 0\n"
        "range2 0.3 1.0 0.01 0 1 3 0\n"
    )
    raises_at(read_librsf, path, where=str(path), line=2, contains="range")


def test_librsf_fewer_than_three_anchors(tmp_path: Path) -> None:
    path = tmp_path / "log.txt"
    path.write_text(
        "range2 0.1 1.0 0.01 0 0 1 0\nrange2 0.2 1.0 0.01 1 0 2 0\nrange2 0.3 1.0 0.01 0 0 1 0\n"
    )
    msg = raises_at(read_librsf, path, where=str(path), line=1, contains="robot 0")
    assert "only 2 distinct" in msg


def test_librsf_not_a_librsf_file(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    path.write_text("t,robot,peer,range\n0.1,0,1,1.0\n")
    raises_at(read_librsf, path, where=str(path), line=None, contains="no range2 record")


def test_librsf_binary_file(tmp_path: Path) -> None:
    path = tmp_path / "log.bin"
    path.write_bytes(b"range2 \xff\xfe\n")
    raises_at(read_librsf, path, where=str(path), line=None, contains="UTF-8")


# --------------------------------------------------------------------------------------------
# bad input: the range-log directory


def test_rangelog_missing_directory_and_files(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    raises_at(read_rangelog, missing, where=str(missing), line=None, contains="no such")
    raises_at(load_log, missing, where=str(missing), line=None, contains="no such")
    d = make_dir(tmp_path)
    (d / "ranges.csv").unlink()
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=None, contains="no such file")


def test_rangelog_directory_without_json(tmp_path: Path) -> None:
    d = make_dir(tmp_path)
    (d / "rangelog.json").unlink()
    raises_at(read_rangelog, d, where=str(d), line=None, contains="rangelog.json")
    raises_at(load_log, d, where=str(d), line=None, contains="rangelog.json")


@pytest.mark.parametrize(
    ("meta", "line", "contains"),
    [
        ('{\n  "format": "other",\n  "version": 1\n}', 2, "format 'other'"),
        ('{\n  "format": "avtflock-rangelog",\n  "version": 2\n}', 3, "version 2"),
        ('{"format": "avtflock-rangelog", "version": true}', 1, "version True"),
        ('{"format": "avtflock-rangelog", "version": 1, "offset": -1}', 1, "offset -1"),
        ('{"format": "avtflock-rangelog", "version": 1, "offset": "x"}', 1, "offset 'x'"),
        ('{\n  "format": "avtflock-rangelog",\n  "version": 1,\n}', 4, "not valid JSON"),
        ("[1, 2]", 1, "not a JSON object"),
    ],
)
def test_rangelog_json_of_other_format(tmp_path: Path, meta: str, line: int, contains: str) -> None:
    d = make_dir(tmp_path, meta=meta)
    raises_at(read_rangelog, d, where=str(d / "rangelog.json"), line=line, contains=contains)


@pytest.mark.parametrize(
    ("bad", "contains"),
    [
        ("0.05,0,2,1.5,3.0", "5 fields, expected 6"),
        ("0.05,0,2,1.5,3.0,0.0,7", "7 fields, expected 6"),
        ("0.05,0,2,far,3.0,0.0", "range 'far' is not a number"),
        ("0.05,zero,2,1.5,3.0,0.0", "robot 'zero' is not an integer"),
        ("0.05,0,2.5,1.5,3.0,0.0", "peer '2.5' is not an integer"),
        ("nan,0,2,1.5,3.0,0.0", "t 'nan' is not a finite number"),
        ("0.05,0,2,1.5,inf,0.0", "peer_x 'inf' is infinite"),
        ("0.05,0,2,1.5,3.0,", "both be given or both be empty"),
    ],
)
def test_rangelog_malformed_line(tmp_path: Path, bad: str, contains: str) -> None:
    rows = GOOD_RANGES[:1] + [bad] + GOOD_RANGES[1:]
    d = make_dir(tmp_path, rows)
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=3, contains=contains)


def test_rangelog_bad_header(tmp_path: Path) -> None:
    d = make_dir(tmp_path)
    (d / "ranges.csv").write_text("t,robot,peer,range\n0.0,0,1,1.5\n")
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=1, contains="header")
    (d / "ranges.csv").write_text("")
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=1, contains="header")


def test_rangelog_malformed_other_tables(tmp_path: Path) -> None:
    odom = "t,robot,v,omega,heading\n0.0,0,0.1,0.0,\n0.1,0,fast,0.0,\n"
    d = make_dir(tmp_path, extra={"odometry.csv": odom})
    raises_at(read_rangelog, d, where=str(d / "odometry.csv"), line=3, contains="v 'fast'")
    (d / "odometry.csv").unlink()
    (d / "gps.csv").write_text("t,robot,x,y\n0.0,9,1.0\n")
    raises_at(read_rangelog, d, where=str(d / "gps.csv"), line=2, contains="3 fields")
    (d / "gps.csv").unlink()
    (d / "truth.csv").write_text("t,robot,x,y,theta\n0.0,0,1.0,,\n")
    raises_at(read_rangelog, d, where=str(d / "truth.csv"), line=2, contains="y '' is not")


def test_rangelog_time_backwards(tmp_path: Path) -> None:
    rows = GOOD_RANGES[:2] + ["0.15,1,1,1.0,0,0", "0.05,0,3,1.5,0.0,3.0"]
    d = make_dir(tmp_path, rows)
    msg = raises_at(
        read_rangelog, d, where=str(d / "ranges.csv"), line=5, contains="time goes backwards"
    )
    assert "robot 0" in msg and "line 3" in msg
    odom = "t,robot,v,omega,heading\n1.0,0,0.1,0.0,\n0.5,0,0.1,0.0,\n"
    d = make_dir(tmp_path, extra={"odometry.csv": odom})
    raises_at(read_rangelog, d, where=str(d / "odometry.csv"), line=3, contains="backwards")


@pytest.mark.parametrize("value", ["0", "-0.5", "nan", "inf"])
def test_rangelog_bad_range(tmp_path: Path, value: str) -> None:
    rows = GOOD_RANGES[:2] + [f"0.15,0,2,{value},3.0,0.0"] + GOOD_RANGES[2:]
    d = make_dir(tmp_path, rows)
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=4, contains="range")


def test_rangelog_unknown_anchor(tmp_path: Path) -> None:
    rows = GOOD_RANGES + ["0.4,0,42,2.0,,", "0.5,0,42,2.0,,"]
    d = make_dir(tmp_path, rows)
    msg = raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=6, contains="anchor 42")
    assert "unknown" in msg


def test_rangelog_fewer_than_three_peers(tmp_path: Path) -> None:
    rows = GOOD_RANGES + ["0.4,5,1,2.0,0.0,0.0", "0.5,5,2,2.0,3.0,0.0"]
    d = make_dir(tmp_path, rows)
    raises_at(read_rangelog, d, where=str(d / "ranges.csv"), line=6, contains="robot 5")


def test_rangelog_robot_with_odometry_but_no_ranges(tmp_path: Path) -> None:
    odom = "t,robot,v,omega,heading\n0.0,0,0.1,0.0,\n0.0,4,0.1,0.0,\n"
    d = make_dir(tmp_path, extra={"odometry.csv": odom})
    msg = raises_at(read_rangelog, d, where=str(d / "odometry.csv"), line=3, contains="robot 4")
    assert "only 0 distinct" in msg


def test_load_log_truth_only_for_librsf(tmp_path: Path) -> None:
    d = make_dir(tmp_path)
    raises_at(load_log, d, GT, where=str(d), line=None, contains="libRSF")


# --------------------------------------------------------------------------------------------
# one definition of the directory's tables


def test_the_docstring_lists_exactly_the_tables_columns() -> None:
    """The module docstring (the format's user documentation) names every table of the
    directory with its header, in the order the reader and the writer use (``_TABLES``)."""
    import re

    from avtflock.io import rangelog

    pattern = r"^``(\w+\.csv)``(?: \(optional\))?\n\s+header ``([^`]+)``"
    documented = re.findall(pattern, rangelog.__doc__, flags=re.M)
    assert documented == [
        (name, ",".join(c.name for c in cols)) for name, cols in rangelog._TABLES.items()
    ]


def test_the_tables_hold_every_array_of_a_log_once(tmp_path: Path) -> None:
    """Every array field of RangeLog is written by exactly one table ((n, 2) fields by two
    columns, parts 0 and 1), ids as integer columns; and the writer's headers are the
    table definitions."""
    from avtflock.io import rangelog

    columns = [c for cols in rangelog._TABLES.values() for c in cols]
    assert sorted({c.field for c in columns}) == sorted(ARRAYS)
    log = synthetic_log()
    for c in columns:
        arr = getattr(log, c.field)
        assert (c.kind == "i") == (arr.dtype == np.int64), c
        assert [d.part for d in columns if d.field == c.field] == (
            [None] if arr.ndim == 1 else [0, 1]
        ), c
    d = write_rangelog(log, tmp_path / "log")
    for name, cols in rangelog._TABLES.items():
        header = (d / name).read_text().split("\n", 1)[0]
        assert header == ",".join(c.name for c in cols), name
