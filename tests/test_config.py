"""Scenario files: validation with one-line errors naming the key, overrides, TOML round trip."""

from __future__ import annotations

import dataclasses
import tomllib
import warnings

import pytest

import avtflock
from avtflock.estimation import registry
from avtflock.io.config import (
    DERIVED_KEYS,
    ScenarioError,
    ScenarioWarning,
    config_to_dict,
    load_config,
    parse_value,
    to_toml,
    validate_config,
)
from avtflock.model.reference import PointSegment, Reference
from avtflock.sim.scenario import Scenario


def test_builtins_listed_and_load():
    names = avtflock.builtin_scenarios()
    assert {"paper", "paper-table1"} <= set(names)
    for name in names:
        sc = avtflock.load_scenario(name)
        assert sc.robots.count >= 1 and sc.n_steps > 0


def test_paper_matches_section5():
    sc = avtflock.load_scenario("paper")
    assert sc.robots.count == 6
    avail_599 = sc.fixed_gps_schedule.available(599.9)
    avail_600 = sc.fixed_gps_schedule.available(600.0)
    assert not avail_599[5] and avail_599[2]  # robot 6 never, robot 3 still has GPS
    assert not avail_600[2] and avail_600[[0, 1, 3, 4]].all()
    q, _ = sc.reference.evaluate(849.0)
    assert abs(abs(complex(*q)) - 4.0) < 1e-9  # on the 4 m circle
    q, _ = sc.reference.evaluate(851.0)
    assert tuple(q) == (-4.0, 4.0)


def test_paper_differs_from_table1_only_in_documented_deviations():
    a = tomllib.loads(to_toml(load_config("paper")))
    b = tomllib.loads(to_toml(load_config("paper-table1")))
    deviations = {"repulsion": ("unit", "sigma"), "kp_beta": (0.6, 0.3)}
    deviations["integral_limit"] = (0.5, float("inf"))
    for key, (ours, table1) in deviations.items():
        assert a["flocking"]["pi"].pop(key) == ours
        assert b["flocking"]["pi"].pop(key) == table1
    assert a["robots"].pop("speed_max") == 0.3
    assert b["robots"].pop("speed_max") == float("inf")
    for key in ("name", "description"):
        a.pop(key), b.pop(key)
    assert a == b


@pytest.mark.parametrize(
    ("overrides", "key", "hint"),
    [
        ({"flocking.hh": 0.2}, "flocking.hh", "unknown key"),
        ({"nonsense": 1}, "nonsense", "unknown key"),
        ({"flocking.h": 1.5}, "flocking.h", "less than 1"),
        ({"flocking.h": 0.0}, "flocking.h", "greater than 0"),
        ({"flocking.a": 2.0, "flocking.b": 1.0}, "flocking.a", "a <= b"),
        ({"sensors.range.noise_std": -0.1}, "sensors.range.noise_std", "greater than or equal"),
        ({"sensors.gps.never": [7]}, "sensors.gps.never", "robot id 7"),
        ({"sensors.gps.lost_at": {"9": 3.0}}, "sensors.gps.lost_at", "1..6"),
        ({"estimator.avt.delta_min": 0.6}, "estimator.avt.delta_min", "delta_max"),
        ({"estimator.kind": "magic"}, "estimator.kind", "avt"),
        ({"sensors.range.dropout": 1.0}, "sensors.range.dropout", "less than 1"),
        ({"simulation.dt": -1.0}, "simulation.dt", "greater than 0"),
        ({"robots.count": 0}, "robots.count", "greater than or equal to 1"),
        ({"flocking.d": 0.7}, "flocking.d", "d < r"),
    ],
)
def test_bad_values_name_the_key(overrides, key, hint):
    with pytest.raises(ScenarioError) as info:
        avtflock.load_scenario("paper", overrides)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(key), msg
    assert hint in msg, msg


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match="neither a built-in"):
        avtflock.load_scenario("no-such-scenario")


def test_overrides_apply_and_parse():
    sc = avtflock.load_scenario(
        "paper",
        {"flocking.pi.kp_alpha": "3", "robots.integrator": "rk4", "sensors.gps.never": "[1, 6]"},
    )
    assert sc.flocking.pi.kp_alpha == 3.0
    assert sc.robots.integrator == "rk4"
    assert not sc.fixed_gps_schedule.available(0.0)[0]
    assert (
        parse_value("0.5") == 0.5 and parse_value("true") is True and parse_value("unit") == "unit"
    )


def test_override_into_list_item():
    sc = avtflock.load_scenario("paper", {"reference.segments.1.start": 700.0})
    assert sc.reference.segments[1].start == 700.0
    with pytest.raises(ScenarioError, match="no list item 5"):
        avtflock.load_scenario("paper", {"reference.segments.5.start": 1.0})


