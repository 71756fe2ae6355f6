"""A scenario's parameters as the records the compiled kernels take.

One function, :func:`kernel_records`, turns the parameter sections of a scenario (the frozen
dataclasses of :mod:`avtflock.model`, :mod:`avtflock.sensing` and :mod:`avtflock.estimation`)
into one flat record per model. The simulator's step loop (``avtflock.sim.engine``) and the
on-board robot (:class:`avtflock.onboard.robot.Robot`) both take their parameters from it, so
that the two run the kernels with the same numbers. It reads attributes only: any object with
the sections of a :class:`~avtflock.sim.scenario.Scenario` will do.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from avtflock.estimation import registry
from avtflock.estimation.channels import EstimatorRecord, estimator_record
from avtflock.estimation.multilateration import REFINE_CODES, MultilaterationRecord
from avtflock.model.flocking import FlockingRecord
from avtflock.model.safety import SafetyRecord
from avtflock.model.unicycle import UnicycleRecord
from avtflock.sensing.ranging import SensorRecord, sensor_record


class KernelRecords(NamedTuple):
    """The scenario's parameters, one flat record per model (the step loop's ``Records``:
    its arguments, in order)."""

    flocking: FlockingRecord
    unicycle: UnicycleRecord
    sensors: SensorRecord
    estimator: EstimatorRecord
    multilateration: MultilaterationRecord
    estimator_params: np.ndarray  # (1,) structured: registry.parameter_record
    safety: SafetyRecord


def estimator_parameters(estimator: Any) -> dict[str, Any]:
    """The parameters of every ``[estimator.<section>]`` table of the registry, from the
    ``[estimator]`` section (an ``EstimatorParams``)."""
    return {name: getattr(estimator, name) for name in registry.sections()}


def kernel_records(scenario: Any) -> KernelRecords:
    """The records of ``scenario``'s parameters (a :class:`~avtflock.sim.scenario.Scenario`
    or any object with its ``flocking``, ``robots``, ``sensors``, ``estimator`` and
    ``safety`` sections)."""
    e = scenario.estimator
    s = scenario.sensors
    flocking = scenario.flocking
    safety = scenario.safety
    return KernelRecords(
        flocking=flocking.record(),
        unicycle=scenario.robots.record(),
        sensors=sensor_record(s.range, s.gps, s.odometry),
        estimator=estimator_record(e.kind, e.reset_after),
        multilateration=MultilaterationRecord(
            float(e.max_condition),
            REFINE_CODES[e.refine],
            int(e.refine_iterations),
            float(e.huber_scale),
            bool(e.range_bias),
        ),  # fmt: skip
        estimator_params=registry.parameter_record(estimator_parameters(e), s.range),
        safety=safety.record(safety.resolve_min_distance(flocking.d), flocking.r),
    )
