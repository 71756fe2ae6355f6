"""Helpers shared by the test modules: running the command line and reading its errors."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

SRC = Path(__file__).resolve().parents[1] / "src"


def run_cli(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``python -m avtflock.cli ARGS`` in a fresh process (the real entry point, exit codes and
    all), on this checkout's sources, with a wide terminal."""
    env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
    return subprocess.run(
        [sys.executable, "-m", "avtflock.cli", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=timeout,
    )


def invoke(*args: str) -> Any:
    """The typer app in this process (typer.testing.CliRunner): fast, for many small calls."""
    from typer.testing import CliRunner

    from avtflock.cli import app

    return CliRunner().invoke(app, list(args))


def one_error_line(res: Any) -> str:
    """The single stderr line of a CliRunner result that must have failed with exit code 2."""
    assert res.exit_code == 2, (res.exit_code, res.output)
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert "Traceback" not in res.output + res.stderr
    return lines[0]


def small_swarm(seed: int, **overrides: Any) -> Any:
    """A short run of the built-in ``swarm`` (300 robots, cell lists) with ``overrides``
    (dotted keys, ``__`` for ``.``), its warnings (settle time etc.) silenced: for the tests
    of large-swarm figures, reports and animations."""
    import warnings

    from avtflock import load_scenario, simulate

    keys = {"robots.count": 300, "simulation.settle_time": 1.0}
    keys.update({k.replace("__", "."): v for k, v in overrides.items()})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scenario = load_scenario("swarm", keys)
    return simulate(scenario, seed=seed)
