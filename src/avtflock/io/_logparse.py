"""Line and table parsers of the range-log readers (:mod:`avtflock.io.rangelog`): the libRSF
record lines and the CSV tables of the avtflock range-log directory (a fast pandas path and a
line-by-line path that names the bad line). Formats: :mod:`avtflock.io.rangelog`'s docstring."""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from avtflock.errors import InputError
from avtflock.io.config import read_text_file


class RangeLogError(InputError):
    """A ranging log that cannot be read; one line naming the file (and line) and the fault."""


class Column(NamedTuple):
    """One column of a table of the range-log directory: its header name; its kind, "f"
    finite float, "i" integer id, "o" float that may be empty (NaN); the :class:`RangeLog`
    field it holds and, for an (n, 2) field, which of its two columns."""

    name: str
    kind: str
    field: str
    part: int | None = None


_LIBRSF_NAMES = {
    "range2": ("time", "range", "range variance", "anchor x", "anchor y", "anchor id", "SNR"),
    "odom2diff": (
        "time",
        "right wheel speed",
        "left wheel speed",
        "lateral speed",
        "wheel base",
        "variance",
        "variance",
        "variance",
    ),
    "point2": ("time", "x", "y", "covariance", "covariance", "covariance", "covariance"),
}
_LIBRSF_COUNTS = {kind: len(names) for kind, names in _LIBRSF_NAMES.items()}
# the values kept, by index among the fields after the type
_LIBRSF_KEEP = {"range2": (0, 5, 1, 3, 4, 2), "odom2diff": (0, 1, 2, 4), "point2": (0, 1, 2)}


def _number(where: str, lineno: int, text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RangeLogError(f"{where}:{lineno}: {what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise RangeLogError(f"{where}:{lineno}: {what} {text!r} is not a finite number")
    return value


def _integer(where: str, lineno: int, text: str, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise RangeLogError(f"{where}:{lineno}: {what} {text!r} is not an integer") from None


def parse_librsf(
    path: Path, kinds: Sequence[str], skipped: dict[str, int]
) -> dict[str, list[list[float]]]:
    """The records of ``kinds`` in one libRSF file, per type, as ``[line, values...]``; other
    record types are counted in ``skipped``."""
    where = str(path)
    text = read_text_file(path, RangeLogError)
    rows: dict[str, list[list[float]]] = {k: [] for k in kinds}
    for lineno, line in enumerate(text.splitlines(), start=1):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        kind = words[0]
        if kind not in rows:
            skipped[kind] = skipped.get(kind, 0) + 1
            continue
        expected = _LIBRSF_COUNTS[kind]
        if len(words) - 1 != expected:
            raise RangeLogError(
                f"{where}:{lineno}: a {kind} record has {expected} fields after its type, "
                f"this line has {len(words) - 1}"
            )
        names = _LIBRSF_NAMES[kind]
        values = [
            float(_integer(where, lineno, w, n))
            if n == "anchor id"
            else _number(where, lineno, w, n)
            for w, n in zip(words[1:], names, strict=True)
        ]
        if kind == "odom2diff" and values[4] <= 0:
            raise RangeLogError(f"{where}:{lineno}: wheel base {words[5]!r} m is not > 0")
        rows[kind].append([float(lineno), *(values[i] for i in _LIBRSF_KEEP[kind])])
    return rows


def table(rows: list[list[float]], width: int) -> tuple[np.ndarray, np.ndarray]:
    """``(lines, values)`` of rows ``[line, v1, ...]``: int64 lines and a float (N, width)."""
    if not rows:
        return np.empty(0, dtype=np.int64), np.empty((0, width), dtype=np.float64)
    arr = np.array(rows, dtype=np.float64)
    return arr[:, 0].astype(np.int64), arr[:, 1:]


def _field_counts_ok(data: bytes, ncols: int) -> bool:
    """Whether every line of ``data`` (header included) has exactly ``ncols`` fields."""
    a = np.frombuffer(data, dtype=np.uint8)
    ends = np.flatnonzero(a == ord("\n"))
    if len(data) and data[-1:] != b"\n":
        ends = np.append(ends, len(data))
    commas = np.flatnonzero(a == ord(","))
    per_line = np.diff(np.searchsorted(commas, ends), prepend=0)
    return bool(np.all(per_line == ncols - 1))


def _exact_floats(pd: Any) -> dict[str, str]:
    """pandas < 3 parses floats exactly only when asked (pandas 3 does by default and
    deprecates the option)."""
    return {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}


def read_csv_fast(
    path: Path, data: bytes, columns: Sequence[Column]
) -> dict[str, np.ndarray] | None:
    """The columns of a well-formed table, or None when anything is doubtful (the slow path
    then finds the line to blame, or reads what the fast path refused, e.g. blank lines)."""
    if not _field_counts_ok(data, len(columns)):
        return None
    import io

    import pandas as pd

    try:
        df = pd.read_csv(
            io.BytesIO(data),
            header=0,
            dtype=np.float64,
            skip_blank_lines=False,
            **_exact_floats(pd),
            na_filter=True,
            keep_default_na=False,
            na_values=[""],
            engine="c",
        )
    except (ValueError, pd.errors.ParserError):
        return None
    out: dict[str, np.ndarray] = {}
    for (name, kind, *_), values in zip(columns, df.to_numpy(dtype=np.float64).T, strict=True):
        finite = np.isfinite(values)
        if kind == "o":
            if np.isinf(values).any():
                return None
        elif not finite.all():
            return None
        if kind == "i":
            ints = values.astype(np.int64)
            if not np.array_equal(ints, values) or np.abs(values).max(initial=0) >= 2**53:
                return None
            values = ints
        out[name] = values
    return out


def read_csv_slow(
    path: Path, text: str, columns: Sequence[Column]
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Read line by line, raising at the first bad line; blank lines are skipped."""
    where = str(path)
    lists: list[list[Any]] = [[] for _ in columns]
    lines: list[int] = []
    parsers: list[Callable[[str], Any]] = []
    for c in columns:
        parsers.append(int if c.kind == "i" else float)
    reader = csv.reader(text.splitlines()[1:])
    for lineno, row in enumerate(reader, start=2):
        if not row or (len(row) == 1 and not row[0].strip()):
            continue
        if len(row) != len(columns):
            raise RangeLogError(
                f"{where}:{lineno}: {len(row)} fields, expected {len(columns)} "
                f"({','.join(c.name for c in columns)})"
            )
        for (name, kind, *_), cell, parse, out in zip(columns, row, parsers, lists, strict=True):
            cell = cell.strip()
            if kind == "o" and cell == "":
                out.append(math.nan)
                continue
            try:
                value = parse(cell)
            except ValueError:
                what = "an integer" if kind == "i" else "a number"
                raise RangeLogError(f"{where}:{lineno}: {name} {cell!r} is not {what}") from None
            if kind == "f" and not math.isfinite(value):
                raise RangeLogError(f"{where}:{lineno}: {name} {cell!r} is not a finite number")
            if kind == "o" and math.isinf(value):
                raise RangeLogError(f"{where}:{lineno}: {name} {cell!r} is infinite")
            out.append(value)
        lines.append(lineno)
    result = {
        c.name: np.array(vals, dtype=np.int64 if c.kind == "i" else np.float64)
        for c, vals in zip(columns, lists, strict=True)
    }
    return result, np.array(lines, dtype=np.int64)
