"""Recorded ranging logs, read for ``avtflock replay`` (estimators replayed on logged ranges).

Two input formats are read into one in-memory container, :class:`RangeLog`; one is written.
Every bad log raises :class:`RangeLogError` (an :class:`~avtflock.errors.InputError`: one line
on stderr, exit code 2) whose message starts with ``<file>:<line>:`` when a line is to blame.

The libRSF text format (:func:`read_librsf`)
--------------------------------------------

The format of the libRSF project (TUC-ProAut/libRSF), for example its ``Indoor_UWB`` data set.
One measurement per line, fields separated by white space, the first field its record type.
Blank lines and lines starting with ``#`` are ignored. Columns after the type:

=============  ==========================================================================
``range2``     time [s], range [m], range variance [m²], anchor x [m], anchor y [m],
               anchor id (integer), SNR — 7 fields
``odom2diff``  time [s], right wheel speed [m/s], left wheel speed [m/s], lateral speed
               [m/s], wheel base [m], then three variances — 8 fields
``point2``     time [s], x [m], y [m], then a 2×2 covariance in row-major order (ground
               truth, usually in the ``_GT`` file) — 7 fields
=============  ==========================================================================

Any other record type is skipped and counted in :attr:`RangeLog.skipped`. Everything belongs
to robot 0. Odometry becomes v = (right + left) / 2 and ω = (right − left) / wheel base (the
left/right convention and the wheel base as printed; a note says which wheel base), with the
heading unknown (NaN: no compass). The range variance, the SNR, the lateral speed and the
variances are not kept. Ground truth has no heading (θ NaN). The offset is 0. The ground
truth comes from ``truth_path``, or when that is not given and the input file's name contains
``_Input``, from the sibling file whose name has ``_GT`` in its place, if it exists.

Times must not decrease within one record type of one file (the libRSF files list all
``range2`` records, then all ``odom2diff`` records, each in time order).

The avtflock range-log format (:func:`read_rangelog`, :func:`write_rangelog`)
-----------------------------------------------------------------------------

A directory holding:

``rangelog.json``
    ``{"format": "avtflock-rangelog", "version": 1, "offset": <m>, "source": "<text>"}``;
    ``offset`` is the distance l [m] of the offset point the positions refer to (0 for a
    real robot's centre); ``source`` says where the data came from. Optional keys, what the
    robots knew (written by ``avtflock export --format rangelog``): ``start`` (robot id →
    ``[x, y]`` or ``[x, y, heading]``, where it starts; default: its first truth point),
    ``gps_timeout`` (s: a GPS fix is current for this long; default 1.5 × the median interval
    between fixes), ``integrator`` (``"euler"`` or ``"rk4"``, of the dead reckoning),
    ``range_variance`` (m², the ranges' stated variance) and ``gps_std`` (m).
``ranges.csv``
    header ``t,robot,peer,range,peer_x,peer_y``: time [s], measuring robot id (integer),
    peer or anchor id (integer), range [m] (> 0), the peer's position [m] as the robot knows
    it (both empty when not given, e.g. for a peer whose position is in ``gps.csv``).
``odometry.csv`` (optional)
    header ``t,robot,v,omega,heading``: time [s], robot id, forward speed [m/s], turn rate
    [rad/s], heading [rad] (empty = unknown).
``gps.csv`` (optional)
    header ``t,robot,x,y``: time [s], robot id, position [m] of a robot that knows it.
``truth.csv`` (optional)
    header ``t,robot,x,y,theta``: time [s], robot id, true position [m], true heading
    [rad] (empty = unknown).

Comma separated, one header line naming exactly these columns in this order, no quoting.
Floats are written with ``repr`` (shortest text that reads back to the same float), so a
log round-trips exactly. Within a file, a robot's times must not decrease (rows of different
robots may interleave in any way); on reading, every table is sorted by time (stable).

Checks on both formats
----------------------

A range must be finite and > 0; times and the other numbers must be finite (except the
fields that may be unknown). A peer that has no position on any of its range rows and never
appears in the GPS table is an unknown anchor (error at its first range). Every robot without
GPS must hear at least three distinct peers. A missing ground truth is not an error
(:attr:`RangeLog.has_truth` is False).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.io._logparse import Column as _Column
from avtflock.io._logparse import RangeLogError
from avtflock.io._logparse import parse_librsf as _parse_librsf
from avtflock.io._logparse import read_csv_fast as _read_csv_fast
from avtflock.io._logparse import read_csv_slow as _read_csv_slow
from avtflock.io._logparse import table as _table
from avtflock.io.config import read_text_file

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "RangeLog",
    "RangeLogError",
    "load_log",
    "read_librsf",
    "read_rangelog",
    "write_rangelog",
]

FORMAT = "avtflock-rangelog"
FORMAT_VERSION = 1
MIN_PEERS = 3

_META_NAME = "rangelog.json"
#: Optional keys of ``rangelog.json`` that tell a replay what the robots knew (module docstring).
HINTS = ("start", "gps_timeout", "integrator", "range_variance", "gps_std")


#: The tables of the range-log directory (module docstring), in the order they are written:
#: their columns in header order. The one definition the reader, the writer and the
#: :class:`RangeLog` field lists below follow.
_TABLES: dict[str, tuple[_Column, ...]] = {
    "ranges.csv": (
        _Column("t", "f", "ranges_t"),
        _Column("robot", "i", "ranges_robot"),
        _Column("peer", "i", "ranges_peer"),
        _Column("range", "f", "ranges_value"),
        _Column("peer_x", "o", "ranges_peer_xy", 0),
        _Column("peer_y", "o", "ranges_peer_xy", 1),
    ),
    "odometry.csv": (
        _Column("t", "f", "odom_t"),
        _Column("robot", "i", "odom_robot"),
        _Column("v", "f", "odom_v"),
        _Column("omega", "f", "odom_omega"),
        _Column("heading", "o", "odom_heading"),
    ),
    "gps.csv": (
        _Column("t", "f", "gps_t"),
        _Column("robot", "i", "gps_robot"),
        _Column("x", "f", "gps_xy", 0),
        _Column("y", "f", "gps_xy", 1),
    ),
    "truth.csv": (
        _Column("t", "f", "truth_t"),
        _Column("robot", "i", "truth_robot"),
        _Column("x", "f", "truth_xy", 0),
        _Column("y", "f", "truth_xy", 1),
        _Column("theta", "o", "truth_theta"),
    ),
}
#: The table written only when the log has ground truth.
_TRUTH_TABLE = "truth.csv"

# the RangeLog array fields, per table ("ranges", "odom", "gps", "truth": the fields' prefix)
_GROUPS = {
    cols[0].field.split("_")[0]: tuple(dict.fromkeys(c.field for c in cols))
    for cols in _TABLES.values()
}
_ALL_COLUMNS = [c for cols in _TABLES.values() for c in cols]
_INT_FIELDS = tuple(dict.fromkeys(c.field for c in _ALL_COLUMNS if c.kind == "i"))
_FLOAT_FIELDS = tuple(dict.fromkeys(c.field for c in _ALL_COLUMNS if c.kind != "i"))
_XY_FIELDS = tuple(dict.fromkeys(c.field for c in _ALL_COLUMNS if c.part is not None))


def _empty() -> np.ndarray:
    return np.empty(0, dtype=np.float64)


def _empty_int() -> np.ndarray:
    return np.empty(0, dtype=np.int64)


def _empty_xy() -> np.ndarray:
    return np.empty((0, 2), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class RangeLog:
    """A recorded ranging log in memory (module docstring for the meaning of each column).

    Every table is sorted by time (stable); arrays are read-only numpy arrays, ids ``int64``,
    everything else ``float64``; NaN marks a value that is not known.
    """

    source: str
    ranges_t: np.ndarray
    ranges_robot: np.ndarray
    ranges_peer: np.ndarray
    ranges_value: np.ndarray
    ranges_peer_xy: np.ndarray
    odom_t: np.ndarray = field(default_factory=_empty)
    odom_robot: np.ndarray = field(default_factory=_empty_int)
    odom_v: np.ndarray = field(default_factory=_empty)
    odom_omega: np.ndarray = field(default_factory=_empty)
    odom_heading: np.ndarray = field(default_factory=_empty)
    gps_t: np.ndarray = field(default_factory=_empty)
    gps_robot: np.ndarray = field(default_factory=_empty_int)
    gps_xy: np.ndarray = field(default_factory=_empty_xy)
    truth_t: np.ndarray = field(default_factory=_empty)
    truth_robot: np.ndarray = field(default_factory=_empty_int)
    truth_xy: np.ndarray = field(default_factory=_empty_xy)
    truth_theta: np.ndarray = field(default_factory=_empty)
    offset: float = 0.0
    skipped: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in _FLOAT_FIELDS + _INT_FIELDS:
            dtype = np.int64 if name in _INT_FIELDS else np.float64
            arr = np.array(getattr(self, name), dtype=dtype)  # a copy: the log owns it
            if name in _XY_FIELDS:
                arr = arr.reshape(-1, 2)
            elif arr.ndim != 1:
                raise ValueError(f"RangeLog.{name} must be one-dimensional")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        for group, names in _GROUPS.items():
            lengths = {len(getattr(self, n)) for n in names}
            if len(lengths) != 1:
                raise ValueError(f"RangeLog: the {group} arrays differ in length")
        object.__setattr__(self, "offset", float(self.offset))
        object.__setattr__(self, "notes", tuple(self.notes))

    @property
    def robots(self) -> tuple[int, ...]:
        """Sorted ids of the robots that measure ranges or odometry."""
        ids = np.union1d(self.ranges_robot, self.odom_robot)
        return tuple(int(i) for i in ids)

    @property
    def has_truth(self) -> bool:
        """Whether the log has ground-truth positions."""
        return len(self.truth_t) > 0

    def anchors(self) -> dict[int, tuple[float, float]]:
        """Peers with a fixed position: id → (x, y), for the peers that never appear in the
        GPS table, at their first range row that gives a position."""
        known = np.all(np.isfinite(self.ranges_peer_xy), axis=1)
        fixed = known & ~np.isin(self.ranges_peer, self.gps_robot)
        ids, first = np.unique(self.ranges_peer[fixed], return_index=True)
        xy = self.ranges_peer_xy[fixed][first]
        return {int(i): (float(p[0]), float(p[1])) for i, p in zip(ids, xy, strict=True)}


# --------------------------------------------------------------------------------------------
# checks shared by both readers


def _check_times(
    where: str, t: np.ndarray, key: np.ndarray, lines: np.ndarray, what: str = "robot"
) -> None:
    """Raise at the first row whose time is earlier than the previous row of the same key."""
    if len(t) < 2:
        return
    order = np.argsort(key, kind="stable")
    ts, ks = t[order], key[order]
    back = np.flatnonzero((ts[1:] < ts[:-1]) & (ks[1:] == ks[:-1]))
    if len(back):
        # the earliest such line in file order
        rows = order[back + 1]
        row = rows[np.argmin(lines[rows])]
        prev = order[back[np.argmin(lines[rows])]]
        raise RangeLogError(
            f"{where}:{lines[row]}: time goes backwards ({float(t[row])!r} s after "
            f"{float(t[prev])!r} s at line {lines[prev]} for {what} {key[row]})"
        )


def _check_ranges(where: str, value: np.ndarray, lines: np.ndarray) -> None:
    bad = np.flatnonzero(~(np.isfinite(value) & (value > 0)))
    if len(bad):
        i = bad[0]
        raise RangeLogError(
            f"{where}:{lines[i]}: range {float(value[i])!r} m is not a positive number"
        )


def _check_peers(
    where: str,
    robot: np.ndarray,
    peer: np.ndarray,
    peer_xy: np.ndarray,
    lines: np.ndarray,
    gps_robot: np.ndarray,
    odom_robot: np.ndarray,
    odom_where: str,
    odom_lines: np.ndarray,
) -> None:
    """Unknown anchors, and robots without GPS hearing fewer than three peers."""
    known = np.all(np.isfinite(peer_xy), axis=1) | np.isin(peer, gps_robot)
    ids, first = np.unique(peer, return_index=True)
    has_pos = np.isin(ids, peer[known])
    if not has_pos.all():
        rows = first[~has_pos]
        i = rows[np.argmin(lines[rows])]
        raise RangeLogError(
            f"{where}:{lines[i]}: unknown anchor {peer[i]}: no position given for it and it "
            "is not a robot with GPS"
        )
    robots = np.union1d(robot, odom_robot)
    for r in robots[~np.isin(robots, gps_robot)]:
        rows = np.flatnonzero(robot == r)
        heard = np.unique(peer[rows])
        if len(heard) >= MIN_PEERS:
            continue
        if len(rows):
            loc = f"{where}:{lines[rows[0]]}"
        else:
            loc = f"{odom_where}:{odom_lines[np.flatnonzero(odom_robot == r)[0]]}"
        listed = ", ".join(str(p) for p in heard) or "none"
        raise RangeLogError(
            f"{loc}: robot {r} has no GPS and hears only {len(heard)} distinct "
            f"anchors/peers ({listed}); at least {MIN_PEERS} are needed"
        )


def _sorted_by_time(t: np.ndarray) -> np.ndarray:
    return np.argsort(t, kind="stable")


# --------------------------------------------------------------------------------------------
# libRSF


def read_librsf(input_path: str | Path, truth_path: str | Path | None = None) -> RangeLog:
    """Read a libRSF log (format in the module docstring), with its ground truth from
    ``truth_path`` or else from the ``_GT`` sibling of an ``_Input`` file, if there is one.

    Ranges and odometry come from the input file; ``point2`` records from either file are
    ground truth (other record types of the truth file are skipped and counted too)."""
    inp = Path(input_path)
    if not inp.exists():
        raise RangeLogError(f"{inp}: no such file")
    if truth_path is None and "_Input" in inp.name:
        sibling = inp.with_name(inp.name.replace("_Input", "_GT"))
        truth = sibling if sibling.is_file() else None
    else:
        truth = None if truth_path is None else Path(truth_path)
    if truth is not None and not truth.exists():
        raise RangeLogError(f"{truth}: no such file")

    skipped: dict[str, int] = {}
    where = str(inp)
    rows = _parse_librsf(inp, ("range2", "odom2diff", "point2"), skipped)
    r_lines, r = _table(rows["range2"], 6)  # t, anchor, range, x, y, variance
    o_lines, o = _table(rows["odom2diff"], 4)  # t, right, left, wheel base
    truth_parts = [(inp, *_table(rows["point2"], 3))]  # t, x, y
    if truth is not None:
        truth_rows = _parse_librsf(truth, ("point2",), skipped)
        truth_parts.append((truth, *_table(truth_rows["point2"], 3)))
    if not len(r):
        raise RangeLogError(
            f"{inp}: no range2 record: not a libRSF ranging log "
            f"(record types seen: {', '.join(sorted(skipped)) or 'none'})"
        )
    _check_times(where, r[:, 0], np.zeros(len(r), np.int64), r_lines, "range2 of robot")
    _check_times(where, o[:, 0], np.zeros(len(o), np.int64), o_lines, "odom2diff of robot")
    for path, g_lines, g_part in truth_parts:
        _check_times(
            str(path), g_part[:, 0], np.zeros(len(g_part), np.int64), g_lines, "point2 of robot"
        )
    g = np.concatenate([part[2] for part in truth_parts])
    g = g[_sorted_by_time(g[:, 0])]
    _check_ranges(where, r[:, 2], r_lines)
    anchor = r[:, 1].astype(np.int64)
    robot_r = np.zeros(len(r), dtype=np.int64)
    robot_o = np.zeros(len(o), dtype=np.int64)
    _check_peers(where, robot_r, anchor, r[:, 3:5], r_lines, _empty_int(), robot_o, where, o_lines)

    notes: list[str] = []
    meta: dict[str, Any] = {"format": "librsf", "input": str(inp)}
    if truth is not None:
        meta["truth"] = str(truth)
    variances = r[:, 5][np.isfinite(r[:, 5]) & (r[:, 5] > 0)]
    if variances.size:
        meta["range_variance"] = float(np.median(variances))
    if len(o):
        bases = np.unique(o[:, 3])
        listed = ", ".join(f"{b!r}" for b in bases.tolist())
        notes.append(f"odom2diff: wheel base {listed} m as printed")
        meta["wheel_base"] = float(bases[0]) if len(bases) == 1 else bases.tolist()
    if skipped:
        counts = ", ".join(f"{k} ×{n}" for k, n in sorted(skipped.items()))
        notes.append(f"skipped record types: {counts}")
    return RangeLog(
        source=where,
        ranges_t=r[:, 0],
        ranges_robot=robot_r,
        ranges_peer=anchor,
        ranges_value=r[:, 2],
        ranges_peer_xy=r[:, 3:5],
        odom_t=o[:, 0],
        odom_robot=robot_o,
        odom_v=(o[:, 1] + o[:, 2]) / 2.0,
        odom_omega=(o[:, 1] - o[:, 2]) / o[:, 3],
        odom_heading=np.full(len(o), np.nan),
        truth_t=g[:, 0],
        truth_robot=np.zeros(len(g), dtype=np.int64),
        truth_xy=g[:, 1:3],
        truth_theta=np.full(len(g), np.nan),
        offset=0.0,
        skipped=dict(sorted(skipped.items())),
        notes=tuple(notes),
        meta=meta,
    )


# --------------------------------------------------------------------------------------------
# the avtflock range-log directory


def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The columns of one table of a range-log directory and the line number of each row."""
    columns = _TABLES[path.name]
    text = read_text_file(path, RangeLogError)
    header = text.split("\n", 1)[0].strip()
    expected = ",".join(c.name for c in columns)
    if header.replace(" ", "") != expected:
        raise RangeLogError(f"{path}:1: header {header!r}, expected {expected!r}")
    data = text.encode("utf-8")
    fast = _read_csv_fast(path, data, columns)
    if fast is not None:
        n = len(next(iter(fast.values())))
        return fast, np.arange(2, n + 2, dtype=np.int64)
    return _read_csv_slow(path, text, columns)


