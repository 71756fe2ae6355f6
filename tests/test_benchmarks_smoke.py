"""Smoke tests of the benchmarks (benchmarks/): the dense baseline and `run.py --quick`.

Nothing here is timed; the benchmarks themselves run with `make bench`.
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import avtflock

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"


@pytest.fixture(scope="module")
def baseline():
    spec = importlib.util.spec_from_file_location("bench_baseline", BENCH / "baseline.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while executing it
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def _load(name, overrides):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", avtflock.ScenarioWarning)
        return avtflock.load_scenario(name, overrides)


def _offset_points(pose, l_off):
    return pose[:, :2] + l_off * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])


def test_baseline_is_finite_and_flock_moves_to_the_reference(baseline):
    # The paper's flock with its goal far away from t = 0: 10 s of the baseline.
    sc = _load(
        "paper",
        {
            "simulation.duration": 10.0,
            "reference.segments": [{"kind": "point", "start": 0.0, "position": [-4.0, 4.0]}],
        },
    )
    res = baseline.simulate_baseline(sc, seed=1, n_steps=500)
    assert res.n_steps == 500 and res.wall_time_s > 0
    assert np.all(np.isfinite(res.pose)) and np.all(np.isfinite(res.belief))
    goal = np.array([-4.0, 4.0])
    start = np.linalg.norm(_offset_points(res.initial_pose, 0.01).mean(axis=0) - goal)
    end = np.linalg.norm(_offset_points(res.pose, 0.01).mean(axis=0) - goal)
    assert end < start - 1.0  # ≤ 0.3 m/s for 10 s: about 3 m closer at most
    assert baseline.run_baseline(sc, 1, 5) > 0


@pytest.mark.parametrize(
    "name, overrides, n_steps",
    [
        ("paper", {"simulation.duration": 14.0}, 700),
        # the obstacle moved into the starting area: β terms, shared with neighbours
        ("paper", {"simulation.duration": 6.0, "obstacles.circles.0.center": [4.0, 0.5]}, 300),
        # cell-list engine path, 10 % GPS-denied robots ranging their 8 nearest anchors
        ("swarm", {"robots.count": 100, "simulation.duration": 2.0}, 100),
    ],
)
def test_baseline_does_the_engines_physics(baseline, name, overrides, n_steps):
    # Without noise both follow the same trajectory (each has its own noise generator).
    sc = _load(
        name,
        {**overrides, "sensors.range.noise_std": 0.0, "simulation.record_dt": 0.02},
    )
    ref = avtflock.simulate(sc, seed=2)
    res = baseline.simulate_baseline(sc, seed=2, n_steps=n_steps)
    l_off = sc.robots.offset
    np.testing.assert_allclose(_offset_points(res.initial_pose, l_off), ref.q_true[0])
    assert (ref.mode[1:] == 1).any()  # multilateration of GPS-denied robots was exercised
    np.testing.assert_allclose(_offset_points(res.pose, l_off), ref.q_true[n_steps], atol=1e-8)


def test_run_quick_prints_a_numeric_table(tmp_path):
    out = tmp_path / "results.md"
    src = str(Path(avtflock.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, str(BENCH / "run.py"), "--quick", "--cases", "paper", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("| paper |")]
    assert len(rows) == 1, proc.stdout
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    # case | N | no GPS | steps | wall s | steps/s | µs per robot-step | peak RSS | steps/s beside
    # a busy process | baseline | ×
    assert cells[1] == "6"
    number = re.compile(r"^[0-9][0-9 ]*(\.[0-9]+)?(e[+-]?[0-9]+)?×?$")
    for cell in cells[3:]:
        assert number.match(cell), (cell, rows[0])
    assert out.read_text().startswith("| case | N |")
    assert out.with_suffix(".json").exists()


def test_run_quick_end_to_end_records_wall_rss_and_report_size(tmp_path):
    # `--cases e2e` alone: one fresh `avtflock run swarm` (100 robots, 1 s, figures and
    # report); its section is spliced into an existing results file, the rest kept.
    out = tmp_path / "results.md"
    out.write_text("| case | N |\n|---|---|\n| paper | 6 |\n")
    out.with_suffix(".json").write_text('{"cases": [1]}\n')
    src = str(Path(avtflock.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, str(BENCH / "run.py"), "--quick", "--cases", "e2e", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("| `avtflock run swarm")]
    assert len(rows) == 1, proc.stdout
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    # command | N | wall s | CPU s | peak RSS MB | report.html MB | exit
    assert cells[0] == "`avtflock run swarm --set robots.count=100 --set simulation.duration=1`"
    assert cells[1] == "100" and cells[-1] == "0"
    for cell in cells[2:6]:
        assert float(cell.replace(" ", "")) > 0, rows[0]
    text = out.read_text()
    assert text.startswith("| case | N |\n|---|---|\n| paper | 6 |\n")  # kept
    assert text.count("<!-- e2e -->") == 1 and rows[0] in text
    raw = json.loads(out.with_suffix(".json").read_text())
    assert raw["cases"] == [1]
    (run,) = raw["e2e"]["runs"]
    assert run["ok"] and run["exit_code"] == 0 and run["peak_rss_mb"] > 50
    assert run["report_mb"] > 4 and "report.html" in run["files"]


def test_replay_benchmark_quick_runs_and_prints_its_tables():
    """`benchmarks/replay.py --quick`: the libRSF table with every replayable estimator and a
    2-minute synthetic 20-robot log (nothing timed here)."""
    proc = subprocess.run(
        [sys.executable, str(BENCH / "replay.py"), "--quick"],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "| pose-ekf |" in proc.stdout and "24,000 readings" in proc.stdout
    raw = re.search(r"\| raw \| [\d.]+ \| ([\d.]+) \|", proc.stdout)
    assert raw and abs(float(raw.group(1)) - 0.215) < 0.002


def test_memory_benchmark_reports_peak_and_bytes_per_robot():
    """`benchmarks/memory.py` on two small swarms: a row per size and the per-robot line."""
    proc = subprocess.run(
        [sys.executable, str(BENCH / "memory.py"), "--sizes", "100,300", "--duration", "1",
         "--no-write"],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    rows = [ln for ln in proc.stdout.splitlines() if re.match(r"^\| (100|300) \|", ln)]
    assert len(rows) == 2, proc.stdout
    assert re.search(r"Per robot \(slope from N = 100 to 300\): -?\d+ B", proc.stdout)


def test_perf_profile_names_parts_and_keeps_the_other_sections(tmp_path, monkeypatch):
    """benchmarks/perf_profile.py (perf + gdb, not run here): kernels map to the step's parts
    (demangled by gdb or not), and its section replaces only itself in results.md."""
    monkeypatch.syspath_prepend(str(BENCH))
    spec = importlib.util.spec_from_file_location("bench_perf_profile", BENCH / "perf_profile.py")
    pp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pp)
    assert pp._part("avtflock::sim::_cells::cell_walk").startswith("neighbour search")
    assert pp._part("avtflock::estimation::avt::avt_channel_update").startswith("range filters")
    assert pp._part("avtflock::model::flocking::alpha_sums_pairwise").startswith("flocking")
    assert pp._part("_ZN8avtflock3sim10_recording27record_sampleB4v3").startswith("recording")
    assert pp._part("_ZN8avtflock3sim5_loop30run_chunk_serial").startswith("the loop")
    assert pp._part("libm __cos_fma (/usr/lib/libm.so.6)").startswith("libm")
    assert pp._part("PyObject_GetBuffer (libpython)").startswith("other")
    out = tmp_path / "results.md"
    out.write_text("table\n\n<!-- profile -->\nold\n<!-- /profile -->\n\n<!-- e2e -->\ne\n")
    text = pp.splice(out, "<!-- profile -->\nnew\n<!-- /profile -->\n", pp.BEGIN, pp.END)
    assert "new" in text and "old" not in text
    assert text.startswith("table") and "<!-- e2e -->" in text
