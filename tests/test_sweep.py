"""Sweeps: validation before any run, content-hashed resumable runs, executors that agree.

The reference sweep is the required 2 noise levels × 2 swarm sizes × 5 seeds of tiny paper
runs (5 s simulated), run once in-process; the local pool, the Dask LocalCluster and a sweep
killed midway and resumed must all give the same tables (wall time aside).
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import SRC, run_cli

from avtflock.experiments import _executors
from avtflock.experiments import sweep as sw
from avtflock.experiments.sweep import (
    SweepError,
    SweepInterrupted,
    SweepRunError,
    aggregate,
    flatten_metrics,
    load_sweep,
    run_hash,
    run_sweep,
)

TINY = """\
scenario = "paper"
seeds = 5
metrics = ["position_rmse_all_m", "min_interrobot_distance_m", "position_rmse_m"]

[set]
"simulation.duration" = 5.0
"simulation.record_dt" = 0.1
"simulation.settle_time" = 2.0

[grid]
"sensors.range.noise_std" = [0.02, 0.05]
"robots.count" = [6, 7]
"""
KEYS = ("sensors.range.noise_std", "robots.count")


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return run_cli(*args, cwd=cwd, timeout=240)


def _table(path: Path, drop: tuple[str, ...] = ("wall_time_s",)) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in drop} for row in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("sweepfile") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def reference(sweep_file, tmp_path_factory):
    """The uninterrupted sweep, in this process (workers=1)."""
    out = tmp_path_factory.mktemp("reference")
    return run_sweep(sweep_file, out, workers=1)


# ---------------------------------------------------------------- the reference sweep


def test_reference_writes_every_run_and_the_tables(reference, sweep_file):
    out = reference.out_dir
    assert reference.n_total == 20 and reference.n_run == 20 and reference.n_skipped == 0
    assert (out / "sweep.toml").read_text() == sweep_file.read_text()
    records = sorted((out / "runs").glob("*.json"))
    assert len(records) == 20
    rows = _table(out / "runs.csv", drop=())
    assert len(rows) == 20
    assert list(rows[0])[:4] == ["run", *KEYS, "seed"]
    assert {r["run"] for r in rows} == {p.stem for p in records}
    # Grid × seed order, first key outermost; per-robot metrics flattened.
    assert [(r["sensors.range.noise_std"], r["robots.count"], r["seed"]) for r in rows[:6]] == [
        ("0.02", "6", str(s)) for s in range(5)
    ] + [("0.02", "7", "0")]
    assert "position_rmse_m.6" in rows[0] and "wall_time_s" in rows[0]
    assert reference.metrics == (
        "position_rmse_all_m",
        "min_interrobot_distance_m",
        "position_rmse_m.6",
    )
    agg = _table(out / "aggregate.csv")
    assert len(agg) == 4 * 3
    assert list(agg[0]) == [*KEYS, "metric", "n", "mean", "std", "ci95"]
    assert all(r["n"] == "5" for r in agg)


def test_record_is_keyed_by_the_content_hash(reference):
    path = next((reference.out_dir / "runs").glob("*.json"))
    rec = json.loads(path.read_text())
    assert rec["run"] == path.stem
    assert rec["run"] == run_hash(rec["scenario_toml"], rec["overrides"], rec["seed"])
    assert rec["overrides"]["simulation.duration"] == 5.0
    assert set(rec["point"]) == set(KEYS)
    row = next(r for r in reference.rows if r["run"] == rec["run"])
    assert row == {"run": rec["run"], **rec["point"], "seed": rec["seed"]} | flatten_metrics(
        rec["metrics"]
    )


def test_parquet_holds_the_same_rows(reference):
    pq = pytest.importorskip("pyarrow.parquet")
    assert pq.read_table(reference.out_dir / "runs.parquet").to_pylist() == reference.rows


def test_dataframes(reference):
    pytest.importorskip("pandas")
    df = reference.runs_frame()
    assert df.shape[0] == 20 and list(df.columns[:4]) == ["run", *KEYS, "seed"]
    agg = reference.aggregate_frame()
    assert set(agg["metric"]) == set(reference.metrics)


def test_rerunning_a_finished_sweep_runs_nothing(reference, sweep_file, monkeypatch):
    records = sorted((reference.out_dir / "runs").glob("*.json"))
    mtimes = [p.stat().st_mtime_ns for p in records]

    def no_run(*args, **kwargs):
        raise AssertionError("a finished run was run again")

    monkeypatch.setattr(_executors, "_run_one", no_run)
    seen = []
    again = run_sweep(
        sweep_file, reference.out_dir, workers=1, progress=lambda d, t: seen.append(d)
    )
    assert again.n_run == 0 and again.n_skipped == 20
    assert seen == [20]
    assert [p.stat().st_mtime_ns for p in records] == mtimes
    assert again.rows == reference.rows and again.aggregate == reference.aggregate


# ---------------------------------------------------------------- executors agree


def test_two_workers_give_the_same_tables(reference, sweep_file, tmp_path):
    p = _cli("sweep", str(sweep_file), "--out", str(tmp_path), "--workers", "2")
    assert p.returncode == 0, p.stderr
    assert "20 runs: 20 new, 0 already done" in p.stdout
    assert _table(tmp_path / "runs.csv") == _table(reference.out_dir / "runs.csv")
    assert (tmp_path / "aggregate.csv").read_text() == (
        reference.out_dir / "aggregate.csv"
    ).read_text()
    for metric in reference.metrics:
        assert (tmp_path / f"{metric}.png").read_bytes()[:4] == b"\x89PNG"


def test_dask_local_gives_the_same_tables(reference, sweep_file, tmp_path):
    pytest.importorskip("distributed")
    p = _cli(
        "sweep", str(sweep_file), "--out", str(tmp_path), "--dask-local", "--workers", "2",
        "--no-plots",
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert _table(tmp_path / "runs.csv") == _table(reference.out_dir / "runs.csv")
    assert (tmp_path / "aggregate.csv").read_text() == (
        reference.out_dir / "aggregate.csv"
    ).read_text()


def _start(sweep_file: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
    cmd = [sys.executable, "-m", "avtflock.cli", "sweep", str(sweep_file), "--out", str(out)]
    return subprocess.Popen(
        [*cmd, "--no-plots", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # its own process group, so that we can see its workers go
        preexec_fn=_default_sigint,
    )


def _default_sigint() -> None:
    # As from a terminal: where these tests run SIGINT may be inherited ignored (a shell's
    # background job), and an ignored SIGINT would be inherited by the sweep's workers too.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_runs(out: Path, n: int, proc: subprocess.Popen, timeout: float = 60.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done = len(list((out / "runs").glob("*.json"))) if (out / "runs").is_dir() else 0
        if done >= n or proc.poll() is not None:
            return done
        time.sleep(0.01)
    raise AssertionError(f"no {n} runs after {timeout} s")


def _group_gone(pgid: int, timeout: float = 15.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.1)
    os.killpg(pgid, signal.SIGKILL)
    return False


def test_killed_midway_then_resumed_gives_the_same_tables(reference, sweep_file, tmp_path):
    proc = _start(sweep_file, tmp_path, "--workers", "2")
    done = _wait_for_runs(tmp_path, 3, proc)
    os.kill(proc.pid, signal.SIGKILL)  # the main process only: its workers must notice
    proc.communicate(timeout=30)
    assert _group_gone(proc.pid), "worker processes outlived the killed sweep"
    kept = sorted((tmp_path / "runs").glob("*.json"))
    assert 3 <= done <= len(kept) < 20, "the sweep was not killed midway"
    for path in kept:  # atomic writes: no half-written record
        assert json.loads(path.read_text())["run"] == path.stem
    assert not (tmp_path / "runs.csv").exists()

    p = _cli("sweep", str(sweep_file), "--out", str(tmp_path), "--workers", "2", "--no-plots")
    assert p.returncode == 0, p.stderr
    assert f"20 runs: {20 - len(kept)} new, {len(kept)} already done" in p.stdout
    assert _table(tmp_path / "runs.csv") == _table(reference.out_dir / "runs.csv")
    assert (tmp_path / "aggregate.csv").read_text() == (
        reference.out_dir / "aggregate.csv"
    ).read_text()


def test_ctrl_c_cancels_and_says_how_many_are_done(sweep_file, tmp_path):
    proc = _start(sweep_file, tmp_path, "--workers", "2")
    _wait_for_runs(tmp_path, 2, proc)
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal does: the whole process group
    _, stderr = proc.communicate(timeout=30)
    assert _group_gone(proc.pid)
    if proc.returncode == 0:
        pytest.skip("the sweep finished before Ctrl-C arrived")
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    done = len(list((tmp_path / "runs").glob("*.json")))
    assert f"interrupted: {done} of 20 runs done" in stderr


SLOW_WORKER_START = """\
import sys, time
if "--multiprocessing-fork" in sys.argv:  # only the pool's spawned workers start slowly
    time.sleep(4)
