"""Realistic range and odometry errors (avtflock.sensing.ranging): link biases, Student-t noise,
NLOS outliers, resolution, ranging rate and round-robin schedule, wheel-scale error and gyro
bias — hand-checked values, statistics over counter-based draws, one short run, validation.
With every key at its default the readings are those of the plain model (bit for bit)."""

from __future__ import annotations

import math
import tomllib
import warnings

import numpy as np
import pytest
from scipy import stats

from avtflock import simulate
from avtflock.io.config import ScenarioError, ScenarioWarning, load_config, to_toml, validate_config
from avtflock.sensing.noise import STREAM_ODOMETRY, STREAM_RANGE_NOISE, counter_normal, stream_key
from avtflock.sensing.ranging import (
    GPSParams,
    OdometryParams,
    RangeSensorParams,
    SensorRecord,
    odometry_reading,
    range_reading,
    ranging_slot,
    round_robin_select,
    sensor_record,
    student_t_unit,
)

KEY = np.uint64(stream_key(0))
N_DRAWS = 20_000


def _sr(**range_keys) -> SensorRecord:
    odo = {
        k: range_keys.pop(k) for k in ("scale_std", "omega_bias", "v_noise_std") if k in range_keys
    }
    return sensor_record(RangeSensorParams(**range_keys), GPSParams(), OdometryParams(**odo))


def _readings(sr: SensorRecord, d: float = 10.0, n: int = N_DRAWS, key=KEY) -> np.ndarray:
    """Readings of robot 1 → 2 at steps 0..n−1 (one link, independent noise per step)."""
    return np.array([range_reading(key, k, 1, 2, d, sr) for k in range(n)])


# --- defaults: nothing changes ---------------------------------------------------------------


def test_defaults_are_off_and_give_the_plain_readings() -> None:
    sr = sensor_record(RangeSensorParams(), GPSParams(), OdometryParams())
    assert sr == SensorRecord(0.05, 5.0, 0.0, 8, 0.0, 0.0, 0.0)  # the new fields: their defaults
    for k, d in [(0, 1.0), (3, 0.02), (17, 4.5)]:
        z = counter_normal(KEY, STREAM_RANGE_NOISE, k, 0, 1)
        assert range_reading(KEY, k, 0, 1, d, sr) == max(0.0, d + 0.05 * z)  # bits
    sr = _sr(v_noise_std=0.1)
    v, w = odometry_reading(KEY, 5, 2, 0.3, -0.2, sr)
    assert (v, w) == (0.3 + 0.1 * counter_normal(KEY, STREAM_ODOMETRY, 5, 2, 0), -0.2)
    assert ranging_slot(7, 0.02, sr) == (True, 7)


# --- resolution ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("d", "res", "want"),
    [(1.234, 0.1, 1.2), (1.25, 0.1, 1.3), (1.13, 0.25, 1.25), (1.12, 0.25, 1.0), (0.04, 0.1, 0.0)],
)
def test_resolution_rounds_to_the_nearest_multiple(d: float, res: float, want: float) -> None:
    sr = _sr(noise_std=0.0, resolution=res)
    assert range_reading(KEY, 0, 0, 1, d, sr) == pytest.approx(want, abs=1e-12)


def test_resolution_grid_with_noise() -> None:
    r = _readings(_sr(noise_std=0.05, resolution=0.02), n=2000)
    assert np.allclose(r / 0.02, np.round(r / 0.02), atol=1e-9)
    assert len(np.unique(np.round(r, 9))) > 5


# --- link bias -------------------------------------------------------------------------------


def test_bias_is_constant_per_link_and_differs_between_links_and_seeds() -> None:
    sr = _sr(noise_std=0.0, bias_mean=0.02, bias_std=0.1)
    d = 3.0
    b01 = [range_reading(KEY, k, 0, 1, d, sr) - d for k in range(50)]
    assert np.ptp(b01) == 0.0  # the same at every step
    assert range_reading(KEY, 9, 1, 0, d, sr) - d == b01[0]  # same both ways
    assert range_reading(KEY, 0, 0, 2, d, sr) - d != b01[0]  # another link
    other = np.uint64(stream_key(1))
    assert range_reading(other, 0, 0, 1, d, sr) - d != b01[0]  # another seed
    links = np.array([range_reading(KEY, 0, i, 1000 + i, d, sr) - d for i in range(N_DRAWS)])
    assert links.mean() == pytest.approx(0.02, abs=4 * 0.1 / math.sqrt(N_DRAWS))
    assert links.std() == pytest.approx(0.1, rel=0.03)


def test_bias_mean_alone_shifts_every_reading() -> None:
    sr = _sr(noise_std=0.0, bias_mean=-0.07)
    assert range_reading(KEY, 4, 3, 5, 2.0, sr) == pytest.approx(1.93, abs=1e-15)


