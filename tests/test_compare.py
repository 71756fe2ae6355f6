"""`avtflock compare`: estimators side by side, the flock-broken metric, the CRLB series."""

from __future__ import annotations

import csv
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from avtflock.estimation.bounds import range_crlb_rmse
from avtflock.experiments._compare_data import columns_of
from avtflock.experiments.compare import (
    ESTIMATORS_DIR,
    NOISE_DIR,
    TIMESERIES_DIR,
    CompareError,
    load_compare,
    run_compare,
    wilson_interval,
)
from avtflock.model.reference import PointSegment, Reference
from avtflock.sensing.ranging import RangeSensorParams
from avtflock.sim.metrics import compute_metrics, crlb_series, flock_broken
from avtflock.sim.results import SimulationResult
from avtflock.sim.scenario import Robots, Scenario, Sensors, Simulation
from avtflock.viz.compare_figures import save_compare_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# A short paper run: robot 6 never has GPS, robot 3 loses it at 10 s.
SHORT = {
    "simulation.duration": 30.0,
    "simulation.settle_time": 10.0,
    "sensors.gps.lost_at": {"3": 10.0},
}
OPTIONS = {
    "noise_levels": [0.02, 0.05],
    "noise_seeds": 2,
    "timeseries_seeds": 2,
    "overrides": SHORT,
}


# ---------------------------------------------------------------- a whole comparison


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    calls: list[tuple[int, int]] = []
    result = run_compare(
        "paper",
        ["raw", "avt"],
        2,
        out,
        workers=1,
        progress=lambda d, t: calls.append((d, t)),
        **OPTIONS,
    )
    return result, calls


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as fh:
        return list(csv.DictReader(fh))


def test_files_are_written(compared):
    result, _ = compared
    out = result.out_dir
    names = ("compare.md", "compare.csv", "rmse_vs_noise.csv")
    assert result.files == tuple(out / name for name in names)  # no figure: drawn apart
    assert all((out / name).is_file() for name in names)
    assert len(list((out / ESTIMATORS_DIR / "runs").glob("*.json"))) == 2 * 2
    assert len(list((out / NOISE_DIR / "runs").glob("*.json"))) == 2 * 2 * 2
    assert len(list((out / TIMESERIES_DIR).glob("*.npz"))) == 2 * 2


def test_save_compare_figures_writes_both_pngs(compared):
    result, _ = compared
    data = result.figure_data
    assert data.robot_ids == (3, 6) and list(data.errors) == list(data.rmse) == ["raw", "avt"]
    assert data.errors["avt"].shape == (data.t.size, 2) and data.crlb.shape == (data.t.size, 2)
    assert data.noise_levels == (0.02, 0.05) and data.rmse["raw"][0].shape == (2, 2)
    assert data.rmse_crlb is not None and data.rmse_posterior_crlb is not None
    assert "mean over seeds 0, 1 (of 2 seeds)" in data.error_title
    out = result.out_dir
    paths = save_compare_figures(result)
    assert paths == [out / "error_vs_time.png", out / "rmse_vs_noise.png"]
    for path in paths:
        assert path.read_bytes().startswith(PNG_MAGIC)


def test_table_rows_and_columns(compared):
    result, _ = compared
    assert result.robot_ids == ("3", "6")
    assert [r["estimator"] for r in result.table] == ["raw", "avt"]
    rows = _csv(result.out_dir / "compare.csv")
    assert [r["estimator"] for r in rows] == ["raw", "avt"]
    for col in (
        "position_rmse_m.3_mean",
        "position_rmse_m.6_lo",
        "crlb_rmse_m.6_hi",
        "max_position_error_m.3_mean",
        "min_interrobot_distance_m_mean",
        "min_obstacle_clearance_m_mean",
        "final_goal_error_m_mean",
        "flock_broken_fraction",
        "cost_per_step_us_median",
    ):
        assert col in rows[0], col
    for row, csv_row in zip(result.table, rows, strict=True):
        assert row["n_seeds"] == 2 and csv_row["n_seeds"] == "2"
        assert float(csv_row["position_rmse_m.3_mean"]) == row["position_rmse_m.3_mean"]
    md = (result.out_dir / "compare.md").read_text()
    assert "| estimator | RMSE robot 3 [m] | RMSE robot 6 [m] |" in md
    assert md.count("\n| raw |") == 1 and md.count("\n| avt |") == 1
    # The noise table: one row per (σ, estimator).
    noise = _csv(result.out_dir / "rmse_vs_noise.csv")
    assert [(r["noise_std_m"], r["estimator"]) for r in noise] == [
        ("0.02", "raw"),
        ("0.02", "avt"),
        ("0.05", "raw"),
        ("0.05", "avt"),
    ]


