"""avtflock replay: a simulated run exported as a range log and replayed reproduces the run's
estimates (replay and engine share their kernels); the libRSF log's numbers; the CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from avtflock import load_scenario, simulate
from avtflock.experiments import replay as rp
from avtflock.io.export import rangelog_of
from avtflock.io.rangelog import read_librsf, read_rangelog, write_rangelog
from tests.helpers import run_cli

DATA = Path(__file__).parent / "data" / "librsf-indoor-uwb"
LIBRSF = DATA / "Indoor_UWB_Input.txt"

# 40 s of the paper with robot 3 losing GPS at 20 s: GPS loss, multilateration with
# 5 then 4 anchors, every sample recorded (a range log needs every step).
SHORT = {
    "simulation.duration": 40.0,
    "simulation.record_dt": 0.02,
    "simulation.settle_time": 10.0,
    "sensors.gps.lost_at": {"3": 20.0},
}


@pytest.fixture(scope="module", params=["raw", "avt", "kf", "ekf", "pose-ekf"])
def exported(request, tmp_path_factory):
    kind = request.param
    overrides = {**SHORT, "estimator.kind": kind}
    if kind == "raw":
        overrides["estimator.refine"] = "gauss-newton"
    sc = load_scenario("paper", overrides)
    result = simulate(sc, seed=3)
    path = write_rangelog(rangelog_of(result), tmp_path_factory.mktemp(kind) / "log")
    return result, read_rangelog(path)


def test_export_then_replay_reproduces_the_runs_estimates(exported) -> None:
    """Every estimate of every robot without GPS, at every step, to 1e-9 m."""
    result, log = exported
    rep = rp.replay_log(log, result.scenario)
    k = np.rint(rep.t / result.scenario.simulation.dt).astype(int)
    assert np.array_equal(result.t[k], rep.t)  # one sample per step
    robot = rep.robot - 1
    sim = result.q_belief[k, robot]
    estimated = ~result.gps[k, robot]
    assert estimated[rep.robot == 6].sum() == 2001  # robot 6 all along
    assert estimated[rep.robot == 3].sum() == 1001  # robot 3 from 20 s on
    assert np.all(np.isfinite(rep.xy[estimated]))
    np.testing.assert_allclose(rep.xy[estimated], sim[estimated], rtol=0, atol=1e-9)
    modes = result.mode[k, robot]
    np.testing.assert_array_equal(rep.mode, modes)


def test_range_log_of_a_run_knows_what_the_robots_knew(exported) -> None:
    result, log = exported
    assert log.meta["gps_timeout"] == pytest.approx(0.01)
    assert set(log.meta["start"]) == {str(i) for i in range(1, 7)}
    assert 6 not in set(log.gps_robot.tolist())  # robot 6 never has GPS
    assert log.gps_t[log.gps_robot == 3].max() < 20.0
    assert log.offset == result.scenario.robots.offset


def test_export_needs_every_step(tmp_path) -> None:
    from avtflock.errors import InputError

    sc = load_scenario("paper", {"simulation.duration": 1.0})
    with pytest.raises(InputError, match="record_dt"):
        rangelog_of(simulate(sc, seed=0))


def test_exported_odometry_is_the_scalar_kernel_at_every_step_and_robot() -> None:
    """rangelog_of's odometry (odometry_readings: one compiled loop) is bit for bit the
    engine's scalar kernel odometry_reading called per sample and robot, with every term of
    the odometry model on (noise, per-robot scale, turn-rate bias)."""
    from avtflock.sensing.noise import stream_key
    from avtflock.sensing.ranging import odometry_reading, odometry_readings, sensor_record

    sc = load_scenario("paper", {
        "simulation.duration": 2.0, "simulation.record_dt": 0.02, "simulation.settle_time": 1.0,
        "sensors.odometry.scale_std": 0.05, "sensors.odometry.omega_bias": 0.01,
    })  # fmt: skip
    result = simulate(sc, seed=5)
    log = rangelog_of(result)
    sr = sensor_record(sc.sensors.range, sc.sensors.gps, sc.sensors.odometry)
    key = np.uint64(stream_key(result.seed))
    k = np.rint(result.t / sc.simulation.dt).astype(np.int64)
    n = result.n_robots
    loop = np.empty((result.t.size, n, 2))
    for a in range(result.t.size):
        for i in range(n):
            u = result.inputs[a, i]
            loop[a, i] = odometry_reading(key, int(k[a]), i, u[0], u[1], sr)
    assert np.array_equal(odometry_readings(key, k, result.inputs, sr), loop)
    assert np.array_equal(log.odom_v, loop[:, :, 0].ravel())
    assert np.array_equal(log.odom_omega, loop[:, :, 1].ravel())
    assert not np.array_equal(log.odom_v, result.inputs[:, :, 0].ravel())  # noise is on


# --- the libRSF log --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def librsf():
    log = read_librsf(LIBRSF)
    return log, rp.prepare(log)


def _rmse(librsf, kind: str, sets: dict | None = None, defaults: bool = True) -> float:
    log, p = librsf
    sc, _ = rp.scenario_for(log, p, kind, "paper", sets or {}, use_log_defaults=defaults)
    return rp.score(log, rp.replay_log(log, sc, p))["position_rmse_m"]


def test_raw_matches_the_independent_latest_range_least_squares(librsf) -> None:
    """An independent script (data README): latest range per anchor + eq. 18-20: 0.215 m."""
    assert _rmse(librsf, "raw") == pytest.approx(0.215, abs=0.001)


def test_a_common_range_bias_state_recovers_most_of_the_bias(librsf) -> None:
    """(x, y, b) Gauss–Newton with 4 anchors: the issue's plain-script 0.152 m."""
    got = _rmse(librsf, "raw", {"estimator.range_bias": True})
    assert got == pytest.approx(0.152, abs=0.003)


