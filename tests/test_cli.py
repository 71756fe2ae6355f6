"""The command line: exit codes, one-line errors without tracebacks, run directory contents."""

from __future__ import annotations

import json
import tomllib

import pytest
from helpers import run_cli

avtflock = run_cli


def test_scenarios_lists_builtins():
    p = avtflock("scenarios")
    assert p.returncode == 0
    assert "paper " in p.stdout and "paper-table1" in p.stdout


def test_show_prints_every_key_as_valid_toml():
    p = avtflock("show", "paper", "--set", "flocking.pi.kp_alpha=2.5")
    assert p.returncode == 0, p.stderr
    data = tomllib.loads(p.stdout)
    assert data["flocking"]["pi"]["kp_alpha"] == 2.5
    assert data["sensors"]["gps"]["never"] == [6]
    assert data["sensors"]["gps"]["lost_at"] == {"3": 600.0}


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "--set", "flocking.hh=1"], "flocking.hh: unknown key"),
        (["run", "--set", "flocking.h=1.5"], "flocking.h:"),
        (["run", "--set", "sensors.gps.never=[9]"], "robot id 9"),
        (["run", "--set", "estimator.avt.delta_min=0.9"], "delta_min"),
        (["run", "--set", "sensors.range.noise_std=-1"], "noise_std"),
        (["run", "--estimator", "kalman"], "estimator.kind"),
        (["run", "--set", "novalue"], "dotted.key=value"),
        (["run", "no-such-scenario"], "neither a built-in"),
        (["show", "paper", "--set", "robots.count=0"], "robots.count"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, needle, tmp_path):
    p = avtflock(*args, "--out", str(tmp_path)) if args[0] == "run" else avtflock(*args)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [ln for ln in p.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, p.stderr
    assert needle in lines[0]
    assert "Traceback" not in p.stderr


def test_run_writes_run_directory(tmp_path):
    out = tmp_path / "run"
    p = avtflock(
        "run",
        "paper",
        "--out",
        str(out),
        "--seed",
        "4",
        "--estimator",
        "raw",
        "--set",
        "simulation.duration=6",
        "--set",
        "simulation.settle_time=2",
    )
    assert p.returncode == 0, p.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["seed"] == 4 and metrics["estimator"] == "raw"
    assert metrics["scenario"] == "paper" and metrics["n_robots"] == 6
    assert set(metrics["position_rmse_m"]) == {"6"}
    for name in ("timeseries.npz", "scenario.toml", "trajectories.png", "ranges.png"):
        assert (out / name).stat().st_size > 0, name
    assert tomllib.loads((out / "scenario.toml").read_text())["simulation"]["duration"] == 6.0
    assert str(out) in p.stdout


def test_warning_is_printed_but_run_proceeds(tmp_path):
    p = avtflock(
        "run",
        "--out",
        str(tmp_path),
        "--no-plots",
        "--set",
        "simulation.duration=1",
        "--set",
        "estimator.avt.delta_min=0.02",
    )
    assert p.returncode == 0, p.stderr
    assert "warning:" in p.stderr and "delta_min" in p.stderr


def test_run_help_lists_every_estimator():
    from avtflock.sim.scenario import ESTIMATOR_KINDS

    p = avtflock("run", "--help")
    assert p.returncode == 0
    assert ", ".join(ESTIMATOR_KINDS) in " ".join(p.stdout.replace("│", " ").split())


def test_headline_table_summarises_a_swarm_of_per_robot_values():
    from avtflock.cli._commands import MAX_LISTED_ROBOTS, _fmt

    few = {"3": 0.1, "6": 0.25}
    assert _fmt(few) == "robot 3: 0.1, robot 6: 0.25"
    many = {str(i): i / 1000 for i in range(1, 1001)}
    assert len(many) > MAX_LISTED_ROBOTS
    assert _fmt(many) == "1 000 robots, median 0.501, max 1 (each in metrics.json)"


@pytest.mark.parametrize(
    ("library", "shown"),
    [
        (
            "scheduler= and dask_local=True exclude each other",
            "--scheduler and --dask-local exclude each other",
        ),
        (
            "workers: not used with scheduler= (the cluster has its workers)",
            "--workers: not used with --scheduler (the cluster has its workers)",
        ),
        ("workers: need at least 1 (got 0)", "--workers: need at least 1 (got 0)"),
        (
            "scheduler=/dask_local=True need Dask: install avtflock[dask]",
            "--scheduler/--dask-local need Dask: install avtflock[dask]",
        ),
        (
            "scheduler='tcp://host:8786': cannot connect (timed out)",
            "--scheduler tcp://host:8786: cannot connect (timed out)",
        ),
        ("or pass workers=1 to run in this process", "or pass --workers 1 to run in this process"),
        ('grid."robots.count": value 3 rejected', 'grid."robots.count": value 3 rejected'),
        ("the cluster has its workers", "the cluster has its workers"),
    ],
)
def test_sweep_errors_name_the_options_as_typed(library, shown):
    from avtflock.cli._errors import _as_options

    assert _as_options(library) == shown
