"""avtflock — multi-robot flocking when some robots have no GPS.

Unicycle robots flock with Olfati-Saber's α-lattice (in the PI form of the seed paper);
GPS-denied robots estimate their position from noisy ranges to GPS neighbours, each range
filtered by an Adaptive Value Tracker (AVT), then least-squares multilateration.

Front door::

    import avtflock
    scenario = avtflock.load_scenario("paper", overrides={"estimator.kind": "raw"})
    result = avtflock.simulate(scenario, seed=0)
    result.metrics["position_rmse_m"]

References
----------
Seed paper: "Dynamic Position Estimation and Flocking Control in Multi-Robot Systems".
R. Olfati-Saber, IEEE TAC 51(3):401-420, 2006.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from avtflock.estimation.avt import AdaptiveValueTracker, AVTParams, Feedback
    from avtflock.estimation.multilateration import (
        DegenerateGeometryError,
        multilaterate,
        multilaterate_batch,
    )
    from avtflock.estimation.registry import ESTIMATOR_KINDS
    from avtflock.experiments.compare import run_compare
    from avtflock.experiments.sweep import load_sweep, run_sweep
    from avtflock.io.config import ScenarioError, ScenarioWarning, builtin_scenarios, load_scenario
    from avtflock.io.rundir import RunDirectoryError, load_run, load_series, save_run
    from avtflock.io.staging import OutputDirectoryError, RunDirectoryBusyError, run_directory
    from avtflock.onboard.robot import Broadcast, Robot
    from avtflock.sim.batch import BatchSimulation
    from avtflock.sim.engine import Simulation, simulate
    from avtflock.sim.results import SimulationResult
    from avtflock.sim.scenario import Scenario

#: Where each public name lives: imported at first use (PEP 562), so that `import avtflock`
#: and the command line start fast and a Ctrl-C during start-up is answered at once.
_EXPORTS = {
    "AdaptiveValueTracker": "avtflock.estimation.avt",
    "AVTParams": "avtflock.estimation.avt",
    "Feedback": "avtflock.estimation.avt",
    "DegenerateGeometryError": "avtflock.estimation.multilateration",
    "multilaterate": "avtflock.estimation.multilateration",
    "multilaterate_batch": "avtflock.estimation.multilateration",
    "ESTIMATOR_KINDS": "avtflock.estimation.registry",
    "Broadcast": "avtflock.onboard.robot",
    "Robot": "avtflock.onboard.robot",
    "run_compare": "avtflock.experiments.compare",
    "load_sweep": "avtflock.experiments.sweep",
    "run_sweep": "avtflock.experiments.sweep",
    "ScenarioError": "avtflock.io.config",
    "ScenarioWarning": "avtflock.io.config",
    "builtin_scenarios": "avtflock.io.config",
    "load_scenario": "avtflock.io.config",
    "RunDirectoryError": "avtflock.io.rundir",
    "load_run": "avtflock.io.rundir",
    "load_series": "avtflock.io.rundir",
    "save_run": "avtflock.io.rundir",
    "OutputDirectoryError": "avtflock.io.staging",
    "RunDirectoryBusyError": "avtflock.io.staging",
    "run_directory": "avtflock.io.staging",
    "Simulation": "avtflock.sim.engine",
    "BatchSimulation": "avtflock.sim.batch",
    "simulate": "avtflock.sim.engine",
    "SimulationResult": "avtflock.sim.results",
    "Scenario": "avtflock.sim.scenario",
}

__version__ = "0.1.0"

#: The public API (tests/test_api.py keeps it curated): run a scenario, read and write run
#: directories, sweeps and comparisons, the AVT and multilateration as standalone tools, the
#: on-board robot.
__all__ = [
    "ESTIMATOR_KINDS",
    "AVTParams",
    "AdaptiveValueTracker",
    "BatchSimulation",
    "Broadcast",
    "DegenerateGeometryError",
    "Feedback",
    "OutputDirectoryError",
    "Robot",
    "RunDirectoryBusyError",
    "RunDirectoryError",
    "Scenario",
    "ScenarioError",
    "ScenarioWarning",
    "Simulation",
    "SimulationResult",
    "__version__",
    "builtin_scenarios",
    "load_run",
    "load_scenario",
    "load_series",
    "load_sweep",
    "multilaterate",
    "multilaterate_batch",
    "run_compare",
    "run_directory",
    "run_sweep",
    "save_run",
    "simulate",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'avtflock' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