# --- outliers --------------------------------------------------------------------------------


def test_outliers_are_positive_with_the_given_rate_and_mean() -> None:
    excess = _readings(_sr(noise_std=0.0, outlier_prob=0.3, outlier_mean=0.5)) - 10.0
    assert excess.min() >= 0.0
    hit = excess[excess > 0]
    assert hit.size / N_DRAWS == pytest.approx(0.3, abs=0.015)
    assert hit.mean() == pytest.approx(0.5, rel=0.04)
    assert stats.kstest(hit, stats.expon(scale=0.5).cdf).pvalue > 1e-3


# --- Student-t noise -------------------------------------------------------------------------


def test_student_t_has_the_noise_std_and_heavy_tails() -> None:
    noise = _readings(_sr(noise_std=0.1, noise="student-t", dof=6.0), n=40_000) - 10.0
    gauss = _readings(_sr(noise_std=0.1), n=40_000) - 10.0
    assert noise.std() == pytest.approx(0.1, rel=0.04)
    assert abs(noise.mean()) < 0.003
    assert stats.kurtosis(noise) > 1.5  # theory: excess 3 for dof = 6
    assert abs(stats.kurtosis(gauss)) < 0.15
    # built on the reading's own Gaussian draw: same sign, tending to it as dof grows
    assert np.all(np.sign(noise) == np.sign(gauss))


@pytest.mark.parametrize("dof", [2.3, 3.7, 10.0])
def test_student_t_chi2_draw_for_real_dof(dof: float) -> None:
    """t = z · sqrt((dof − 2) / V): with z = 1 the draw gives back V ~ χ²_dof (mean dof,
    variance 2 dof), for a non-integer dof too."""
    t = np.array([student_t_unit(KEY, k, 0, 1, 1.0, dof) for k in range(N_DRAWS)])
    v = (dof - 2.0) / t**2
    assert v.mean() == pytest.approx(dof, rel=0.03)
    assert v.var() == pytest.approx(2 * dof, rel=0.08)
    assert stats.kstest(v, stats.chi2(dof).cdf).pvalue > 1e-3


# --- ranging rate and round-robin ------------------------------------------------------------


def test_rate_hz_ranges_every_one_over_rate_seconds() -> None:
    dt = 0.02
    sr = _sr(rate_hz=5.0)
    on = [k for k in range(200) if ranging_slot(k, dt, sr)[0]]
    assert on == list(range(0, 200, 10))
    assert [ranging_slot(k, dt, sr)[1] for k in on] == list(range(20))
    odd = _sr(rate_hz=3.0)  # 1/3 s is no multiple of dt: the first step after each multiple
    on = [k for k in range(300) if ranging_slot(k, dt, odd)[0]]
    assert on[:4] == [0, 17, 34, 50] and set(np.diff(on)) <= {16, 17}
    assert all(ranging_slot(k, dt, _sr(rate_hz=50.0)) == (True, k) for k in range(100))


def test_round_robin_reads_each_selected_peer_once_per_cycle() -> None:
    cand_j = np.array([7, 2, 5, 9, 3], np.int64)
    chosen_selected = np.array([True, True, False, True, True])
    picked = []
    for slot in range(3, 3 + 8):  # any 8 consecutive slots = two cycles of 4
        selected = chosen_selected.copy()
        round_robin_select(cand_j, 5, selected, slot)
        assert selected.sum() == 1 and not selected[2]
        picked.append(int(cand_j[np.flatnonzero(selected)[0]]))
    assert picked[:4] == [9, 2, 3, 7]  # slot 3 → the 4th in index order, then cycling
    assert sorted(picked[:4]) == sorted(picked[4:]) == [2, 3, 7, 9]
    one = np.array([False, True, False, False, False])
    round_robin_select(cand_j, 5, one, 5)
    assert one.tolist() == [False, True, False, False, False]


@pytest.mark.filterwarnings("ignore::avtflock.io.config.ScenarioWarning")
def test_short_paper_run_with_the_errors_on() -> None:
    """10 Hz round-robin ranging with biased, heavy-tailed, outlier-prone, quantised
    readings and a scale error and gyro bias: runs, finite metrics; readings only every
    0.1 s and one per slot; the cell-list search gives the same beliefs."""
    keys = {
        "simulation.duration": 4.0,
        "simulation.record_dt": 0.02,
        "sensors.range.bias_std": 0.03,
        "sensors.range.noise": "student-t",
        "sensors.range.dof": 3.5,
        "sensors.range.outlier_prob": 0.05,
        "sensors.range.resolution": 0.01,
        "sensors.range.rate_hz": 10.0,
        "sensors.range.schedule": "round-robin",
        "sensors.odometry.scale_std": 0.02,
        "sensors.odometry.omega_bias": 0.01,
    }
    res = simulate(load_config("paper", keys), seed=3)
    per_sample = np.isfinite(res.range_measured).sum(axis=(1, 2))
    k = np.rint(res.t / 0.02).astype(int)
    assert np.all(per_sample[k % 5 != 0] == 0)
    assert np.all(per_sample[k % 5 == 0] == 1)  # robot 6, one partner per slot
    m = res.metrics
    for name in ("position_rmse_all_m", "range_rmse_measured_m", "final_goal_error_m"):
        assert math.isfinite(m[name]), name
    r = res.range_measured[np.isfinite(res.range_measured)]
    assert np.allclose(r / 0.01, np.round(r / 0.01), atol=1e-6)
    cells = simulate(load_config("paper", {**keys, "simulation.duration": 1.0}), seed=3,
                     neighbours="cells")  # fmt: skip
    assert np.array_equal(cells.q_belief, res.q_belief[: cells.q_belief.shape[0]])