def test_intervals_contain_the_mean(compared):
    result, _ = compared
    for row in result.table:
        means = [k for k in row if k.endswith("_mean")]
        assert len(means) == 4 * 2 + 4  # 4 per-robot metrics × robots 3, 6 + 4 scalars
        for key in means:
            base = key.removesuffix("_mean")
            assert row[f"{base}_lo"] <= row[key] <= row[f"{base}_hi"], key
            assert row[f"{base}_lo"] < row[f"{base}_hi"], key  # two seeds differ
        frac = row["flock_broken_fraction"]
        assert 0.0 <= row["flock_broken_lo"] <= frac <= row["flock_broken_hi"] <= 1.0
        assert frac == row["flock_broken_runs"] / 2
        assert 0 < row["cost_per_step_us_min"] <= row["cost_per_step_us_median"]
        assert row["cost_per_step_us_median"] <= row["cost_per_step_us_max"]


def test_avt_beats_raw_and_the_crlb_is_shared(compared):
    result, _ = compared
    raw, avt = result.table
    for i in ("3", "6"):
        assert avt[f"position_rmse_m.{i}_mean"] < raw[f"position_rmse_m.{i}_mean"]
        # The bound depends on the geometry, nearly the same for both estimators.
        assert avt[f"crlb_rmse_m.{i}_mean"] == pytest.approx(raw[f"crlb_rmse_m.{i}_mean"], 0.05)


def test_same_seed_same_noise_for_every_estimator(compared):
    result, _ = compared
    rows = result.estimators_sweep.rows
    by = {(r["estimator.kind"], r["seed"]): r for r in rows}
    for seed in (0, 1):
        raw, avt = by["raw", seed], by["avt", seed]
        # Measured minus true range is the noise draw alone: equal although the robots
        # moved differently (different position errors).
        assert avt["range_rmse_measured_m"] == pytest.approx(raw["range_rmse_measured_m"], 1e-9)
        assert avt["position_rmse_m.6"] != raw["position_rmse_m.6"]
    assert by["raw", 0]["range_rmse_measured_m"] != by["raw", 1]["range_rmse_measured_m"]


def test_timeseries_reruns_are_the_sweep_runs(compared):
    result, _ = compared
    by_id = {r["run"]: r for r in result.estimators_sweep.rows}
    for run in result.plan.timeseries_runs:
        with np.load(result.out_dir / TIMESERIES_DIR / f"{run.run_id}.npz") as data:
            assert list(data["ids"]) == [3, 6]
            for j, i in enumerate((3, 6)):
                err = data["error"][:, j]
                rms = math.sqrt(np.nanmean(err**2))
                assert rms == pytest.approx(by_id[run.run_id][f"position_rmse_m.{i}"], 1e-12)


def test_progress_counts_every_simulation(compared):
    result, calls = compared
    total = 2 * 2 + 2 * 2 * 2 + 2 * 2
    assert result.plan.total == total
    assert calls[0] == (0, total) and calls[-1] == (total, total)
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:], strict=False))


