"""Fuzzing the command line (issue 9): whatever the input, never a traceback, exit 0 or 2.

Hypothesis feeds ``run``, ``show``, ``sweep`` and ``compare`` random bytes, random TOML and
mutations of real scenario and sweep files, and ``report``, ``animate`` and ``export`` a real
run directory corrupted at random (truncated, bytes flipped, files deleted or replaced, JSON
of another shape, arrays of other shapes, dtypes or values). Each call goes through
``avtflock.cli:main``, the console script's entry point and error boundary, in this process
(a subprocess per example would be too slow), with ``sys.argv`` set and stdout / stderr
captured. A failed call must say so in one ``error:`` line (warnings before it allowed) and
exit with 2; an internal error (exit 1) fails the test with its logged traceback, and so does
a Python warning nobody turned into a ``warning:`` line (printed as ``file.py:12: ...Warning``).

Examples are kept cheap: valid scenarios are run 1 s long (``--set simulation.duration=1``
and a coarse time step), sweeps and comparisons with one seed in this process; the file takes
about 45 s on 2 cores. For a longer hunt: ``AVTFLOCK_FUZZ_SCALE=20 pytest tests/test_fuzz.py
--hypothesis-show-statistics`` (20× the examples; the statistics show how many inputs were
valid and which errors the others met).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import shutil
import sys
import tempfile
import warnings
import zipfile
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from avtflock.cli import main
from avtflock.sim.results import SERIES_KEYS

SCALE = float(os.environ.get("AVTFLOCK_FUZZ_SCALE", "1"))


def examples(n: int) -> int:
    return max(1, round(n * SCALE))


SETTINGS = settings(
    max_examples=examples(30),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
    # The same examples on every run of the suite (no failure that comes and goes); a hunt
    # with AVTFLOCK_FUZZ_SCALE draws new ones each time.
    derandomize="AVTFLOCK_FUZZ_SCALE" not in os.environ,
)

# Forced on every run of a scenario the fuzzer wrote, so that a valid one costs little.
CHEAP = {
    "simulation.duration": "1",
    "simulation.dt": "0.05",
    "simulation.record_dt": "0.1",
    "simulation.settle_time": "0.5",
}
CHEAP_SETS = [a for k, v in CHEAP.items() for a in ("--set", f"{k}={v}")]


# ---------------------------------------------------------------- calling the entry point


def _print_warning(message, category, filename, lineno, file=None, line=None) -> None:
    sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


def call_main(*args: str) -> tuple[int, str, str]:
    """``avtflock ARGS`` through :func:`avtflock.cli.main` in this process: (exit code,
    stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    code: Any = 0
    with (
        mock.patch.object(sys, "argv", ["avtflock", *args]),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(),
    ):
        # Python's own warning filters and printing, as in a fresh `avtflock` process (pytest
        # records warnings instead): a warning nobody caught shows up on stderr.
        warnings.resetwarnings()
        warnings.simplefilter("default")
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning):
            warnings.simplefilter("ignore", quiet)
        warnings.simplefilter("ignore", ResourceWarning)
        warnings.showwarning = _print_warning
        try:
            main()
        except SystemExit as exc:
            code = exc.code
    if code is None:
        code = 0
    elif not isinstance(code, int):
        code = 1  # sys.exit("message")
    return code, out.getvalue(), err.getvalue()


def _logged_traceback(stderr: str) -> str:
    m = re.search(r"traceback is in (\S+?);?\s", stderr + " ")
    if m and Path(m[1]).is_file():
        return Path(m[1]).read_text()[-4000:]
    return ""


def assert_clean(args: tuple[str, ...] | list[str], code: int, stdout: str, stderr: str) -> None:
    """Exit 0, or exit 2 with one ``error:`` line; never a traceback or an internal error."""
    shown = f"avtflock {' '.join(args)}\n--- stderr:\n{stderr}\n{_logged_traceback(stderr)}"
    assert "Traceback" not in stderr + stdout, shown
    raw = re.findall(r"^\S+:\d+: \w*Warning: .*$", stderr, flags=re.M)
    assert not raw, f"a Python warning printed as is (not a one-line 'warning:'): {shown}"
    assert code in (0, 2), f"exit code {code}: {shown}"
    if code == 2:
        # Lines as a terminal shows them (str.splitlines also breaks at \x1c-\x1e, \x85).
        lines = [ln for ln in re.split(r"\r\n|[\n\r\v\f]", stderr) if ln.strip()]
        errors = [ln for ln in lines if ln.startswith("error:")]
        others = [ln for ln in lines if not ln.startswith(("error:", "warning:"))]
        assert len(errors) == 1 and not others, f"not one error line: {shown}"