def _json_line(text: str, key: str) -> int:
    """The line of ``"key"`` in a JSON text (1 if it is not there)."""
    pos = text.find(f'"{key}"')
    return text.count("\n", 0, pos) + 1 if pos >= 0 else 1


def _read_meta(path: Path) -> dict[str, Any]:
    text = read_text_file(path, RangeLogError)
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RangeLogError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    if not isinstance(meta, dict):
        raise RangeLogError(f"{path}:1: not a JSON object")
    if meta.get("format") != FORMAT:
        raise RangeLogError(
            f"{path}:{_json_line(text, 'format')}: format {meta.get('format')!r}, "
            f"expected {FORMAT!r}"
        )
    version = meta.get("version")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise RangeLogError(
            f"{path}:{_json_line(text, 'version')}: format version {version!r}, "
            f"this avtflock reads version {FORMAT_VERSION}"
        )
    offset = meta.get("offset", 0.0)
    if (
        isinstance(offset, bool)
        or not isinstance(offset, int | float)
        or not math.isfinite(offset)
        or offset < 0
    ):
        raise RangeLogError(
            f"{path}:{_json_line(text, 'offset')}: offset {offset!r} is not a distance >= 0 [m]"
        )
    source = meta.get("source", "")
    if not isinstance(source, str):
        raise RangeLogError(f"{path}:{_json_line(text, 'source')}: source must be a string")
    for key in ("gps_timeout", "range_variance", "gps_std"):
        value = meta.get(key)
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int | float)
            or not math.isfinite(value) or value < 0
        ):  # fmt: skip
            raise RangeLogError(
                f"{path}:{_json_line(text, key)}: {key} {value!r} is not a number >= 0"
            )
    if meta.get("integrator", "euler") not in ("euler", "rk4"):
        raise RangeLogError(
            f'{path}:{_json_line(text, "integrator")}: integrator must be "euler" or "rk4"'
        )
    start = meta.get("start", {})
    ok = isinstance(start, dict) and all(
        isinstance(v, list) and 2 <= len(v) <= 3
        and all(isinstance(c, int | float) and not isinstance(c, bool) for c in v)
        for v in start.values()
    )  # fmt: skip
    if not ok:
        raise RangeLogError(
            f"{path}:{_json_line(text, 'start')}: start must map robot ids to [x, y] or "
            "[x, y, heading]"
        )
    return meta


