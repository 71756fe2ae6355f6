"""Every estimator through the engine: same noise draws, sane results on the paper scenario,
bad parameters rejected at load with one line naming the key."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_cli

import avtflock
from avtflock.io.config import ScenarioError
from avtflock.sim.scenario import ESTIMATOR_KINDS

SHORT = {"simulation.duration": 30.0, "simulation.settle_time": 5.0,
         "sensors.gps.lost_at": {"3": 10.0}}  # fmt: skip


def _range_noise(r) -> np.ndarray:
    """measured − true distance for every reading (NaN where no reading)."""
    true = np.linalg.norm(r.q_true[:, :, None, :] - r.q_true[:, None, :, :], axis=-1)
    return r.range_measured - true


def test_every_estimator_gets_the_same_noise_draws():
    """Trajectories differ between estimators, but the noise on each reading (step, i, j) is
    the same: compare measured − true distance on the readings both runs have."""
    runs = {
        kind: avtflock.simulate(
            avtflock.load_scenario("paper", {**SHORT, "estimator.kind": kind}), seed=4
        )
        for kind in ESTIMATOR_KINDS
    }
    ref = _range_noise(runs["raw"])
    for kind, r in runs.items():
        noise = _range_noise(r)
        both = np.isfinite(ref) & np.isfinite(noise)
        assert both.sum() > 1000, kind
        np.testing.assert_allclose(noise[both], ref[both], atol=1e-12, err_msg=kind)


@pytest.mark.parametrize("kind", ESTIMATOR_KINDS)
def test_each_estimator_keeps_the_paper_flock(kind, paper_metrics):
    """Full paper scenario, seed 0: every estimator keeps robots 3 and 6 within 0.1 m RMS
    (raw: 0.2 m, it is the noisy baseline) and the flock collision-free."""
    m = paper_metrics(kind)
    bound = 0.2 if kind == "raw" else 0.1
    assert max(m["position_rmse_m"].values()) < bound
    assert m["min_interrobot_distance_m"] > 0.15
    assert m["final_goal_error_m"] < 0.15
    assert m["estimator"] == kind


def test_filters_beat_raw_and_ekf_beats_range_filters(paper_metrics):
    """Seed 0 of the paper: every filter is below raw; the EKF, which also uses the robot's
    odometry, is below every range-level filter (the numbers are in README)."""
    rmse = {}
    for kind in ESTIMATOR_KINDS:
        rmse[kind] = paper_metrics(kind)["position_rmse_m"]["3"]
    for kind in ("avt", "mean", "median", "kf", "ekf", "cooperative"):
        assert rmse[kind] < 0.6 * rmse["raw"], kind
    for kind in ("avt", "mean", "median", "kf"):
        assert rmse["ekf"] < rmse[kind], kind


def test_gauss_newton_refinement_brings_raw_to_the_snapshot_crlb():
    """Raw ranges + Gauss–Newton = the snapshot maximum-likelihood estimate, which should sit at
    the snapshot CRLB (the linear eq. 18-20 solution alone is above it)."""
    base = {**SHORT, "simulation.duration": 60.0, "estimator.kind": "raw"}
    lin = avtflock.simulate(avtflock.load_scenario("paper", base), seed=1).metrics
    gn = avtflock.simulate(
        avtflock.load_scenario("paper", {**base, "estimator.refine": "gauss-newton"}), seed=1
    ).metrics
    for robot in ("3", "6"):
        bound = gn["crlb_rmse_m"][robot]
        assert gn["position_rmse_m"][robot] < lin["position_rmse_m"][robot]
        assert 0.8 * bound < gn["position_rmse_m"][robot] < 1.25 * bound


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"estimator.kind": "kalman"}, "estimator.kind"),
        ({"estimator.moving.window": 0}, "estimator.moving.window"),
        ({"estimator.moving.window": 2.5}, "estimator.moving.window"),
        ({"estimator.kf.process_noise": -0.1}, "estimator.kf.process_noise"),
        ({"estimator.kf.process_noise": 0.0}, "estimator.kf.process_noise"),
        ({"estimator.ekf.process_noise": 0.0}, "estimator.ekf.process_noise"),
        ({"estimator.moving.window": 201}, "estimator.moving.window"),
        ({"estimator.kf.measurement_variance": -1e-4}, "estimator.kf.measurement_variance"),
        ({"estimator.kf.measurement_variance": 0.0}, "estimator.kf.measurement_variance"),
        ({"estimator.kf.initial_rate_std": -1.0}, "estimator.kf.initial_rate_std"),
        ({"estimator.ekf.process_noise": -1e-6}, "estimator.ekf.process_noise"),
        ({"estimator.ekf.measurement_variance": -0.01}, "estimator.ekf.measurement_variance"),
        ({"estimator.ekf.initial_std": -0.1}, "estimator.ekf.initial_std"),
        ({"estimator.ekf.odometry_v_std": -0.1}, "estimator.ekf.odometry_v_std"),
        ({"sensors.odometry.omega_noise_std": -0.1}, "sensors.odometry.omega_noise_std"),
        ({"estimator.refine": "newton"}, "estimator.refine"),
        ({"estimator.refine_iterations": 0}, "estimator.refine_iterations"),
        ({"estimator.huber_scale": 0.0}, "estimator.huber_scale"),
        ({"estimator.kind": "ekf", "estimator.refine": "huber"}, "estimator.refine"),
        ({"estimator.kf.gain": 1.0}, "estimator.kf.gain"),
    ],
)
def test_bad_estimator_parameters_fail_at_load_with_one_line(overrides, key):
    with pytest.raises(ScenarioError) as info:
        avtflock.load_scenario("paper", overrides)
    message = str(info.value)
    assert "\n" not in message and message.startswith(key), message


def test_cli_rejects_unknown_estimator_in_one_line(tmp_path):
    proc = run_cli("run", "paper", "--estimator", "kalman", "--out", str(tmp_path / "r"),
                   timeout=120)  # fmt: skip
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "estimator.kind" in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr


def test_derived_measurement_variances_follow_the_sensors():
    sc = avtflock.load_scenario(
        "paper", {"sensors.range.noise_std": 0.1, "sensors.gps.noise_std": 0.02}
    )
    assert sc.estimator.kf.measurement_variance == pytest.approx(0.01)
    assert sc.estimator.ekf.measurement_variance == pytest.approx(0.01 + 0.0004)
    assert sc.estimator.ekf.odometry_v_std == sc.sensors.odometry.v_noise_std == 0.02
    quiet = avtflock.load_scenario("paper", {"sensors.range.noise_std": 0.0})
    assert quiet.estimator.kf.measurement_variance > 0  # floored: a Kalman gain needs R > 0
    given = avtflock.load_scenario("paper", {"estimator.kf.measurement_variance": 0.5})
    assert given.estimator.kf.measurement_variance == 0.5