# --- odometry --------------------------------------------------------------------------------


def test_odometry_scale_error_is_constant_per_robot() -> None:
    sr = _sr(scale_std=0.05)
    v = np.array(
        [[odometry_reading(KEY, k, i, 1.0, 0.0, sr)[0] for k in range(5)] for i in range(3)]
    )
    assert np.all(np.ptp(v, axis=1) == 0.0) and len(set(v[:, 0])) == 3
    assert odometry_reading(KEY, 2, 1, 0.4, 0.0, sr)[0] == pytest.approx(0.4 * v[1, 0], rel=1e-15)
    s = np.array([odometry_reading(KEY, 0, i, 1.0, 0.0, sr)[0] - 1.0 for i in range(N_DRAWS)])
    assert abs(s.mean()) < 4 * 0.05 / math.sqrt(N_DRAWS)
    assert s.std() == pytest.approx(0.05, rel=0.03)
    assert odometry_reading(np.uint64(stream_key(1)), 0, 1, 1.0, 0.0, sr)[0] != v[1, 0]


def test_omega_bias_shifts_the_measured_turn_rate() -> None:
    sr = sensor_record(
        RangeSensorParams(), GPSParams(), OdometryParams(omega_noise_std=0.02, omega_bias=0.01)
    )
    w = np.array([odometry_reading(KEY, k, 0, 0.2, 0.5, sr)[1] for k in range(N_DRAWS)])
    assert w.mean() - 0.5 == pytest.approx(0.01, abs=4 * 0.02 / math.sqrt(N_DRAWS))
    assert w.std() == pytest.approx(0.02, rel=0.03)


# --- validation ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "bad"),
    [
        ("sensors.range.bias_std", -0.1),
        ("sensors.range.bias_mean", math.nan),
        ("sensors.range.dof", 2.0),
        ("sensors.range.outlier_prob", 1.0),
        ("sensors.range.outlier_mean", 0.0),
        ("sensors.range.resolution", -0.01),
        ("sensors.range.noise", "cauchy"),
        ("sensors.range.schedule", "x"),
        ("sensors.range.rate_hz", 0.0),
        ("sensors.range.rate_hz", math.nan),
        ("sensors.odometry.scale_std", -1.0),
        ("sensors.odometry.omega_bias", math.inf),
    ],
)
def test_bad_values_name_the_key(key: str, bad: object) -> None:
    with pytest.raises(ScenarioError) as info:
        load_config("paper", {key: bad})
    assert str(info.value).startswith(f"{key}: ")


def test_limits_are_in_the_messages() -> None:
    with pytest.raises(ScenarioError, match=r"sensors.range.dof: .*greater than 2"):
        load_config("paper", {"sensors.range.dof": 2})
    with pytest.raises(ScenarioError, match=r"sensors.range.schedule: .*'all' or 'round-robin'"):
        load_config("paper", {"sensors.range.schedule": "x"})


def test_full_toml_round_trips_the_new_keys() -> None:
    sc = load_config("paper", {"sensors.range.schedule": "round-robin", "sensors.range.dof": 3.0})
    data = tomllib.loads(to_toml(sc))
    assert data["sensors"]["range"]["rate_hz"] == math.inf
    assert data["sensors"]["odometry"]["omega_bias"] == 0.0
    assert validate_config(data).sensors == sc.sensors


def test_doubtful_schedules_warn() -> None:
    with pytest.warns(ScenarioWarning, match="dead-reckon"):
        load_config("paper", {"sensors.range.schedule": "round-robin", "estimator.kind": "raw"})
    with pytest.warns(ScenarioWarning, match="reset_after"):
        load_config("paper", {"sensors.range.rate_hz": 0.5})
    with warnings.catch_warnings():
        warnings.simplefilter("error", ScenarioWarning)
        load_config(
            "paper", {"sensors.range.rate_hz": 10.0, "sensors.range.schedule": "round-robin"}
        )