def _directory(path: str | Path) -> Path:
    p = Path(path)
    if p.name == _META_NAME and not p.is_dir():
        p = p.parent
    if not p.exists():
        raise RangeLogError(f"{p}: no such directory")
    if not p.is_dir():
        raise RangeLogError(f"{p}: not a directory")
    return p


def _fields(
    cols: dict[str, np.ndarray], columns: Sequence[_Column], order: np.ndarray
) -> dict[str, np.ndarray]:
    """The :class:`RangeLog` fields of one table read (its columns by name), rows in ``order``;
    an (n, 2) field from its two columns."""
    out: dict[str, np.ndarray] = {}
    for c in columns:
        values = cols[c.name][order]
        if c.part is None:
            out[c.field] = values
        else:
            out.setdefault(c.field, np.empty((order.size, 2)))[:, c.part] = values
    return out


def read_rangelog(path: str | Path) -> RangeLog:
    """Read an avtflock range-log directory (or the path of its ``rangelog.json``)."""
    d = _directory(path)
    meta_path = d / _META_NAME
    if not meta_path.is_file():
        raise RangeLogError(f"{d}: not an avtflock range log (no {_META_NAME})")
    meta = _read_meta(meta_path)
    ranges_path = d / "ranges.csv"
    if not ranges_path.is_file():
        raise RangeLogError(f"{ranges_path}: no such file")

    tables: dict[str, tuple[dict[str, np.ndarray], np.ndarray]] = {}
    for name, columns in _TABLES.items():
        p = d / name
        if p.is_file():
            tables[name] = _read_csv(p)
        else:
            empty = {c.name: _empty_int() if c.kind == "i" else _empty() for c in columns}
            tables[name] = (empty, _empty_int())
        cols, lines = tables[name]
        _check_times(str(p), cols["t"], cols["robot"], lines)

    rc, r_lines = tables["ranges.csv"]
    oc, o_lines = tables["odometry.csv"]
    gc, _ = tables["gps.csv"]
    peer_xy = np.column_stack([rc["peer_x"], rc["peer_y"]]).reshape(-1, 2)
    half = np.flatnonzero(np.isnan(peer_xy).any(axis=1) & ~np.isnan(peer_xy).all(axis=1))
    if len(half):
        raise RangeLogError(
            f"{ranges_path}:{r_lines[half[0]]}: peer_x and peer_y must both be given or both "
            "be empty"
        )
    _check_ranges(str(ranges_path), rc["range"], r_lines)
    _check_peers(
        str(ranges_path),
        rc["robot"],
        rc["peer"],
        peer_xy,
        r_lines,
        gc["robot"],
        oc["robot"],
        str(d / "odometry.csv"),
        o_lines,
    )

    fields: dict[str, np.ndarray] = {}
    for name, columns in _TABLES.items():
        cols, _ = tables[name]
        fields.update(_fields(cols, columns, _sorted_by_time(cols["t"])))
    return RangeLog(
        source=str(d),
        **fields,
        offset=float(meta.get("offset", 0.0)),
        meta={
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "source": meta.get("source", ""),
            **{k: meta[k] for k in HINTS if k in meta},
        },
    )