def test_resume_runs_nothing_then_only_what_is_missing(compared):
    result, _ = compared
    out = result.out_dir
    runs = sorted((out / ESTIMATORS_DIR / "runs").glob("*.json"))
    stamps = {p: p.stat().st_mtime_ns for p in runs}
    again = run_compare("paper", ["raw", "avt"], 2, out, workers=1, **OPTIONS)
    assert again.n_run == 0 and again.n_skipped == result.plan.total
    assert {p: p.stat().st_mtime_ns for p in runs} == stamps
    assert again.table == result.table
    # The figures of a resumed comparison are those of the first one (the cached series).
    for kind, err in result.figure_data.errors.items():
        np.testing.assert_array_equal(again.figure_data.errors[kind], err)
    # Lose one sweep run and one time series (as after a crash): exactly those run again.
    runs[0].unlink()
    next((out / TIMESERIES_DIR).glob("*.npz")).unlink()
    third = run_compare("paper", ["raw", "avt"], 2, out, workers=1, **OPTIONS)
    assert third.n_run == 2
    assert len(list((out / ESTIMATORS_DIR / "runs").glob("*.json"))) == 4
    for a, b in zip(third.table, result.table, strict=True):
        assert a["position_rmse_m.3_mean"] == b["position_rmse_m.3_mean"]


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        (
            {"estimators": ["avt", "kalman"]},
            "estimators: 'kalman' is not an estimator (allowed: raw",
        ),
        ({"estimators": []}, "estimators: empty list"),
        ({"estimators": ["avt", "avt"]}, "estimators: 'avt' appears twice"),
        ({"seeds": 0}, "seeds: need at least 1 seed (got 0)"),
        ({"seeds": [1, 1]}, "seeds: expected"),
        ({"noise_levels": [0.05, 0.0]}, "noise_levels: 0.0 is not a range-noise σ"),
        ({"noise_levels": [-0.1]}, "noise_levels: -0.1"),
        ({"noise_levels": [float("nan")]}, "noise_levels: nan"),
        ({"noise_levels": []}, "noise_levels: empty list"),
        ({"noise_seeds": 0}, "noise_seeds: need at least 1"),
        ({"timeseries_seeds": 0}, "timeseries_seeds: need at least 1"),
        ({"overrides": {"estimator.kind": "raw"}}, "estimator.kind is what compare varies"),
        ({"overrides": {"flocking.h": 3.0}}, 'overrides."flocking.h": value 3.0 rejected'),
        ({"scenario": "no-such"}, "scenario: 'no-such' is neither a built-in"),
    ],
)
def test_bad_options_fail_in_one_line_before_any_run(kwargs, needle, tmp_path):
    args = {"scenario": "paper", "estimators": ["raw", "avt"], "seeds": 2, **kwargs}
    out = tmp_path / "never"
    with pytest.raises(CompareError) as info:
        run_compare(args.pop("scenario"), args.pop("estimators"), args.pop("seeds"), out, **args)
    assert needle in str(info.value) and "\n" not in str(info.value)
    assert not out.exists()


def test_load_compare_defaults():
    plan = load_compare("paper", seeds=3, overrides=SHORT)
    assert plan.estimators[:2] == ("raw", "avt") and len(plan.estimators) >= 2
    assert plan.seeds == (0, 1, 2) and plan.noise_seeds == (0, 1, 2)
    assert plan.noise_levels == (0.02, 0.05, 0.1)
    assert plan.timeseries_seeds == (0, 1, 2)
    n = len(plan.estimators)
    assert plan.total == n * 3 + 3 * n * 3 + n * 3


def test_series_of_a_robot_with_gps_all_along_are_nan():
    # With random GPS events the denied robots differ between seeds.
    data = {"t": np.arange(3.0), "ids": np.array([2, 5]), "error": np.arange(6.0).reshape(3, 2)}
    got = columns_of(data, "error", [5, 7, 2])
    np.testing.assert_array_equal(got[:, 0], [1.0, 3.0, 5.0])
    assert np.isnan(got[:, 1]).all()
    np.testing.assert_array_equal(got[:, 2], [0.0, 2.0, 4.0])


