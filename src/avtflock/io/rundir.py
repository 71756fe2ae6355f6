"""Reading a run directory back into a :class:`SimulationResult` (for plots, reports, exports).

A run directory holds ``metrics.json``, ``scenario.toml`` and ``timeseries.npz`` (format in
:mod:`avtflock.sim.results`). Anything missing or of another format version raises
:class:`RunDirectoryError` with one line saying what is wrong. The optional series
(``safety_status``) are written when the run has them and read back when the file has them
(``None`` otherwise: an older run directory or a run without the safety filter).
"""

from __future__ import annotations

import json
import math
import warnings
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from avtflock.errors import InputError
from avtflock.io.config import (
    ScenarioError,
    ScenarioWarning,
    parse_toml,
    read_text_file,
    validate_config,
)
from avtflock.io.staging import atomic_file, atomic_write_bytes, run_directory
from avtflock.model.safety import BOX_ONLY, UNCHANGED
from avtflock.sim.results import (
    FORMAT,
    FORMAT_VERSION,
    MODE_DEAD_RECKONING,
    MODE_GPS,
    OPTIONAL_SERIES_KEYS,
    SERIES_KEYS,
    SimulationResult,
)


def write_run_files(result: SimulationResult, directory: str | Path) -> Path:
    """Write ``metrics.json``, ``scenario.toml`` and ``timeseries.npz`` into an existing
    ``directory`` (each file atomically; other files are left alone). To write a whole run
    directory, use :func:`save_run` or :func:`run_directory`. ``timeseries.npz`` holds
    :meth:`SimulationResult.saved_series`: every series, ``safety_status`` when the run has it."""
    out = Path(directory)
    with atomic_file(out / "timeseries.npz") as fh:  # a file object: numpy adds no ".npz"
        np.savez_compressed(
            fh,
            format=np.array(FORMAT),
            format_version=np.array(FORMAT_VERSION),
            **result.saved_series(),
        )
    if result.scenario.source:
        atomic_write_bytes(out / "scenario.toml", result.scenario.source.encode())
    atomic_write_bytes(
        out / "metrics.json", (json.dumps(result.metrics, indent=2, allow_nan=True) + "\n").encode()
    )
    return out


def save_run(result: SimulationResult, out_dir: str | Path) -> Path:
    """Write the run directory ``out_dir``: ``metrics.json``, ``scenario.toml`` and
    ``timeseries.npz``, all or nothing (:func:`run_directory`).

    ``out_dir`` is replaced as a whole (figures of an earlier run in it are gone); it must be
    absent, empty or an avtflock run directory, else :class:`OutputDirectoryError`. Add
    figures afterwards with :func:`avtflock.viz.run_figures.save_figures`, or write everything
    inside one ``with run_directory(out_dir) as tmp:`` block.
    """
    with run_directory(out_dir) as tmp:
        write_run_files(result, tmp)
    return Path(out_dir)


class RunDirectoryError(InputError):
    """A run directory that is missing, incomplete or of another format version."""


# Expected shape of each series in letters: T samples, N robots, K range columns (N, or 0 in
# cell-list runs, which keep no (N, N) range series), numbers for fixed sizes; and its kind.
_SERIES_SHAPES: dict[str, tuple[str, str]] = {
    "t": ("T", "float"),
    "q_true": ("TN2", "float"),
    "theta": ("TN", "float"),
    "q_belief": ("TN2", "float"),
    "gps": ("TN", "bool"),
    "mode": ("TN", "mode"),
    "range_measured": ("TNK", "float"),
    "range_filtered": ("TNK", "float"),
    "command": ("TN2", "float"),
    "inputs": ("TN2", "float"),
    "q_ref": ("T2", "float"),
}
# The optional series (sim.results.OPTIONAL_SERIES_KEYS), checked when present: shape, and
# their values (codes) within [low, high].
_OPTIONAL_SHAPES: dict[str, tuple[str, int, int]] = {
    "safety_status": ("TN", UNCHANGED, BOX_ONLY),
}
# The true state and the reference: finite in every run that did not diverge (the ranges hold
# NaN where there was no reading; the other series are used as they are).
_FINITE_KEYS = ("q_true", "theta", "q_ref")
MAX_COORDINATE = 1e9  # m; beyond it squared distances lose all precision (and overflow at 1e154)
_CORRUPT = (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, zlib.error)


