"""The public API: ``avtflock.__all__`` is curated (this list changes only on purpose), every
name in it resolves and is documented, and the front door of the docstring works."""

from __future__ import annotations

import inspect
import subprocess
import sys

import avtflock

PUBLIC = {
    # run a scenario
    "load_scenario", "builtin_scenarios", "simulate", "Simulation", "Scenario", "SimulationResult",
    "BatchSimulation",
    "ESTIMATOR_KINDS", "ScenarioError", "ScenarioWarning",
    # run directories
    "save_run", "load_run", "load_series", "run_directory", "RunDirectoryError",
    "OutputDirectoryError", "RunDirectoryBusyError",
    # many runs
    "run_sweep", "load_sweep", "run_compare",
    # the estimation building blocks as standalone tools
    "AdaptiveValueTracker", "AVTParams", "Feedback", "multilaterate", "multilaterate_batch",
    "DegenerateGeometryError",
    # the on-board robot (what one robot runs: a ROS 2 node, a Robotarium script)
    "Robot", "Broadcast",
    "__version__",
}  # fmt: skip


def test_all_is_the_curated_list():
    assert set(avtflock.__all__) == PUBLIC
    assert len(avtflock.__all__) == len(set(avtflock.__all__))


def test_every_public_name_resolves_and_is_documented():
    for name in PUBLIC - {"__version__", "ESTIMATOR_KINDS"}:
        obj = getattr(avtflock, name)
        assert inspect.getdoc(obj), f"avtflock.{name} has no docstring"
    assert "avt" in avtflock.ESTIMATOR_KINDS


def test_star_import_gives_exactly_the_public_names():
    code = "from avtflock import *; print(sorted(k for k in dir() if not k.startswith('__')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert eval(out.stdout) == sorted(PUBLIC - {"__version__"})


def test_importing_the_package_does_not_import_matplotlib():
    code = "import sys, avtflock; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