def test_wilson_interval():
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(1.959963984540054**2 / (20 + 1.959963984540054**2))
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(1 - 0.16113, abs=1e-5)
    lo, hi = wilson_interval(5, 10)  # symmetric about 1/2
    assert lo == pytest.approx(1 - hi) and lo == pytest.approx(0.23659, abs=1e-5)
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


# ---------------------------------------------------------------- the CLI


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return run_cli("compare", *args, cwd=cwd)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--estimators", "avt,kalman"], "--estimators: 'kalman' is not an estimator"),
        (["--seeds", "0"], "--seeds: need at least 1 seed (got 0)"),
        (["--noise-levels", "0.02,-1"], "--noise-levels: -1.0 is not a range-noise σ"),
        (["--noise-levels", "0.02,abc"], "--noise-levels: 'abc' is not a number"),
        (["--set", "flocking.h=3"], "--set flocking.h: value 3 rejected"),
    ],
)
def test_cli_bad_input_exits_2_with_one_line(args, needle, tmp_path):
    p = _cli(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], p.stderr
    assert "Traceback" not in p.stderr and not (tmp_path / "out").exists()


def test_cli_compare_runs_and_prints_the_table(tmp_path):
    sets = [
        "--set",
        "simulation.duration=4",
        "--set",
        "simulation.settle_time=1",
        "--set",
        "sensors.gps.lost_at={3 = 1.0}",
    ]
    args = ["--estimators", "raw,avt", "--seeds", "1", "--noise-levels", "0.05"]
    p = _cli(*args, *sets, "--workers", "1", "--out", "cmp", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "RMSE robot 3 [m]" in p.stdout and "flock broken" in p.stdout
    assert "raw" in p.stdout and "avt" in p.stdout
    names = ["compare.md", "compare.csv", "rmse_vs_noise.csv", "error_vs_time.png"]
    names.append("rmse_vs_noise.png")
    assert f"cmp: {', '.join(names)}" in " ".join(p.stdout.split()), p.stdout
    for name in names:
        assert (tmp_path / "cmp" / name).is_file(), name
    for name in ("error_vs_time.png", "rmse_vs_noise.png"):
        assert (tmp_path / "cmp" / name).read_bytes().startswith(PNG_MAGIC)


# ---------------------------------------------------------------- flock_broken, crlb_series


def _hand_result(q_true, q_belief=None, gps=None, settle=1.0, ranges=None, sigma=0.05):
    """A SimulationResult built by hand: samples at t = 0, 1, 2, ... s."""
    q_true = np.asarray(q_true, float)
    t_n, n, _ = q_true.shape
    sc = Scenario(
        name="hand",
        simulation=Simulation(duration=float(t_n - 1), dt=1.0, record_dt=1.0, settle_time=settle),
        robots=Robots(count=n),
        reference=Reference((PointSegment(0.0, (0.0, 0.0)),)),
        sensors=Sensors(range=RangeSensorParams(noise_std=sigma)),
    )
    nan = np.full((t_n, n, n), np.nan)
    return SimulationResult(
        scenario=sc,
        seed=0,
        t=np.arange(t_n, dtype=float),
        q_true=q_true,
        theta=np.zeros((t_n, n)),
        q_belief=q_true.copy() if q_belief is None else np.asarray(q_belief, float),
        gps=np.ones((t_n, n), bool) if gps is None else np.asarray(gps, bool),
        mode=np.zeros((t_n, n), np.int8),
        range_measured=nan if ranges is None else ranges,
        range_filtered=nan if ranges is None else ranges,
        command=np.zeros((t_n, n, 2)),
        inputs=np.zeros((t_n, n, 2)),
        q_ref=np.zeros((t_n, 2)),
    )


# Three robots 0.41 m apart (d), four samples; r = 0.6, d = 0.41 (FlockingParams defaults).
TRIANGLE = np.array([[0.0, 0.0], [0.41, 0.0], [0.205, 0.355]])


def _still(samples: int = 4) -> np.ndarray:
    return np.repeat(TRIANGLE[None], samples, axis=0)


def test_flock_not_broken_when_together_and_accurate():
    q = _still()
    gps = np.ones((4, 3), bool)
    gps[:, 2] = False
    belief = q.copy()
    belief[:, 2, 0] += 0.3  # off by 0.3 m < d
    res = _hand_result(q, belief, gps)
    assert flock_broken(res) is False
    assert compute_metrics(res)["flock_broken"] is False


def test_flock_broken_when_a_robot_ends_alone():
    q = _still()
    q[-1, 2] = [0.205, 0.355 + 0.7]  # nearest other robot ≈ 1.06 m > r at the last sample
    assert flock_broken(_hand_result(q)) is True
    q = _still()
    q[1, 2] = [0.205, 5.0]  # alone in the middle of the run only: not broken
    assert flock_broken(_hand_result(q)) is False
    q = _still()
    q[-1, 2] = [0.205 + 0.59, 0.0]  # 0.385 m from robot 2 at the end: still in the flock
    assert flock_broken(_hand_result(q)) is False


def test_flock_broken_when_an_estimate_is_off_by_more_than_d():
    q = _still()
    gps = np.ones((4, 3), bool)
    gps[:, 1] = False
    belief = q.copy()
    belief[2, 1, 1] += 0.42  # > d = 0.41 at t = 2 s, after settling (1 s), no GPS
    assert flock_broken(_hand_result(q, belief, gps)) is True
    assert flock_broken(_hand_result(q, belief, gps, settle=2.5)) is False  # before settling
    gps_at_2 = gps.copy()
    gps_at_2[2, 1] = True  # the robot had GPS then: its belief is not an estimate
    assert flock_broken(_hand_result(q, belief, gps_at_2)) is False
    belief[2, 1, 1] = q[2, 1, 1] + 0.40  # below d
    assert flock_broken(_hand_result(q, belief, gps)) is False


def test_crlb_series_symmetric_three_anchors():
    # Robot 0 at the centre of three GPS robots 1 m away at 120°: J = (3/2)/σ² I,
    # trace(J⁻¹) = (4/3) σ², bound = σ √(4/3).
    angles = np.deg2rad([90.0, 210.0, 330.0])
    pos = np.vstack([[0.0, 0.0], np.c_[np.cos(angles), np.sin(angles)]])
    q = np.repeat(pos[None], 3, axis=0)
    gps = np.ones((3, 4), bool)
    gps[:, 0] = False
    gps[0, 0] = True
    ranges = np.full((3, 4, 4), np.nan)
    ranges[:, 0, 1:] = 1.0
    ranges[2, 0, 3] = np.nan  # the last sample: two anchors only
    res = _hand_result(q, gps=gps, ranges=ranges, sigma=0.1)
    bound = crlb_series(res)
    assert bound.shape == (3, 4)
    assert np.isnan(bound[0]).all() and np.isnan(bound[:, 1:]).all()  # GPS: NaN
    assert bound[1, 0] == pytest.approx(0.1 * math.sqrt(4 / 3), rel=1e-12)
    two = range_crlb_rmse(pos[1:3], pos[0], [True, True], 0.1)
    assert bound[2, 0] == pytest.approx(float(two), rel=1e-12)
    # crlb_rmse_m is the RMS of this series over the robot's GPS-less samples.
    crlb = compute_metrics(res)["crlb_rmse_m"]
    assert crlb == {"1": pytest.approx(math.sqrt((bound[1, 0] ** 2 + bound[2, 0] ** 2) / 2))}
    # σ = 0: no bound at all.
    assert np.isnan(crlb_series(_hand_result(q, gps=gps, ranges=ranges, sigma=0.0))).all()
    # A range to a robot without GPS (the cooperative estimator's) is not an anchor.
    gps_lost = gps.copy()
    gps_lost[1, 3] = False
    lost = crlb_series(_hand_result(q, gps=gps_lost, ranges=ranges, sigma=0.1))
    assert lost[1, 0] == pytest.approx(float(two), rel=1e-12)