def _error_kind(stderr: str) -> str:
    """What an error line is about, for hypothesis' statistics (``--hypothesis-show-statistics``):
    its key, or what is wrong with the file."""
    line = stderr.strip().splitlines()[-1] if stderr.strip() else ""
    line = re.sub(r"/tmp/\S+?: ", "", line.removeprefix("error: "))
    m = re.match(r"(not valid TOML|not a UTF-8|not a text file|[\w.\-' ]+?:)", line)
    return m[1] if m else line[:30]


def check(*args: str) -> tuple[int, str, str]:
    code, stdout, stderr = call_main(*args)
    assert_clean(args, code, stdout, stderr)
    with contextlib.suppress(InvalidArgument):  # outside a @given test
        event(f"exit {code}" + (f" {_error_kind(stderr)}" if code else ""))
    return code, stdout, stderr


# ---------------------------------------------------------------- strategies: TOML content

KEY_CHARS = "abcdefghijklmnopqrstuvwxyz_."
keys = st.one_of(
    st.sampled_from(["name", "count", "duration", "kind", "x", "seeds", "scenario", "grid"]),
    st.text(KEY_CHARS, min_size=1, max_size=12),
    st.text(min_size=1, max_size=6),
)
small_floats = st.one_of(
    st.sampled_from([0.0, -1.0, 0.5, 1e-3, 1e-9, 3.0, 1e300, -1e300, math.inf, math.nan]),
    st.floats(-100, 100),
)
scalars = st.one_of(
    st.integers(-3, 20),
    small_floats,
    st.booleans(),
    st.text(max_size=10),
    st.sampled_from(["paper", "swarm", "avt", "raw", "ekf", "unit", "rk4", "random", "pi"]),
    st.datetimes(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=3)),
    max_leaves=8,
)
random_tables = st.dictionaries(keys, values, max_size=6)


# Words a scenario or sweep file uses: values of its string keys, swapped for each other.
WORDS = [
    "paper", "swarm", "avt", "raw", "mean", "median", "kf", "ekf", "cooperative", "pi",
    "olfati-saber", "unit", "sigma", "rk4", "euler", "random", "given", "lattice", "circle",
    "point", "waypoints", "gauss-newton", "huber", "none", "", "x",
]  # fmt: skip