def test_show_round_trip(tmp_path):
    text = to_toml(load_config("paper"))
    path = tmp_path / "mine.toml"
    path.write_text(text)
    assert to_toml(load_config(path)) == text
    # every key is written, including defaults of sections the file did not mention
    data = tomllib.loads(text)
    assert "olfati_saber" in data["flocking"] and "walls" in data["obstacles"]


def test_warning_when_avt_precision_not_below_noise():
    with pytest.warns(ScenarioWarning, match="delta_min"):
        avtflock.load_scenario("paper", {"estimator.avt.delta_min": 0.02})
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        avtflock.load_scenario("paper")  # the shipped settings do not warn


def test_given_positions_must_match_count():
    with pytest.raises(ScenarioError, match="robots.initial.positions"):
        avtflock.load_scenario(
            "paper", {"robots.initial.kind": "given", "robots.initial.positions": [[0, 0]]}
        )


def test_show_lists_unset_derived_keys_as_comments_and_round_trips():
    text = to_toml(load_config("paper"))
    assert "# measurement_variance: unset, = sensors.range.noise_std²" in text
    assert "# odometry_v_std: unset, = sensors.odometry.v_noise_std" in text
    again = tomllib.loads(text)
    assert "measurement_variance" not in again["estimator"]["kf"]
    assert to_toml(validate_config(again)) == text


def test_the_scenario_tree_is_the_file_tree():
    """One name per parameter: every key of the scenario file is the attribute path of the
    scenario object, and the derived keys hold numbers once loaded."""
    sc = avtflock.load_scenario("paper")
    data = tomllib.loads(sc.source)

    def check(obj, node, prefix):
        for key, value in node.items():
            attr = getattr(obj, key)
            if isinstance(value, dict) and dataclasses.is_dataclass(attr):
                check(attr, value, f"{prefix}{key}.")
            elif isinstance(value, dict):
                assert {str(k): v for k, v in attr.items()} == value, prefix + key
            elif not isinstance(value, list):
                assert attr == value, prefix + key

    check(sc, data, "")
    assert sc.estimator.kf.measurement_variance == sc.sensors.range.noise_std**2
    assert sc.estimator.ekf.odometry_v_std == sc.sensors.odometry.v_noise_std
    assert sc.estimator.huber_scale == pytest.approx(1.345 * sc.sensors.range.noise_std)
    assert set(registry.sections()) <= {f.name for f in dataclasses.fields(sc.estimator)}
    assert sc.reference.segments[0].kind == "circle" and sc.robots.initial.kind == "random"


def test_file_defaults_are_the_dataclass_defaults():
    """A file that sets only what is required gives the dataclasses' own defaults (each
    default is written once, on its field), the derived keys aside."""
    loaded = validate_config({"name": "x", "reference": {"segments": [{"kind": "point"}]}})
    built = Scenario(name="x", reference=Reference((PointSegment(),)))
    derived = set(DERIVED_KEYS)

    def leaves(data, prefix=""):
        for k, v in data.items():
            if isinstance(v, dict) and v:
                yield from leaves(v, f"{prefix}{k}.")
            elif f"{prefix}{k}" not in derived:
                yield f"{prefix}{k}", v

    assert dict(leaves(config_to_dict(loaded))) == dict(leaves(config_to_dict(built)))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"robots.count": 6.0}, "robots.count: Input should be a valid integer (got 6.0)"),
        ({"robots.speed_max": float("nan")}, "robots.speed_max: Input should be greater than 0"),
        ({"flocking.r": float("inf")}, "flocking.r: Input should be a finite number (got inf)"),
        ({"estimator.kf.zz": 1}, "estimator.kf.zz: unknown key"),
        ({"source": "x"}, "source: unknown key"),
        ({"reference.segments.0.kind": "spiral"}, "reference.segments.0: Input tag 'spiral'"),
        ({"reference.segments.0.radius": 0}, "reference.segments.0.circle.radius: Input should"),
        ({"obstacles.walls": [{"start": [1, 1], "end": [1, 1]}]}, "obstacles.walls.0.end: a wall"),
    ],
)
def test_limits_of_the_fields_are_checked_at_load(overrides, message):
    with pytest.raises(ScenarioError) as info:
        avtflock.load_scenario("paper", overrides)
    assert str(info.value).startswith(message), str(info.value)


def test_inf_allowed_where_it_means_no_bound():
    sc = avtflock.load_scenario(
        "paper", {"robots.speed_max": "inf", "flocking.pi.integral_limit": "inf"}
    )
    assert sc.robots.speed_max == float("inf") == sc.flocking.pi.integral_limit
