"""The estimator and controller registries: what the step loop dispatches over."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from avtflock.estimation import registry
from avtflock.estimation._plugin import Estimator
from avtflock.model.controllers import CONTROLLER_KINDS, CONTROLLERS
from avtflock.sensing.ranging import RangeSensorParams


def test_the_estimators_in_report_order_with_unique_names():
    assert registry.ESTIMATOR_KINDS == (
        "raw", "avt", "mean", "median", "kf", "ekf", "cooperative", "pose-ekf"
    )  # fmt: skip
    assert sorted(registry.KIND_CODES.values()) == list(range(len(registry.ESTIMATORS)))
    levels = (registry.RANGE_LEVEL_KINDS, registry.POSITION_LEVEL_KINDS, registry.POSE_LEVEL_KINDS)
    assert sum(len(k) for k in levels) == len(registry.ESTIMATOR_KINDS)
    assert set().union(*levels) == set(registry.ESTIMATOR_KINDS)
    assert registry.POSE_LEVEL_KINDS == ("pose-ekf",)
    assert registry.get("kf").level == "range"
    with pytest.raises(KeyError, match="one of raw, avt"):
        registry.get("kalman")


def test_sections_and_their_parameter_classes():
    assert registry.sections() == {
        "avt": registry.get("avt").params,
        "moving": registry.get("mean").params,
        "kf": registry.get("kf").params,
        "ekf": registry.get("ekf").params,
        "pose_ekf": registry.get("pose-ekf").params,
    }
    assert registry.get("median").params is registry.get("mean").params  # one shared table


def test_parameter_record_holds_every_section_with_the_kernels_names():
    params = {name: cls() for name, cls in registry.sections().items()}
    sensors = RangeSensorParams(noise_std=0.05, max_range=5.0)
    rec = registry.parameter_record(params, sensors)
    assert rec.shape == (1,)
    p = rec[0]
    assert p.avt.delta_min == params["avt"].delta_min
    assert p.avt.v_max == pytest.approx(5.0 + 6 * 0.05)  # the AVT searches [0, r_max + 6σ]
    assert p.kf.process_noise == params["kf"].process_noise
    assert p.moving.window == params["moving"].window
    assert bool(p.avt.boost_after_preserve) is False
    for entry in registry.ESTIMATORS:
        if entry.section is not None:
            fields = entry.record(params[entry.section], sensors)._fields
            assert set(fields) == set(rec.dtype[entry.section].names), entry.name


def test_state_sizes_of_the_range_filters():
    sizes = {
        e.name: e.state_size(e.params() if e.params else None)
        for e in registry.ESTIMATORS
        if e.level == "range"
    }
    assert sizes == {"avt": 3, "mean": 11, "median": 11, "kf": 5}


def test_an_incomplete_entry_is_refused():
    with pytest.raises(ValueError, match="needs start"):
        Estimator("x", "range", "no kernels")
    with pytest.raises(ValueError, match="needs update"):
        Estimator("x", "position", "no kernels")
    with pytest.raises(ValueError, match="go together"):
        Estimator("x", "raw", "a section without parameters", section="x")


def test_range_filter_kernels_follow_the_contract():
    """start/update of every range filter: a state vector and the record; the first reading
    comes back as the first estimate, and a constant is tracked to within the AVT's Δ_min."""
    params = {name: cls() for name, cls in registry.sections().items()}
    p = registry.parameter_record(params, RangeSensorParams())[0]
    for entry in registry.ESTIMATORS:
        if entry.level != "range":
            continue
        s = np.full(entry.state_size(params[entry.section]), np.nan)
        assert entry.start(s, 2.0, p) == 2.0, entry.name
        for _ in range(200):
            value = entry.update(s, 2.5, 0.1, p)
        assert abs(value - 2.5) <= params["avt"].delta_min * 2, entry.name


def test_controllers_registry_matches_the_scenario_key():
    from avtflock.model.flocking import FlockingParams

    hints = typing.get_type_hints(FlockingParams, include_extras=True)
    allowed = set(typing.get_args(typing.get_args(hints["controller"])[0]) or ()) or set(
        typing.get_args(hints["controller"])
    )
    assert set(CONTROLLER_KINDS) == allowed == {"pi", "olfati-saber"}
    assert all(c.prepare is not None and c.command is not None for c in CONTROLLERS)
