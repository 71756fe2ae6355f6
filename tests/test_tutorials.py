"""The tutorials of the documentation site (docs/tutorials/NN_*.py) run, as scripts.

Each tutorial is a jupytext "percent" script: plain Python that a reader runs with
``python docs/tutorials/NN_name.py`` (or opens as a notebook). Here each one runs as a
subprocess in an empty temporary directory, as a reader would, and must exit 0 and write the
files it says it writes (its "Writes, in the current directory:" paragraph names them; the
test checks that the paragraph and :data:`WRITES` agree). So a tutorial never goes stale.

Each takes 5-25 s with the engine compiled; the first one in a fresh checkout also compiles
the engine (a couple of minutes, cached afterwards), hence the generous timeout.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIALS = ROOT / "docs" / "tutorials"

#: What each tutorial writes into its working directory (files and directories).
WRITES = {
    "01_paper.py": [
        "paper-avt/metrics.json",
        "paper-avt/timeseries.npz",
        "paper-avt/scenario.toml",
        "paper-avt/trajectories.png",
        "paper-avt/estimation_error.png",
        "paper-avt/report.html",
        "paper-raw/report.html",
        "paper_error.png",
    ],
    "02_change_a_scenario.py": [
        "my.toml",
        "results/my/metrics.json",
        "results/my/report.html",
        "results/my/trajectories.png",
        "noise.png",
    ],
    "03_estimators.py": [
        "avt_channel.png",
        "estimators.png",
        "compare/compare.md",
        "compare/compare.csv",
        "compare/error_vs_time.png",
        "compare/rmse_vs_noise.png",
    ],
    "04_replay_real_data.py": [
        "replay_error.png",
        "residuals.png",
        "uwb-sensor.toml",
        "results/replay-uwb/metrics.json",
        "results/replay-uwb/compare.md",
        "results/replay-uwb/trajectory.png",
    ],
}

#: Seconds a tutorial may take (the first may compile the engine; see the module docstring).
TIMEOUT = 900


def test_every_tutorial_is_listed():
    scripts = sorted(p.name for p in TUTORIALS.glob("[0-9][0-9]_*.py"))
    assert scripts == sorted(WRITES), "add the new tutorial's files to WRITES"


@pytest.mark.parametrize("name", sorted(WRITES))
def test_tutorial_says_what_it_writes(name):
    text = (TUTORIALS / name).read_text(encoding="utf-8")
    match = re.search(r"# Writes, in the current directory:(.*?)\n#\s*\n", text + "\n#\n", re.S)
    assert match, f"{name}: no 'Writes, in the current directory:' paragraph"
    said = set(re.findall(r"`([^`]+)`", match.group(1)))
    for path in WRITES[name]:
        top = path.split("/")[0]
        assert (
            path in said
            or f"{top}/" in said
            or top in said
            or ("/" in path and path.rsplit("/", 1)[0] + "/" in said)
        ), f"{name}: writes {path} but does not say so"


@pytest.mark.parametrize("name", sorted(WRITES))
def test_tutorial_runs(name, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, str(TUTORIALS / name)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    seconds = time.perf_counter() - start
    print(f"{name}: {seconds:.1f} s")
    assert done.returncode == 0, f"{name} failed:\n{done.stdout[-3000:]}\n{done.stderr[-5000:]}"
    assert "Traceback" not in done.stderr, done.stderr[-5000:]
    missing = [p for p in WRITES[name] if not (tmp_path / p).exists()]
    assert not missing, f"{name} did not write {missing}"