"""


def _start_with_slow_workers(sweep_file: Path, out: Path, site: Path) -> subprocess.Popen:
    """A sweep on 2 workers whose start-up (before any import) takes 4 s, as the import of
    numba can on a loaded machine; returns once both workers exist."""
    site.mkdir()
    (site / "sitecustomize.py").write_text(SLOW_WORKER_START)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(SRC)])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "avtflock.cli", "sweep", str(sweep_file), "--out", str(out)]
        + ["--no-plots", "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if len(_workers_starting(proc.pid)) >= 2:
            return proc
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    raise AssertionError("the two workers did not start within 60 s")


def _workers_starting(pgid: int) -> list[int]:
    """The spawned workers in process group ``pgid`` that have got as far as deciding what
    SIGINT does (ignore it, or Python's KeyboardInterrupt): before, SIGINT kills silently."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            pid = int(cmdline.parent.name)
            if b"--multiprocessing-fork" not in cmdline.read_bytes() or os.getpgid(pid) != pgid:
                continue
            if _sigint_mask(pid, "SigCgt") or _sigint_mask(pid, "SigIgn"):
                found.append(pid)
        except (OSError, ProcessLookupError, ValueError):
            continue
    return found


def _sigint_mask(pid: int, field: str) -> bool:
    """Whether SIGINT is in the signal set ``field`` (SigIgn, SigCgt) of /proc/pid/status."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(f"{field}:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    raise ValueError(f"no {field} in /proc/{pid}/status")


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs Linux's /proc")
def test_workers_still_starting_exit_when_the_sweep_is_killed(sweep_file, tmp_path):
    proc = _start_with_slow_workers(sweep_file, tmp_path / "out", tmp_path / "site")
    os.kill(proc.pid, signal.SIGKILL)  # before the workers ran a line of avtflock
    proc.communicate(timeout=60)  # their pipes close once they are gone
    assert _group_gone(proc.pid), "worker processes outlived the killed sweep"


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs Linux's /proc")
def test_ctrl_c_while_workers_start_is_one_line_not_their_tracebacks(sweep_file, tmp_path):
    proc = _start_with_slow_workers(sweep_file, tmp_path / "out", tmp_path / "site")
    # A worker that takes Ctrl-C while it imports prints KeyboardInterrupt's traceback, unless
    # the sweep's SIGTERM kills it first (a race: this is how CI saw it, now and then).
    workers = _workers_starting(proc.pid)
    ignoring = [_sigint_mask(pid, "SigIgn") for pid in workers]
    os.killpg(proc.pid, signal.SIGINT)  # the whole group, workers included, as a terminal does
    _, stderr = proc.communicate(timeout=60)
    assert _group_gone(proc.pid)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert "interrupted: 0 of 20 runs done" in stderr
    assert ignoring == [True, True], "workers must ignore SIGINT from their first instruction"


def test_a_worker_whose_sweep_is_gone_exits_at_once():
    code = (
        "from avtflock.experiments._executors import _worker_init\n"
        "_worker_init(-1)\n"  # -1: never our parent's pid
        "print('still here')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert (p.returncode, p.stdout, p.stderr) == (1, "", ""), p.stdout + p.stderr


def test_a_failing_run_stops_the_sweep_and_keeps_the_others(sweep_file, tmp_path, monkeypatch):
    real = _executors._run_one

    def flaky(scenario_toml: str, seed: int):
        if seed == 2:
            raise RuntimeError("boom")
        return real(scenario_toml, seed)

    monkeypatch.setattr(_executors, "_run_one", flaky)
    with pytest.raises(SweepRunError, match=r"seed 2\) failed: RuntimeError: boom"):
        run_sweep(sweep_file, tmp_path, workers=1)
    assert len(list((tmp_path / "runs").glob("*.json"))) == 2  # seeds 0 and 1 of point 1
    assert not (tmp_path / "runs.csv").exists()


def test_keyboard_interrupt_in_process_becomes_sweep_interrupted(sweep_file, tmp_path, monkeypatch):
    real = _executors._run_one

    def interrupted(scenario_toml: str, seed: int):
        if seed == 1:
            raise KeyboardInterrupt
        return real(scenario_toml, seed)

    monkeypatch.setattr(_executors, "_run_one", interrupted)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(sweep_file, tmp_path, workers=1)
    assert (info.value.done, info.value.total) == (1, 20)


# ---------------------------------------------------------------- validation before any run


def _spec(**changes) -> dict:
    spec = {
        "scenario": "paper",
        "seeds": 2,
        "set": {"simulation.duration": 5.0},
        "grid": {"sensors.range.noise_std": [0.02, 0.05]},
    }
    spec.update(changes)
    return {k: v for k, v in spec.items() if v is not None}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"workers": 3}, "workers: unknown key in the sweep file"),
        (
            {"grid": {"sensors.range.noise_std": [0.02, -0.1]}},
            'grid."sensors.range.noise_std": value -0.1 rejected: sensors.range.noise_std: '
            "Input should be greater than or equal to 0",
        ),
        ({"grid": {"sensors.range.noise_std": []}}, 'grid."sensors.range.noise_std": empty'),
        ({"grid": {"sensors.range.noise_std": 0.1}}, 'grid."sensors.range.noise_std": expected a'),
        ({"grid": {"sensors.range.noise_std": [0.1, 0.1]}}, "value 0.1 appears twice"),
        ({"grid": {"sensors": {"range": {"noise_std": [0.1]}}}}, '"sensors.range.noise_std"'),
        ({"grid": {"sensors.range.noise_sd": [0.1]}}, "sensors.range.noise_sd: unknown key"),
        ({"grid": {"robots.count": [6, 3]}}, 'grid."robots.count": value 3 rejected'),
        ({"set": {"simulation": {"duration": 5.0}}}, "set.simulation: a table"),
        ({"set": {"simulation.dt": -1.0}}, 'set."simulation.dt": value -1.0 rejected'),
        ({"set": {"sensors.range.noise_std": 0.1}}, "also in the set table"),
        ({"seeds": 0}, "seeds: need at least 1 seed"),
        ({"seeds": [0, 0]}, "seeds: seed 0 appears twice"),
        ({"seeds": None}, "seeds: required key is missing"),
        ({"scenario": "nope"}, "scenario: 'nope' is neither a built-in"),
        ({"metrics": ["rmse"]}, "metrics: unknown metric 'rmse'"),
        ({"metrics": ["scenario"]}, "metrics: 'scenario' is not numeric"),
        ({"metrics": ["wall_time_s"]}, "metrics: 'wall_time_s' is not aggregated"),
        ({"metrics": ["position_rmse_m.9"]}, "robot id '9' does not exist"),
        (
            {"grid": {"robots.count": [6, 60]}},
            "grid point {robots.count = 60}, seed 0: robots.initial: cannot place 60 robots",
        ),
    ],
)
def test_bad_sweeps_fail_before_any_run(changes, message, tmp_path):
    with pytest.raises(SweepError) as info:
        run_sweep(_spec(**changes), tmp_path / "out")
    text = str(info.value)
    assert message in text
    assert "\n" not in text
    assert not (tmp_path / "out").exists()


def test_bad_sweep_file_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('scenario = "paper"\nseeds = 2\n[grid]\n"sensors.range.noise_std" = [-0.1]\n')
    p = _cli("sweep", str(bad), "--out", str(tmp_path / "out"))
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert lines[0].startswith('error: grid."sensors.range.noise_std": value -0.1 rejected')
    assert not (tmp_path / "out").exists()


def test_without_dask_the_dask_options_exit_2(sweep_file, tmp_path):
    # distributed made unimportable in the child, whether it is installed or not.
    code = (
        "import sys; sys.modules['distributed'] = None; sys.argv[0] = 'avtflock';"
        "from avtflock.cli import main; main()"
    )
    env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
    p = subprocess.run(
        [sys.executable, "-c", code, "sweep", str(sweep_file), "--out", str(tmp_path / "o")]
        + ["--dask-local"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert "error: --scheduler/--dask-local need Dask: install avtflock[dask]" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "runs").exists()


def test_option_conflicts(sweep_file, tmp_path):
    # The library names its parameters, never command-line options.
    with pytest.raises(SweepError, match="^scheduler= and dask_local=True exclude each other$"):
        run_sweep(sweep_file, tmp_path, scheduler="tcp://127.0.0.1:1", dask_local=True)
    with pytest.raises(SweepError, match="^workers: not used with scheduler= "):
        run_sweep(sweep_file, tmp_path, scheduler="tcp://127.0.0.1:1", workers=2)
    with pytest.raises(SweepError, match=r"^workers: need at least 1 \(got 0\)$"):
        run_sweep(sweep_file, tmp_path, workers=0)


def test_option_conflicts_are_reported_with_the_options_as_typed(sweep_file, tmp_path):
    from helpers import invoke, one_error_line

    out = str(tmp_path / "o")
    line = one_error_line(
        invoke("sweep", str(sweep_file), "--out", out, "--scheduler", "tcp://x:1", "--dask-local")
    )
    assert line == "error: --scheduler and --dask-local exclude each other"
    line = one_error_line(
        invoke("sweep", str(sweep_file), "--out", out, "--scheduler", "tcp://x:1", "--workers", "2")
    )
    assert line == "error: --workers: not used with --scheduler (the cluster has its workers)"


def test_plan_and_relative_scenario_path(tmp_path):
    scenario = tmp_path / "scenarios" / "mine.toml"
    scenario.parent.mkdir()
    p = _cli("show", "paper", "--set", "robots.count=7")
    assert p.returncode == 0, p.stderr
    scenario.write_text(p.stdout)
    spec = tmp_path / "s.toml"
    spec.write_text(
        'scenario = "scenarios/mine.toml"\nseeds = [3, 1]\n[set]\n"simulation.duration" = 1.0\n'
        '[grid]\n"estimator.kind" = ["avt", "raw"]\n"flocking.pi.kp_alpha" = [5.5, 3.0]\n'
    )
    plan = load_sweep(spec)
    assert plan.keys == ("estimator.kind", "flocking.pi.kp_alpha")
    assert plan.points[1] == {"estimator.kind": "avt", "flocking.pi.kp_alpha": 3.0}
    assert [r.seed for r in plan.runs[:2]] == [3, 1]
    assert len({r.run_id for r in plan.runs}) == 8
    assert "count = 7" in plan.runs[0].scenario_toml
    assert 'kind = "raw"' in plan.runs[-1].scenario_toml
    # The default metrics: every outcome, no bookkeeping.
    assert "position_rmse_all_m" in plan.metrics and "n_robots" not in plan.metrics


# ---------------------------------------------------------------- tables by hand


def test_run_hash_depends_on_scenario_overrides_and_seed():
    h = run_hash("a = 1\n", {"x.y": 1.0}, 0)
    assert h == run_hash("a = 1\n", {"x.y": 1.0}, 0) and len(h) == 64
    assert len({h, run_hash("a = 2\n", {"x.y": 1.0}, 0), run_hash("a = 1\n", {"x.y": 2.0}, 0)}) == 3
    assert run_hash("a = 1\n", {"x.y": 1.0}, 1) != h


def test_flatten_metrics():
    flat = flatten_metrics(
        {"seed": 3, "position_rmse_m": {"6": 0.2, "10": 0.3, "3": 0.1}, "x": None, "s": "avt"}
    )
    assert flat == {
        "position_rmse_m.3": 0.1,
        "position_rmse_m.6": 0.2,
        "position_rmse_m.10": 0.3,
        "x": None,
        "s": "avt",
    }


def test_aggregate_mean_and_ci_on_a_hand_made_table():
    rows = [
        {"k": 1, "m": 1.0, "wall_time_s": 9.0},
        {"k": 1, "m": 2.0, "wall_time_s": 9.0},
        {"k": 1, "m": 3.0, "wall_time_s": 9.0},
        {"k": 2, "m": 2.0},
        {"k": 2, "m": 4.0},
        {"k": 2, "m": None},  # a missing value is left out
        {"k": 3, "m": 5.0},
    ]
    out = aggregate(rows, ["k"], ["m", "wall_time_s"])
    assert [(r["k"], r["metric"], r["n"]) for r in out] == [(1, "m", 3), (2, "m", 2), (3, "m", 1)]
    one, two, three = out
    # t_{0.975, 2} = 4.302652729911275; s = 1 → half-width 4.3027 / √3
    assert one["mean"] == 2.0 and one["std"] == 1.0
    assert one["ci95"] == pytest.approx(2.4841377118, rel=1e-9)
    # t_{0.975, 1} = 12.706204736174698; s = √2 → half-width 12.7062 · √2 / √2
    assert two["mean"] == 3.0 and two["std"] == pytest.approx(math.sqrt(2))
    assert two["ci95"] == pytest.approx(12.706204736174698, rel=1e-9)
    assert three["mean"] == 5.0 and math.isnan(three["std"]) and math.isnan(three["ci95"])


def test_csv_cells(tmp_path):
    path = sw.write_csv(
        [{"a": 0.1, "b": None, "c": [1, 2]}, {"a": math.nan, "b": True, "d": "x"}],
        tmp_path / "t.csv",
    )
    assert path.read_text() == 'a,b,c,d\n0.1,,"[1, 2]",\n,true,,x\n'


# ---------------------------------------------------------------- figures


def test_plot_sweep_draws_one_line_per_other_key(reference, tmp_path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from avtflock.viz import sweep_figures

    fig = Figure()
    FigureCanvasAgg(fig)
    ax = sweep_figures.plot_sweep(reference, "position_rmse_all_m", ax=fig.subplots())
    lines = [c.lines[0] for c in ax.containers]  # errorbar: data line, caps, bars
    assert len(lines) == 2  # robots.count = 6 and 7
    assert all(line.get_gid() == "sweep" for line in lines)
    assert ax.get_xlabel() == "sensors.range.noise_std"
    x = sorted(lines[0].get_xdata())
    assert x[0] == pytest.approx(0.02, abs=1e-3) and x[1] == pytest.approx(0.05, abs=1e-3)
    with pytest.raises(ValueError, match="not an aggregated metric"):
        sweep_figures.plot_sweep(reference, "nope", ax=ax)
    paths = sweep_figures.save_sweep_figures(reference, tmp_path, metrics=["position_rmse_m.6"])
    assert [p.name for p in paths] == ["position_rmse_m.6.png"]


def test_plot_sweep_categorical_first_key():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from avtflock.viz import sweep_figures

    agg = [
        {"estimator.kind": kind, "metric": "m", "n": 3, "mean": mean, "std": 0.1, "ci95": 0.2}
        for kind, mean in (("avt", 0.05), ("raw", 0.09))
    ]
    result = sw.SweepResult(
        out_dir=Path("."),
        keys=("estimator.kind",),
        seeds=(0, 1, 2),
        metrics=("m",),
        rows=[],
        aggregate=agg,
        n_total=6,
        n_skipped=0,
        n_run=6,
        wall_time_s=0.0,
    )
    fig = Figure()
    FigureCanvasAgg(fig)
    ax = sweep_figures.plot_sweep(result, "m", ax=fig.subplots())
    assert [t.get_text() for t in ax.get_xticklabels()] == ["avt", "raw"]
