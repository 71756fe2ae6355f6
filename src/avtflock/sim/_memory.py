"""Whether a run's recorded series fit in this machine's memory, checked before anything is
allocated (:func:`check_memory`, called by :class:`avtflock.sim.engine.Simulation` and the
CLI)."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

from avtflock.errors import InputError

if TYPE_CHECKING:
    from avtflock.sim.scenario import Scenario


class RunTooLargeError(InputError):
    """A run whose recorded series would not fit in this machine's memory."""


#: Bytes per robot and recorded sample besides the ranges: q_true, theta, q_belief, command,
#: inputs (9 float64), gps and mode (2 bytes), and theta_belief when the heading is estimated
#: (``_HEADING_BYTES_PER_ROBOT``); with the end-of-run metrics' temporaries about twice that is
#: in memory at once.
_SAMPLE_BYTES_PER_ROBOT = 9 * 8 + 2
_HEADING_BYTES_PER_ROBOT = 8
_WORKING_FACTOR = 2.0


def estimate_memory(scenario: Scenario, cells: bool) -> int:
    """Bytes a run of ``scenario`` needs for its recorded series and their metrics (an upper
    estimate; the step state itself is O(N) and small beside it). ``cells``: cell-list runs
    record no (N, N) range series."""
    n = scenario.robots.count
    samples = scenario.n_steps // scenario.record_every + 2
    per_robot = _SAMPLE_BYTES_PER_ROBOT
    if scenario.sensors.odometry.heading == "estimated":
        per_robot += _HEADING_BYTES_PER_ROBOT
    per_sample = n * per_robot + (0 if cells else 2 * 8 * n * n) + 16
    return int(_WORKING_FACTOR * samples * per_sample)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(scenario: Scenario, cells: bool, available: int | None = None) -> None:
    """Refuse, before allocating anything, a run that needs more than 80 % of the available
    memory: one line with the estimate and the keys that change it."""
    need = estimate_memory(scenario, cells)
    have = available_memory() if available is None else available
    if have is None or need <= 0.8 * have:
        return
    gib = 2.0**30
    samples = scenario.n_steps // scenario.record_every + 1
    ranges = "" if cells else " and their (N, N) ranges"
    record_dt = scenario.record_every * scenario.simulation.dt
    raise RunTooLargeError(
        f"simulation: this run needs about {need / gib:.3g} GiB for {samples} recorded samples "
        f"of {scenario.robots.count} robots{ranges}, and {have / gib:.3g} GiB of memory is "
        f"available; raise simulation.record_dt (now {record_dt:g} s), shorten "
        f"simulation.duration (now {scenario.simulation.duration:g} s) or lower robots.count"
    )
