"""``sensors.odometry.heading``: robots that know their heading (a compass, the default) or only
their start heading ("estimated": dead-reckoned from the measured turn rate; the pose EKF's
own heading state). The default is bit-identical to a scenario without the key (and the
golden file pins it); noise-free odometry makes the two equal; a gyro bias makes the
dead-reckoned heading drift by exactly bias · t; export → replay still reproduces the run."""

from __future__ import annotations

import math
import tomllib
import warnings

import numpy as np
import pytest
from test_replay import SHORT
from test_replay import (
    test_export_then_replay_reproduces_the_runs_estimates as check_replay_reproduces,
)

import avtflock
from avtflock.io.config import ScenarioError, to_toml, validate_config
from avtflock.io.export import rangelog_of
from avtflock.io.rangelog import read_rangelog, write_rangelog
from avtflock.sim.engine import estimate_memory
from avtflock.sim.metrics import METRIC_MEANINGS

ESTIMATED = {"sensors.odometry.heading": "estimated"}
NOISE_FREE = {
    "sensors.odometry.v_noise_std": 0.0,
    "sensors.odometry.omega_noise_std": 0.0,
    "sensors.odometry.scale_std": 0.0,
    "sensors.odometry.omega_bias": 0.0,
}
#: Estimators whose heading belief is the dead-reckoned one (pose-ekf: its EKF's heading).
DEAD_RECKONED = ("raw", "avt", "kf", "ekf", "cooperative")


def _run(overrides: dict, seed: int = 0, **kwargs) -> avtflock.SimulationResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short runs: settle-time warnings
        sc = avtflock.load_scenario("paper", overrides)
    return avtflock.simulate(sc, seed=seed, **kwargs)


def _timing_free(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if k != "wall_time_s"}


@pytest.mark.parametrize("kind", ["avt", "ekf", "pose-ekf"])
def test_known_is_the_default_and_bit_identical_to_the_key_omitted(kind: str) -> None:
    omitted = _run({"estimator.kind": kind})
    known = _run({"estimator.kind": kind, "sensors.odometry.heading": "known"})
    assert omitted.scenario.sensors.odometry.heading == "known"
    for key, arr in omitted.series().items():
        np.testing.assert_array_equal(arr, known.series()[key], err_msg=key)
    assert _timing_free(omitted.metrics) == _timing_free(known.metrics)
    assert known.theta_belief is None and "heading_rmse_rad" not in known.metrics
    assert known.odometry_heading is known.theta