def test_the_papers_avt_tuning_is_3_5_times_worse_than_raw_and_log_defaults_help(librsf) -> None:
    paper = _rmse(librsf, "avt", defaults=False)
    assert 0.75 <= paper <= 0.80  # data README: 0.76-0.80 m
    assert _rmse(librsf, "avt") < 0.6 * paper


def test_log_defaults_never_read_the_truth(librsf) -> None:
    log, p = librsf
    from dataclasses import replace

    blind = replace(log, truth_t=log.truth_t[:0], truth_robot=log.truth_robot[:0],
                    truth_xy=log.truth_xy[:0], truth_theta=log.truth_theta[:0])  # fmt: skip
    assert rp.log_defaults(blind, p) == rp.log_defaults(log, p)


def test_link_residuals_show_the_positive_uwb_bias(librsf) -> None:
    log, _ = librsf
    links = rp.link_residuals(log)
    assert set(links) == {"0->105", "0->107", "0->108", "0->109"}
    for d in links.values():
        assert 0.05 < d["bias_m"] < 0.17 and 0.04 < d["sigma_m"] < 0.17
        assert 0.0 <= d["outlier_fraction"] < 0.1


def test_replay_cli_writes_tables_and_figures(tmp_path) -> None:
    out = tmp_path / "r"
    proc = run_cli("replay", str(LIBRSF), "--estimators", "raw,ekf", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "log defaults" in proc.stderr and "start point taken from the truth" in proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    raw = metrics["estimators"]["raw"]
    assert raw["position_rmse_m"] == pytest.approx(0.215, abs=0.001)
    assert set(raw["robots"]) == {"0"}
    assert set(metrics["links"]) == {"0->105", "0->107", "0->108", "0->109"}
    header = (out / "compare.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["estimator", "position_rmse_m"] and "us_per_reading" in header
    for name in ("trajectory.png", "error.png", "residuals.png", "compare.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"


def test_write_replay_returns_the_errors_and_rows_it_wrote(librsf, tmp_path) -> None:
    """What the figures and the CLI table use is what estimates.csv and compare.csv hold."""
    import csv

    log, p = librsf
    results = []
    for kind in ("raw", "ekf"):
        sc, _ = rp.scenario_for(log, p, kind, "paper", {})
        results.append(rp.replay_log(log, sc, p))
    scores = {r.estimator: rp.score(log, r) for r in results}
    files, errors, rows = rp.write_replay(
        tmp_path, log, p, results, scores, rp.link_residuals(log), {}
    )
    assert [f.name for f in files] == ["metrics.json", "estimates.csv", "compare.csv", "compare.md"]
    assert rows == rp.compare_rows(results, scores)
    with open(tmp_path / "estimates.csv", newline="") as f:
        written = list(csv.DictReader(f))
    for r in results:
        expected = np.hypot(*(r.xy - rp.truth_at(log, r.robot, r.t)).T)
        assert np.array_equal(errors[r.estimator], expected, equal_nan=True)
        column = [float(w["error"] or "nan") for w in written if w["estimator"] == r.estimator]
        assert np.array_equal(column, errors[r.estimator], equal_nan=True)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["/nonexistent/log.txt"], "no such file"),
        ([str(LIBRSF), "--estimator", "nope"], "--estimator 'nope'"),
        ([str(LIBRSF), "--estimator", "cooperative"], "--estimator 'cooperative'"),
        ([str(LIBRSF), "--set", "estimator.avt.delta_max=-1"], "estimator.avt.delta_max"),
    ],
)
def test_replay_cli_bad_input_is_one_line_and_exit_2(tmp_path, args, needle) -> None:
    proc = run_cli("replay", *args, "--out", str(tmp_path / "o"), "--no-plots")
    assert proc.returncode == 2, proc.stderr
    assert needle in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3  # notes may precede the one error line