def _member_headers(npz: Any, path: Path) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Shape and dtype of each array of an open ``NpzFile`` from its ``.npy`` headers, checked
    against the member's uncompressed size (so a corrupt header cannot ask for terabytes)."""
    out = {}
    for info in npz.zip.infolist():
        key = info.filename.removesuffix(".npy")
        with npz.zip.open(info) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
        if dtype.hasobject:
            raise RunDirectoryError(f"{path}: {key} holds Python objects (not an avtflock run)")
        # Deflate expands at most ~1032:1: a size beyond that is a corrupt directory entry.
        room = min(info.file_size, 1100 * info.compress_size + 4096)
        if math.prod(shape) * dtype.itemsize > room:
            raise RunDirectoryError(f"{path}: {key} is truncated or corrupt (header says {shape})")
        out[key] = (tuple(shape), dtype)
    return out


def _check_series(series: dict[str, np.ndarray], path: Path) -> dict[str, np.ndarray]:
    """The series with the dtypes of the format, or :class:`RunDirectoryError` naming the
    first array whose shape or kind does not fit the others (T and N: the sizes most arrays
    agree on, so that the odd one out is blamed)."""

    def most_common(sizes: list[int]) -> int:
        return max(sorted(set(sizes)), key=sizes.count) if sizes else 0

    dims = {key: series[key].shape for key in _SERIES_SHAPES}
    robot_axis = [k for k, (spec, _) in _SERIES_SHAPES.items() if spec[1:2] == "N"]
    n_t = most_common([s[0] for s in dims.values() if s])
    n = most_common([dims[k][1] for k in robot_axis if len(dims[k]) > 1])
    if n_t == 0 or n == 0:
        raise RunDirectoryError(
            f"{path}: no samples or no robots (t {dims['t']}, q_true {dims['q_true']})"
        )
    k = dims["range_measured"][2] if len(dims["range_measured"]) == 3 else n
    if k not in (0, n):
        k = n
    sizes = {"T": n_t, "N": n, "K": k, "2": 2}
    out = {}
    for key, (letters, kind) in _SERIES_SHAPES.items():
        a = series[key]
        want = tuple(sizes[c] for c in letters)
        if a.shape != want:
            shown = "(" + ", ".join(letters) + ")" if len(letters) > 1 else f"({letters},)"
            raise RunDirectoryError(
                f"{path}: {key} has shape {a.shape}, expected {shown} = {want} "
                f"(T = {n_t} samples, N = {n} robots)"
            )
        if kind == "float":
            if a.dtype.kind not in "fiu":
                raise RunDirectoryError(f"{path}: {key} has dtype {a.dtype}, expected float")
            a = a.astype(np.float64, copy=False)
        elif kind == "bool":
            if a.dtype.kind != "b":
                raise RunDirectoryError(f"{path}: {key} has dtype {a.dtype}, expected bool")
        else:
            if a.dtype.kind not in "iu":
                raise RunDirectoryError(f"{path}: {key} has dtype {a.dtype}, expected int8")
            if a.size and (a.min() < MODE_GPS or a.max() > MODE_DEAD_RECKONING):
                raise RunDirectoryError(f"{path}: {key} has values outside 0, 1, 2")
            a = a.astype(np.int8, copy=False)
        out[key] = a
    for key, (letters, low, high) in _OPTIONAL_SHAPES.items():
        if key not in series:
            continue
        a = series[key]
        want = tuple(sizes[c] for c in letters)
        if a.shape != want:
            raise RunDirectoryError(
                f"{path}: {key} has shape {a.shape}, expected (T, N) = {want} "
                f"(T = {n_t} samples, N = {n} robots)"
            )
        if a.dtype.kind not in "iu":
            raise RunDirectoryError(f"{path}: {key} has dtype {a.dtype}, expected int8")
        if a.size and (a.min() < low or a.max() > high):
            codes = ", ".join(str(c) for c in range(low, high + 1))
            raise RunDirectoryError(f"{path}: {key} has values outside {codes}")
        out[key] = a.astype(np.int8, copy=False)
    t = out["t"]
    if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise RunDirectoryError(f"{path}: t is not a finite increasing sequence of times")
    for key in _FINITE_KEYS:
        a = out[key]
        if not np.isfinite(a).all():
            raise RunDirectoryError(
                f"{path}: {key} holds infinite or NaN values (a corrupt file or a diverged run)"
            )
        if key != "theta" and a.size and np.abs(a).max() > MAX_COORDINATE:
            raise RunDirectoryError(
                f"{path}: {key} holds positions beyond ±{MAX_COORDINATE:g} m (a corrupt file or "
                "a diverged run)"
            )
    return out