def _csv_text(log: RangeLog, columns: Sequence[_Column]) -> str:
    """The CSV text of one table of ``log`` (ids as integers, floats by ``repr``, NaN of an
    "o" column empty)."""
    cells: list[list[str]] = []
    for c in columns:
        arr = getattr(log, c.field)
        values = (arr if c.part is None else arr[:, c.part]).tolist()
        if c.kind == "i":
            cells.append([str(v) for v in values])
        elif c.kind == "o":
            cells.append(["" if v != v else repr(v) for v in values])
        else:
            cells.append([repr(v) for v in values])
    body = [",".join(row) for row in zip(*cells, strict=True)]
    return "\n".join([",".join(c.name for c in columns), *body]) + "\n"


def write_rangelog(log: RangeLog, path: str | Path) -> Path:
    """Write ``log`` as an avtflock range-log directory at ``path`` (created if needed; its
    files are replaced) and return the directory's path. ``truth.csv`` is written only when
    the log has ground truth (a stale one is removed)."""
    d = Path(path)
    meta = {"format": FORMAT, "version": FORMAT_VERSION, "offset": log.offset, "source": log.source}
    meta.update({k: log.meta[k] for k in HINTS if k in log.meta})
    files = {_META_NAME: json.dumps(meta, indent=2) + "\n"}
    for name, columns in _TABLES.items():
        if name != _TRUTH_TABLE or log.has_truth:
            files[name] = _csv_text(log, columns)
    try:
        d.mkdir(parents=True, exist_ok=True)
        for name, text in files.items():
            (d / name).write_text(text, encoding="utf-8")
        if not log.has_truth:
            (d / _TRUTH_TABLE).unlink(missing_ok=True)
    except OSError as exc:
        raise RangeLogError(f"{d}: cannot write the range log ({exc.strerror or exc})") from None
    return d


def load_log(path: str | Path, truth: str | Path | None = None) -> RangeLog:
    """Read a ranging log of either format: a directory (or its ``rangelog.json``) is an
    avtflock range log, a file is a libRSF log (``truth``: its ground-truth file)."""
    p = Path(path)
    if p.is_dir() or p.name == _META_NAME:
        if truth is not None:
            raise RangeLogError(
                f"{p}: a truth file applies to libRSF logs only (a range-log directory keeps "
                "its ground truth in truth.csv)"
            )
        return read_rangelog(p)
    if not p.exists():
        raise RangeLogError(f"{p}: no such file or directory")
    return read_librsf(p, truth)