def _paths(data: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path to a node of a nested dict / list (the root excluded)."""
    out = []
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for k, v in items:
        out.append((*prefix, k))
        if isinstance(v, dict | list):
            out += _paths(v, (*prefix, k))
    return out


def _node(data: Any, path: tuple) -> Any:
    for k in path:
        data = data[k]
    return data


@st.composite
def mutated(draw: Any, base: dict) -> dict:
    """``base`` with 1–4 random mutations: a value replaced, a key deleted or added, a list
    emptied or extended."""
    data = json.loads(json.dumps(base))  # deep copy, TOML-compatible types only
    for _ in range(draw(st.integers(1, 4))):
        paths = _paths(data)
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent, last = _node(data, path[:-1]), path[-1]
        op = draw(st.sampled_from(["set", "set", "delete", "add", "list"]))
        if op == "set":
            parent[last] = draw(values)
        elif op == "delete":
            del parent[last]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(keys)] = draw(values)
        elif op == "list" and isinstance(parent[last], list):
            parent[last] = draw(st.sampled_from([[], parent[last] * 2, parent[last][:1]]))
    return data


@st.composite
def perturbed(draw: Any, base: dict) -> dict:
    """``base`` with 1–3 numbers scaled or shifted, booleans flipped, or strings swapped for
    another word the scenario knows: mostly valid scenarios, some at the edge of validity."""
    data = json.loads(json.dumps(base))
    leaves = [p for p in _paths(data) if not isinstance(_node(data, p), dict | list)]
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(leaves))
        parent, last = _node(data, path[:-1]), path[-1]
        old = parent[last]
        if isinstance(old, bool):
            parent[last] = not old
        elif isinstance(old, int):
            parent[last] = draw(st.sampled_from([0, 1, 2, old - 1, old + 1, 2 * old, -old]))
        elif isinstance(old, float):
            factor = draw(st.sampled_from([0.0, 0.1, 0.5, 0.9, 1.1, 2.0, 10.0, -1.0]))
            parent[last] = old * factor + draw(st.sampled_from([0.0, 0.0, 0.01, -0.01]))
        elif isinstance(old, str) and last != "description":
            parent[last] = draw(st.sampled_from(WORDS))
    return data


def _toml(data: dict) -> bytes:
    try:
        return tomli_w.dumps(data).encode()
    except (TypeError, ValueError):  # e.g. mixed-type arrays tomli_w will not write
        return b"# unwritable\n"


def _base_scenario() -> dict:
    import tomllib

    code, stdout, _ = call_main("show", "paper")
    assert code == 0
    return tomllib.loads(stdout)


BASE_SCENARIO = _base_scenario()
BASE_SWEEP = {
    "scenario": "paper",
    "seeds": 1,
    "metrics": ["position_rmse_all_m"],
    "set": {f"{k}": float(v) for k, v in CHEAP.items()},
    "grid": {"estimator.kind": ["avt", "raw"]},
}


def _flip(data: bytes, positions: list[int], xor: int) -> bytes:
    if not data:
        return data
    buf = bytearray(data)
    for p in positions:
        buf[p % len(buf)] ^= xor
    return bytes(buf)


@st.composite
def file_bytes(draw: Any, base: dict) -> bytes:
    """Bytes of a would-be TOML file: random bytes, random text, random TOML, a mutation of
    ``base``, or ``base`` with bytes flipped or cut."""
    kinds = ["bytes", "text", "toml", "mutated", "perturbed", "perturbed", "flipped", "cut"]
    kind = draw(st.sampled_from(kinds))
    if kind == "bytes":
        return draw(st.one_of(st.binary(max_size=300), st.just(b"\x89PNG\r\n\x1a\n\x00\x00")))
    if kind == "text":
        return draw(st.text(max_size=200)).encode("utf-8", "surrogatepass")
    if kind == "toml":
        return _toml(draw(random_tables))
    if kind == "mutated":
        return _toml(draw(mutated(base)))
    if kind == "perturbed":
        return _toml(draw(perturbed(base)))
    text = _toml(base)
    if kind == "flipped":
        positions = draw(st.lists(st.integers(0, 10**6), min_size=1, max_size=4))
        return _flip(text, positions, draw(st.integers(1, 255)))
    return text[: draw(st.integers(0, len(text)))]


# ---------------------------------------------------------------- run, show, sweep, compare


@SETTINGS
@given(content=file_bytes(BASE_SCENARIO))
def test_show_any_file(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(content)
        check("show", str(path))


@SETTINGS
@given(content=file_bytes(BASE_SCENARIO))
def test_run_any_file(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(content)
        check("run", str(path), *CHEAP_SETS, "--no-plots", "--out", f"{tmp}/out")


@st.composite
def sweep_case(draw: Any) -> tuple[bytes, bytes | None]:
    """A sweep file's bytes, and maybe the bytes of the scenario file it names."""
    if draw(st.booleans()):
        return draw(file_bytes(BASE_SWEEP)), None
    spec = json.loads(json.dumps(BASE_SWEEP))
    spec["scenario"] = "scenario.toml"
    return _toml(spec), draw(file_bytes(BASE_SCENARIO))


@SETTINGS
@given(case=sweep_case())
def test_sweep_any_file(case):
    sweep_bytes, scenario_bytes = case
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "sweep.toml").write_bytes(sweep_bytes)
        if scenario_bytes is not None:
            (Path(tmp) / "scenario.toml").write_bytes(scenario_bytes)
        check("sweep", f"{tmp}/sweep.toml", "--workers", "1", "--no-plots", "--out", f"{tmp}/o")


def test_sweep_scenario_is_a_directory(tmp_path):
    (tmp_path / "scenario.toml").mkdir()
    spec = dict(BASE_SWEEP, scenario="scenario.toml")
    (tmp_path / "sweep.toml").write_bytes(_toml(spec))
    code, _, stderr = check(
        "sweep", str(tmp_path / "sweep.toml"), "--workers", "1", "--out", str(tmp_path / "o")
    )
    assert code == 2 and "is a directory" in stderr