def load_series(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Read ``timeseries.npz`` of a run directory, checking its format, version and the shape
    and dtype of every array (module docstring); :class:`RunDirectoryError` with one line if
    it is missing, truncated, corrupt or inconsistent. The optional series
    (:data:`~avtflock.sim.results.OPTIONAL_SERIES_KEYS`) are keys of the result only when the
    file has them."""
    path = Path(run_dir) / "timeseries.npz"
    if not path.is_file():
        raise RunDirectoryError(f"{run_dir}: no timeseries.npz (not an avtflock run directory)")
    if path.stat().st_size == 0:
        raise RunDirectoryError(f"{path}: empty file (a truncated run)")
    try:
        with open(path, "rb") as fh:
            magic = fh.read(4)
        if magic != b"PK\x03\x04":  # every .npz is a zip archive
            raise RunDirectoryError(f"{path}: not an avtflock run file (not a .npz archive)")
        data = np.load(path, allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise RunDirectoryError(f"{path}: not an avtflock run file (not a .npz archive)")
        with data:
            headers = _member_headers(data, path)
            if "format" not in headers or str(data["format"]) != FORMAT:
                raise RunDirectoryError(f"{path}: not an avtflock run file")
            if headers.get("format_version", ((), None))[0] != ():
                raise RunDirectoryError(f"{path}: format_version missing or not a number")
            version = int(data["format_version"])
            if version != FORMAT_VERSION:
                raise RunDirectoryError(
                    f"{path}: format version {version}, this avtflock reads version "
                    f"{FORMAT_VERSION}"
                )
            missing = [k for k in SERIES_KEYS if k not in headers]
            if missing:
                raise RunDirectoryError(f"{path}: no {missing[0]} array (incomplete run file)")
            series = {k: data[k] for k in (*SERIES_KEYS, *OPTIONAL_SERIES_KEYS) if k in headers}
    except RunDirectoryError:
        raise
    except PermissionError as exc:
        raise RunDirectoryError(f"{path}: cannot read ({exc.strerror})") from None
    except _CORRUPT as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RunDirectoryError(f"{path}: truncated or corrupt ({reason})") from None
    return _check_series(series, path)


def _number(metrics: dict, key: str, where: str, kind: type, default: float) -> float:
    """``metrics[key]`` as ``kind`` (int: a whole number >= 0), or one line naming it."""
    value = metrics.get(key, default)
    ok = (isinstance(value, int) and not isinstance(value, bool)) or (
        isinstance(value, float) and math.isfinite(value)
    )
    if not ok or (kind is int and (value != int(value) or value < 0)):
        what = "an integer >= 0" if kind is int else "a number"
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        raise RunDirectoryError(f"{where}: {key} is {shown}, expected {what}")
    return kind(value)


def load_run(run_dir: str | Path) -> SimulationResult:
    """Load a run directory written by ``avtflock run`` (or :func:`avtflock.save_run`).

    Raises :class:`RunDirectoryError` (one line naming the file) if a file is missing,
    unreadable, not UTF-8, not valid TOML / JSON, of another format version, or if the time
    series are truncated, corrupt or inconsistent with each other or with the scenario.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirectoryError(f"{run_dir}: no such run directory")
    for name in ("metrics.json", "scenario.toml", "timeseries.npz"):
        if not (path / name).is_file():
            raise RunDirectoryError(f"{run_dir}: missing {name} (not a complete avtflock run)")
    series = load_series(path)
    where = f"{run_dir}/scenario.toml"
    data = parse_toml(
        read_text_file(path / "scenario.toml", RunDirectoryError, where=where),
        RunDirectoryError,
        where=where,
    )
    try:
        with warnings.catch_warnings():  # shown when the run was made; not again per report
            warnings.simplefilter("ignore", ScenarioWarning)
            scenario = validate_config(data)
    except ScenarioError as exc:
        raise RunDirectoryError(f"{where}: {exc}") from None
    where = f"{run_dir}/metrics.json"
    text = read_text_file(path / "metrics.json", RunDirectoryError, where=where)
    try:
        metrics = json.loads(text)
    except ValueError as exc:
        raise RunDirectoryError(f"{where}: not valid JSON ({exc})") from None
    except RecursionError:
        raise RunDirectoryError(f"{where}: not valid JSON (nested too deeply)") from None
    if not isinstance(metrics, dict):
        raise RunDirectoryError(
            f"{where}: holds a JSON {type(metrics).__name__}, expected an object of metrics"
        )
    seed = _number(metrics, "seed", where, int, 0)
    wall_time = _number(metrics, "wall_time_s", where, float, 0.0)
    if series["q_true"].shape[1] != scenario.robots.count:
        raise RunDirectoryError(
            f"{run_dir}: timeseries has {series['q_true'].shape[1]} robots, "
            f"scenario.toml has {scenario.robots.count}"
        )
    return SimulationResult(
        scenario=scenario,
        seed=seed,
        wall_time_s=wall_time,
        metrics=metrics,
        **series,
    )