@pytest.mark.parametrize("kind", DEAD_RECKONED)
def test_noise_free_odometry_estimated_equals_known(kind: str) -> None:
    """Exact odometry: the dead-reckoned heading is the true one (bit for bit here), and the
    run equals the known-heading run up to the rounding of the pose behind the offset point
    (θ̂ replaces θ in eq. (16), the dead reckoning and the EKF prediction): bit for bit for
    the range-level estimators, ≤ 3e-11 m for the EKFs. Until 800 s: when the reference jumps
    at 850 s the robots turn at ω = ±ω_max with the sign flipping every step (the command
    points behind them), and that sign amplifies a 1e-11 difference to millimetres."""
    short = {**NOISE_FREE, "simulation.duration": 800.0, "estimator.kind": kind}
    known = _run(short)
    est = _run({**short, **ESTIMATED})
    np.testing.assert_allclose(est.theta_belief, est.theta, rtol=0, atol=1e-12)
    assert est.metrics["heading_rmse_rad"] < 1e-12
    for key in ("q_true", "theta", "q_belief", "command", "inputs"):
        np.testing.assert_allclose(est.series()[key], known.series()[key], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(est.mode, known.mode)


def test_a_gyro_bias_makes_the_estimated_heading_drift_and_leaves_known_control_alone() -> None:
    """ω_bias = 0.01 rad/s and no other odometry error: θ̂ − θ = ω_bias · t exactly (the
    heading integrates ω, whatever the controller does), heading_rmse_rad is the RMS of that
    line wrapped to [−π, π); a known heading (AVT, which never dead-reckons on paper) steers
    exactly as without the bias."""
    bias = {**NOISE_FREE, "sensors.odometry.omega_bias": 0.01}
    est = _run({**bias, **ESTIMATED})
    drift = 0.01 * est.t[:, None] * np.ones(est.n_robots)
    np.testing.assert_allclose(est.theta_belief - est.theta, drift, rtol=0, atol=1e-9)
    wrapped = np.angle(np.exp(1j * drift))
    assert est.metrics["heading_rmse_rad"] == pytest.approx(
        math.sqrt(np.mean(wrapped**2)), rel=1e-9
    )
    assert est.metrics["heading_rmse_rad"] > 1.0  # 9.5 rad of drift over 950 s

    known = _run(bias)
    unbiased = _run(NOISE_FREE)
    assert known.metrics["dead_reckoning_fraction"] == 0.0
    for key in ("q_true", "theta", "q_belief", "command", "inputs"):
        np.testing.assert_array_equal(known.series()[key], unbiased.series()[key], err_msg=key)
    assert "heading_rmse_rad" not in known.metrics


def test_the_pose_ekf_steers_with_its_own_heading_which_fixes_and_ranges_correct() -> None:
    """pose-ekf: θ̂ is the EKF's heading state, corrected by GPS fixes and ranges, so the same
    gyro bias that turns the dead-reckoned heading around (AVT) leaves it within a fraction
    of a radian."""
    bias = {"sensors.odometry.omega_bias": 0.01, **ESTIMATED}
    pose = _run({**bias, "estimator.kind": "pose-ekf"})
    avt = _run({**bias, "estimator.kind": "avt"})
    assert not np.allclose(pose.theta_belief - pose.theta, 0.01 * pose.t[:, None], atol=0.1)
    assert 0.0 < pose.metrics["heading_rmse_rad"] < 0.5 * avt.metrics["heading_rmse_rad"]


def test_cell_lists_equal_dense_with_an_estimated_heading() -> None:
    """The threaded cell-list build of the loop keeps the heading belief as the dense one."""
    over = {**ESTIMATED, "simulation.duration": 30.0, "sensors.odometry.omega_bias": 0.01}
    over["estimator.kind"] = "ekf"
    dense = _run(over, seed=1, neighbours="dense")
    cells = _run(over, seed=1, neighbours="cells")
    for key in ("q_true", "q_belief", "command", "inputs"):
        np.testing.assert_allclose(
            cells.series()[key], dense.series()[key], rtol=0, atol=1e-9, err_msg=key
        )
    np.testing.assert_allclose(cells.theta_belief, dense.theta_belief, rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["avt", "ekf", "pose-ekf"])
def test_export_then_replay_with_an_estimated_heading(kind: str, tmp_path) -> None:
    """The range log of an estimated-heading run carries no heading (NaN: the robots had
    none); replay dead-reckons it from the start heading, as the robots did, and reproduces
    every estimate (the check of tests/test_replay.py), with a gyro bias turning θ̂ away."""
    over = {**SHORT, **ESTIMATED, "estimator.kind": kind, "sensors.odometry.omega_bias": 0.01}
    result = _run(over, seed=3)
    assert np.abs(result.theta_belief - result.theta).max() > 0.3
    log = read_rangelog(write_rangelog(rangelog_of(result), tmp_path / "log"))
    assert log.odom_heading.size and np.isnan(log.odom_heading).all()
    assert np.array_equal(log.truth_theta, result.theta.ravel())
    check_replay_reproduces((result, log))


def test_the_key_is_validated_and_round_trips() -> None:
    with pytest.raises(ScenarioError) as info:
        avtflock.load_scenario("paper", {"sensors.odometry.heading": "compass"})
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("sensors.odometry.heading: "), msg
    assert "'known' or 'estimated'" in msg
    sc = avtflock.load_scenario("paper", ESTIMATED)
    assert 'heading = "estimated"' in to_toml(sc)
    assert validate_config(tomllib.loads(to_toml(sc))).sensors == sc.sensors


def test_metric_documented_and_memory_counted() -> None:
    assert "heading_rmse_rad" in METRIC_MEANINGS
    known = avtflock.load_scenario("paper")
    est = avtflock.load_scenario("paper", ESTIMATED)
    assert estimate_memory(est, False) > estimate_memory(known, False)