@settings(SETTINGS, max_examples=examples(12))
@given(content=file_bytes(BASE_SCENARIO))
def test_compare_any_file(content):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_bytes(content)
        check(
            "compare", str(path), "--estimators", "avt", "--seeds", "1", "--noise-levels",
            "0.05", "--noise-seeds", "1", "--timeseries-seeds", "1", "--workers", "1",
            *CHEAP_SETS, "--out", f"{tmp}/cmp",
        )  # fmt: skip


# ---------------------------------------------------------------- a corrupt run directory

RUN_FILES = ("metrics.json", "scenario.toml", "timeseries.npz", "trajectories.png")
NPZ = "timeseries.npz"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """A real run directory (3 s of `paper`, figures and report)."""
    d = tmp_path_factory.mktemp("fuzzrun") / "run"
    code, _, stderr = call_main(
        "run", "paper", "--set", "simulation.duration=3", "--set", "simulation.settle_time=1",
        "--out", str(d),
    )  # fmt: skip
    assert code == 0, stderr
    return d


def _npz_arrays(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


SERIES = list(SERIES_KEYS)
special = st.sampled_from([np.nan, np.inf, -np.inf, 0.0, 1e300, -1.0, 7.0])
npz_ops = st.one_of(
    st.tuples(st.just("drop"), st.sampled_from(["t", "q_true", "gps", "mode", "format"])),
    st.tuples(
        st.just("reshape"),
        st.sampled_from(SERIES),
        st.sampled_from(["cut", "robots", "flat", "scalar", "empty"]),
    ),
    st.tuples(
        st.just("dtype"),
        st.sampled_from(["t", "q_true", "gps", "mode", "format_version", "range_filtered"]),
        st.sampled_from(["U3", "int64", "float32", "bool", "complex128"]),
    ),
    st.tuples(
        st.just("values"),
        st.sampled_from(SERIES),
        special,
    ),
    st.tuples(st.just("version"), st.sampled_from([0, 2, -1, 10**6])),
)


def _apply_npz(path: Path, op: tuple) -> None:
    arrays = _npz_arrays(path)
    name = op[1] if len(op) > 1 else None
    if op[0] == "drop":
        arrays.pop(name, None)
    elif op[0] == "reshape":
        a = arrays[name]
        how = op[2]
        if how == "cut":
            a = a[: max(1, a.shape[0] // 2)]
        elif how == "robots" and a.ndim >= 2:
            a = a[:, :-1]
        elif how == "flat":
            a = a.reshape(-1)
        elif how == "scalar":
            a = a.reshape(-1)[:1].reshape(())
        else:
            a = a[:0]
        arrays[name] = a
    elif op[0] == "dtype":
        a = arrays[name]
        arrays[name] = a.astype(str) if op[2] == "U3" else a.astype(op[2])
    elif op[0] == "values":
        a = arrays[name].copy()
        a.reshape(-1)[:: max(1, a.size // 5)] = op[2] if a.dtype.kind == "f" else 3
        arrays[name] = a
    else:
        arrays["format_version"] = np.array(op[1])
    np.savez_compressed(path, **arrays)


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(), st.text(max_size=8)),
    lambda inner: st.one_of(
        st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)

corruptions = st.one_of(
    st.tuples(st.just("truncate"), st.sampled_from(RUN_FILES), st.floats(0, 1)),
    st.tuples(
        st.just("flip"),
        st.sampled_from(RUN_FILES),
        st.lists(st.integers(0, 10**7), min_size=1, max_size=8),
        st.integers(1, 255),
    ),
    # (deleting a figure only makes the report draw it again: slow, and drawing is tested)
    st.tuples(st.just("delete"), st.sampled_from(RUN_FILES[:3])),
    st.tuples(st.just("replace"), st.sampled_from(RUN_FILES), st.binary(max_size=200)),
    st.tuples(st.just("json"), json_values),
    st.tuples(
        st.just("metric"),
        st.sampled_from(["seed", "wall_time_s", "position_rmse_m", "estimator", "n_robots"]),
        json_values,
    ),
    st.tuples(st.just("npz"), npz_ops),
    st.tuples(st.just("npz"), npz_ops),
)


def _corrupt(d: Path, op: tuple, draw_toml: Any) -> None:
    kind = op[0]
    if kind in ("truncate", "flip", "delete", "replace") and not (d / op[1]).is_file():
        return
    if kind == "truncate":
        data = (d / op[1]).read_bytes()
        (d / op[1]).write_bytes(data[: int(len(data) * op[2])])
    elif kind == "flip":
        (d / op[1]).write_bytes(_flip((d / op[1]).read_bytes(), op[2], op[3]))
    elif kind == "delete":
        (d / op[1]).unlink()
    elif kind == "replace":
        (d / op[1]).write_bytes(op[2])
    elif kind == "json":
        (d / "metrics.json").write_text(json.dumps(op[1]))
    elif kind == "metric":
        try:
            metrics = json.loads((d / "metrics.json").read_text())
            metrics[op[1]] = op[2]
        except (ValueError, TypeError, OSError):
            return
        (d / "metrics.json").write_text(json.dumps(metrics))
    elif kind == "npz":
        try:
            _apply_npz(d / NPZ, op[1])
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            return  # already corrupt beyond reading: nothing to rewrite
    if draw_toml is not None:
        (d / "scenario.toml").write_bytes(draw_toml)


@st.composite
def run_dir_corruption(draw: Any) -> tuple[list[tuple], bytes | None]:
    ops = draw(st.lists(corruptions, min_size=1, max_size=3))
    toml = draw(st.one_of(st.none(), st.none(), file_bytes(BASE_SCENARIO)))
    return ops, toml


def _corrupted_copy(run_dir: Path, tmp: str, case: tuple) -> Path:
    d = Path(tmp) / "run"
    shutil.copytree(run_dir, d)
    ops, toml = case
    for i, op in enumerate(ops):
        _corrupt(d, op, toml if i == 0 else None)
    return d


RUN_DIR_SETTINGS = settings(SETTINGS, max_examples=examples(25))


@RUN_DIR_SETTINGS
@given(case=run_dir_corruption())
def test_report_corrupt_run_dir(run_dir, case):
    with tempfile.TemporaryDirectory() as tmp:
        check("report", str(_corrupted_copy(run_dir, tmp, case)))


@RUN_DIR_SETTINGS
@given(case=run_dir_corruption())
def test_animate_corrupt_run_dir(run_dir, case):
    with tempfile.TemporaryDirectory() as tmp:
        d = _corrupted_copy(run_dir, tmp, case)
        check("animate", str(d), "--format", "gif", "--fps", "2", "--speed", "10")


@RUN_DIR_SETTINGS
@given(case=run_dir_corruption(), fmt=st.sampled_from(["csv", "mcap"]))
def test_export_corrupt_run_dir(run_dir, case, fmt):
    with tempfile.TemporaryDirectory() as tmp:
        check("export", str(_corrupted_copy(run_dir, tmp, case)), "--format", fmt)


# ---------------------------------------------------------------- the cases of issue 9


@pytest.mark.parametrize(
    ("name", "content", "needle"),
    [
        ("bin.toml", b"\x89PNG\r\n\x1a\n\x00", "not a UTF-8 text file (byte 0x89 at position 0)"),
        ("latin.toml", 'name = "café"\n'.encode("latin-1"), "byte 0xe9 at position 11"),
        ("bad.toml", b'name = "x"\n\n[sim\n', "not valid TOML (line 3"),
        ("nul.toml", b"name = 1\x00", "NUL byte"),
    ],
)
@pytest.mark.parametrize("command", ["run", "show", "sweep", "compare"])
def test_undecodable_file_one_line(tmp_path, command, name, content, needle):
    path = tmp_path / name
    path.write_bytes(content)
    extra = ["--out", str(tmp_path / "o")] if command != "show" else []
    code, _, stderr = check(command, str(path), *extra)
    assert code == 2
    assert needle in stderr and str(path) in stderr


@pytest.mark.parametrize("command", ["run", "show", "sweep", "compare"])
def test_directory_as_file_one_line(tmp_path, command):
    code, _, stderr = check(command, str(tmp_path))
    assert code == 2 and "is a directory" in stderr


def test_sweep_scenario_not_utf8(tmp_path):
    (tmp_path / "scenario.toml").write_bytes(b"\xff\xfe")
    (tmp_path / "sweep.toml").write_bytes(_toml(dict(BASE_SWEEP, scenario="scenario.toml")))
    code, _, stderr = check("sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "o"))
    assert code == 2
    assert "scenario 'scenario.toml': not a UTF-8 text file (byte 0xff at position 0)" in stderr


@pytest.mark.parametrize(
    ("op", "needle"),
    [
        (("zero", NPZ), "timeseries.npz: empty file"),
        (("truncate", NPZ, 0.5), "timeseries.npz: truncated or corrupt"),
        (("json", []), "metrics.json: holds a JSON list, expected an object"),
        (("replace", "metrics.json", b"\xff{}"), "metrics.json: not a UTF-8 text file"),
        (("replace", "metrics.json", b"{"), "metrics.json: not valid JSON"),
        (("metric", "seed", "x"), "metrics.json: seed is 'x'"),
        (("replace", "scenario.toml", b"\x89PNG"), "scenario.toml: not a UTF-8 text file"),
        (("replace", "scenario.toml", b"[x"), "scenario.toml: not valid TOML"),
        (("npz", ("drop", "gps")), "no gps array"),
        (("npz", ("reshape", "theta", "cut")), "theta has shape"),
        (("npz", ("reshape", "q_true", "robots")), "q_true has shape"),
        (("npz", ("reshape", "range_measured", "flat")), "range_measured has shape"),
        (("npz", ("dtype", "gps", "float32")), "gps has dtype float32, expected bool"),
        (("npz", ("dtype", "q_true", "U3")), "q_true has dtype <U"),
        (("npz", ("values", "mode", 0.0)), "mode has values outside 0, 1, 2"),
        (("npz", ("values", "t", np.nan)), "t is not a finite increasing"),
        (("npz", ("values", "theta", np.inf)), "theta holds infinite or NaN values"),
        (("npz", ("values", "q_true", 1e300)), "q_true holds positions beyond ±1e+09 m"),
        (("npz", ("version", 2)), "format version 2"),
    ],
)
@pytest.mark.parametrize("command", ["report", "export"])
def test_corrupt_run_dir_one_line(run_dir, tmp_path, command, op, needle):
    d = tmp_path / "run"
    shutil.copytree(run_dir, d)
    if op[0] == "zero":
        (d / NPZ).write_bytes(b"")
    else:
        _corrupt(d, op, None)
    code, _, stderr = check(command, str(d))
    assert code == 2 and needle in stderr, stderr


def test_unreadable_file_one_line(tmp_path, monkeypatch):
    path = tmp_path / "locked.toml"
    path.write_text('name = "x"\n')

    def denied(self):
        raise PermissionError(13, "Permission denied", str(self))

    monkeypatch.setattr(Path, "read_bytes", denied)  # root reads any file: simulate it
    code, _, stderr = check("show", str(path))
    assert code == 2 and f"{path}: cannot read (Permission denied)" in stderr


def test_compare_reruns_a_corrupt_cached_time_series(tmp_path):
    args = (
        "compare", "paper", "--estimators", "avt", "--seeds", "1", "--noise-levels", "0.05",
        "--noise-seeds", "1", "--timeseries-seeds", "1", "--workers", "1", *CHEAP_SETS,
        "--out", str(tmp_path / "cmp"),
    )  # fmt: skip
    assert check(*args)[0] == 0
    cached = sorted((tmp_path / "cmp" / "timeseries").glob("*.npz"))
    assert cached
    for cut in (lambda data: data[: len(data) // 2], lambda data: b""):
        for path in cached:
            path.write_bytes(cut(path.read_bytes()))
        assert check(*args)[0] == 0
        assert all(np.load(path)["t"].size for path in cached)  # written again


def test_a_key_with_a_newline_is_still_one_line(tmp_path):
    """Error messages quote user input (keys, values); a newline in it must not break the
    one-line rule, whether the key comes from a file or from --set."""
    path = tmp_path / "nl.toml"
    path.write_bytes(b'"a\\nb" = 1\n' + _toml(BASE_SCENARIO))
    check("show", str(path))
    check("run", "--set", "a\nb=1", "--out", str(tmp_path / "o"))


def test_sweep_grid_of_dates_one_line(tmp_path):
    """TOML dates are values too: a grid of them is rejected in one line, not a TypeError."""
    path = tmp_path / "sweep.toml"
    path.write_text('scenario = "paper"\nseeds = 1\n[grid]\nname = [2000-01-01 00:00:00]\n')
    code, _, stderr = check("sweep", str(path), "--workers", "1", "--out", str(tmp_path / "o"))
    assert code == 2 and 'grid."name"' in stderr