def test_a_log_without_truth_replays_without_error_metrics(tmp_path) -> None:
    log = read_librsf(LIBRSF, truth_path=None)
    from dataclasses import replace

    blind = replace(log, truth_t=log.truth_t[:0], truth_robot=log.truth_robot[:0],
                    truth_xy=log.truth_xy[:0], truth_theta=log.truth_theta[:0],
                    meta={**log.meta, "start": {"0": [1.65, 2.22]}})  # fmt: skip
    d = write_rangelog(blind, tmp_path / "blind")
    proc = run_cli("replay", str(d), "--estimator", "raw", "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    assert "no truth in the log" in proc.stderr
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["has_truth"] is False
    assert "position_rmse_m" not in metrics["estimators"]["raw"]
    assert not math.isnan(metrics["estimators"]["raw"]["us_per_reading"])


def test_pose_ekf_with_odometry_calibrated_on_the_first_10_s(librsf) -> None:
    """The issue's target: <= 0.12 m RMSE on the last 20 s with an odometry calibration
    fitted on the first 10 s of truth (fit-sensor: ω × -0.57, the wheels swapped), the pose
    EKF's default parameters and the log defaults (nothing tuned on the scored part):
    measured 0.109 m."""
    from avtflock.experiments.fit_sensor import fit_sensor

    log, p = librsf
    fit = fit_sensor(log, t_to=10.0)
    assert fit.omega_scale < 0  # left/right swapped
    cal = rp.calibrated(log, fit.v_scale, fit.omega_scale)
    pc = rp.prepare(cal)
    sc, _ = rp.scenario_for(cal, pc, "pose-ekf", "paper", {})
    scored = rp.score(cal, rp.replay_log(cal, sc, pc), t_from=10.0)
    assert scored["position_rmse_m"] <= 0.12


def test_pose_ekf_learns_the_turn_rate_scale_truth_free(librsf) -> None:
    """The issue's truth-free target, <= 0.14 m with nothing of the truth but the start point:
    the log defaults give the pose EKF a turn-rate scale state (prior 1 ± 0.5; the log's ω
    from wheel speeds and a printed wheel base is ~1.6× off): measured 0.110 m. Without that
    state the heading drifts (measured 0.165 m); the result holds for priors 0.3-0.8
    (0.107-0.122 m, measured), a prior >= 0.9 finds another local solution (k ~ 1.9-2.5,
    0.14-0.18 m) — stated in the README."""
    log, p = librsf
    assert rp.log_defaults(log, p)["estimator.pose_ekf.omega_scale_std"] == 0.5
    assert _rmse(librsf, "pose-ekf") <= 0.14
    no_scale = _rmse(librsf, "pose-ekf", {"estimator.pose_ekf.omega_scale_std": 0.0})
    assert 0.15 <= no_scale <= 0.18
    for prior in (0.3, 0.8):
        assert _rmse(librsf, "pose-ekf", {"estimator.pose_ekf.omega_scale_std": prior}) <= 0.125


def test_pose_ekf_uses_each_gps_fix_once() -> None:
    """GPS at 1 Hz, epochs at 10 Hz, the fix current for 1.5 s: the pose EKF fuses each fix
    once (its position variance grows between fixes, by q_p per second), not at every epoch
    (which would shrink it to the fix's variance again and again)."""
    from avtflock.io.rangelog import RangeLog

    t = np.round(np.arange(0.0, 5.0, 0.1), 10)
    anchors = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    peer = np.arange(t.size) % 3
    xy = np.array([1.0, 1.0])
    log = RangeLog(
        source="synthetic", ranges_t=t, ranges_robot=np.zeros(t.size, int),
        ranges_peer=10 + peer, ranges_value=np.linalg.norm(xy - anchors[peer], axis=1),
        ranges_peer_xy=anchors[peer], odom_t=t, odom_robot=np.zeros(t.size, int),
        odom_v=np.zeros(t.size), odom_omega=np.zeros(t.size), odom_heading=np.full(t.size, np.nan),
        gps_t=np.arange(0.0, 5.0, 1.0), gps_robot=np.zeros(5, int), gps_xy=np.tile(xy, (5, 1)),
        meta={"start": {"0": [1.0, 1.0]}, "gps_std": 0.01},
    )  # fmt: skip
    sc = load_scenario("paper", {"estimator.kind": "pose-ekf"})
    rep = rp.replay_log(log, sc)
    assert np.all(rep.mode == 0)  # GPS all along
    pxx = rep.cov[:, 0]
    at_fix = pxx[np.isin(np.round(rep.t, 10), [1.0, 2.0, 3.0])]
    later = pxx[np.isin(np.round(rep.t, 10), [1.5, 2.5, 3.5])]
    q = sc.estimator.pose_ekf.position_noise
    np.testing.assert_allclose(later - at_fix, 5 * 0.1 * q, rtol=0.05)  # grows by q_p·0.5 s
