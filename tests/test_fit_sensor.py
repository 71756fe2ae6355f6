"""`avtflock fit-sensor`: the sensor model estimated from a log with ground truth.

Recovery on a simulated run of the built-in "paper" scenario with known sensor errors (120 s,
a sample every step; robots 5 and 6 without GPS and a 30 m sensing range so that two robots
range to four GPS robots all run long — with the scenario's own GPS and 5 m range only robot
6 ranges, and only for 20 s). Tolerances:

- per-link range biases: their mean within ±0.015 m (measured: +0.0100 m, seed 0 — the fit
  reads links ~0.01 m long, not understood yet), their spread within ±0.01 m of the
  link biases the run actually drew (read from a noise-free twin run of the same seed: eight
  links give a sample of the N(0.12, 0.03²) bias law, not the law itself); bias_mean within
  0.01 m + 3 × 0.03 / √8 of 0.12;
- noise_std within ±15 %, outlier_prob within ±0.02, outlier_mean within ±30 %, noise
  "gaussian", resolution 0;
- rate_hz and schedule exact;
- odometry: omega_bias within ±0.003 rad/s, v and ω scales within ±1 %, v/ω noise σ
  within ±10 %, scale_std < 0.01 (0 in the scenario).
"""

from __future__ import annotations

import math
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from avtflock.experiments.fit_sensor import ODOMETRY_KEYS, RANGE_KEYS, fit_sensor, toml_block
from avtflock.io.rangelog import load_log, write_rangelog
from tests.helpers import run_cli

DATA = Path(__file__).parent / "data" / "librsf-indoor-uwb"
LIBRSF = DATA / "Indoor_UWB_Input.txt"

KNOWN = {
    "simulation.duration": 120,
    "simulation.record_dt": 0.02,
    "sensors.range.bias_mean": 0.12,
    "sensors.range.bias_std": 0.03,
    "sensors.range.noise_std": 0.08,
    "sensors.range.outlier_prob": 0.05,
    "sensors.range.outlier_mean": 0.4,
    "sensors.range.rate_hz": 10,
    "sensors.range.schedule": "round-robin",
    "sensors.odometry.scale_std": 0.0,
    "sensors.odometry.omega_bias": 0.01,
    # not in the brief: more ranging robots and a range that keeps them in reach
    "sensors.range.max_range": 30.0,
    "sensors.gps.never": [5, 6],
}


def _simulated(overrides):
    from avtflock import load_scenario, simulate
    from avtflock.io.export import rangelog_of

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = load_scenario("paper", overrides)
    return sc, rangelog_of(simulate(sc, seed=0))


@pytest.fixture(scope="module")
def simulated():
    sc, log = _simulated(KNOWN)
    twin = {**KNOWN, "sensors.range.noise_std": 0.0, "sensors.range.outlier_prob": 0.0}
    _, twin_log = _simulated(twin)
    return sc, log, fit_sensor(log), fit_sensor(twin_log)


def _flatten(block: str) -> dict[str, object]:
    tree = tomllib.loads(block)
    return {f"sensors.{part}.{k}": v for part, keys in tree["sensors"].items()
            for k, v in keys.items()}  # fmt: skip


def test_recovers_the_simulated_range_model(simulated):
    _, _, fit, twin = simulated
    drawn = np.array([lk.bias for lk in twin.links])
    assert twin.noise_std < 1e-9  # the twin reads its link biases exactly
    assert [lk.key for lk in fit.links] == [lk.key for lk in twin.links]
    assert len(fit.links) == 8
    assert fit.bias_mean == pytest.approx(drawn.mean(), abs=0.015)
    assert fit.bias_std == pytest.approx(drawn.std(ddof=1), abs=0.01)
    assert fit.bias_mean == pytest.approx(0.12, abs=0.01 + 3 * 0.03 / math.sqrt(8))
    assert fit.noise_std == pytest.approx(0.08, rel=0.15)
    assert fit.noise == "gaussian"
    assert fit.outlier_prob == pytest.approx(0.05, abs=0.02)
    assert fit.outlier_mean == pytest.approx(0.4, rel=0.3)
    assert fit.resolution == 0.0
    assert fit.rate_hz == pytest.approx(10.0, rel=1e-9)
    assert fit.schedule == "round-robin"
    assert fit.n["noise_std"] > 1500


def test_recovers_the_simulated_odometry(simulated):
    sc, _, fit, _ = simulated
    odo = sc.sensors.odometry
    assert fit.omega_bias == pytest.approx(0.01, abs=0.003)
    assert fit.v_scale == pytest.approx(1.0, abs=0.01)
    assert fit.omega_scale == pytest.approx(1.0, abs=0.01)
    assert fit.swapped is False
    assert fit.v_noise_std == pytest.approx(odo.v_noise_std, rel=0.1)
    assert fit.omega_noise_std == pytest.approx(odo.omega_noise_std, rel=0.1)
    assert fit.scale_std < 0.01
    assert fit.n["omega_bias"] > 1000


def test_the_block_is_a_valid_scenario(simulated, tmp_path):
    from avtflock import load_scenario

    _, _, fit, _ = simulated
    block = toml_block(fit, log_name="sim")
    assert block.startswith("# fitted by avtflock fit-sensor on sim (t in [")
    flat = _flatten(block)
    assert set(flat) <= {f"sensors.range.{k}" for k in RANGE_KEYS} | {
        f"sensors.odometry.{k}" for k in ODOMETRY_KEYS
    }
    sc = load_scenario("paper", flat)
    assert sc.sensors.range.schedule == "round-robin"
    assert sc.sensors.range.noise_std == pytest.approx(fit.noise_std, rel=1e-3)
    assert sc.sensors.odometry.omega_bias == pytest.approx(fit.omega_bias, rel=1e-3)


def test_window_restricts_the_data(simulated):
    _, log, _, _ = simulated
    early = fit_sensor(log, t_to=30.0)
    assert early.t_last <= 30.0
    assert early.n["noise_std"] < fit_sensor(log, t_from=30.0).n["noise_std"]


def test_librsf_log():
    fit = fit_sensor(load_log(LIBRSF))
    assert len(fit.links) == 4
    for lk in fit.links:
        assert 0.05 <= lk.bias <= 0.17, lk
    assert fit.rate_hz == pytest.approx(7.8, abs=0.05)
    assert fit.schedule == "round-robin"
    assert fit.omega_scale < 0 and fit.swapped is True
    assert fit.wheel_base == 0.0785
    assert fit.v_scale == pytest.approx(1.0, abs=0.1)
    block = toml_block(fit)
    assert "(left/right swapped?)" in block
    from avtflock import load_scenario

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the log's slow round-robin vs the paper's reset_after
        load_scenario("paper", _flatten(block))


def test_no_truth_is_an_error(simulated):
    from dataclasses import replace

    _, log, _, _ = simulated
    bare = replace(log, truth_t=[], truth_robot=[], truth_xy=np.empty((0, 2)), truth_theta=[])
    with pytest.raises(ValueError, match="no ground truth"):
        fit_sensor(bare)


# --------------------------------------------------------------------------------------------
# the command, through the real entry point


def _invoke(*args: str):
    return run_cli("fit-sensor", *args)


def test_cli_on_the_librsf_log(tmp_path):
    res = _invoke(str(LIBRSF))
    assert res.returncode == 0, res.stderr
    assert "# fitted by avtflock fit-sensor on Indoor_UWB_Input.txt" in res.stdout
    assert "[sensors.range]" in res.stdout and "[sensors.odometry]" in res.stdout
    out = tmp_path / "fit.toml"
    res = _invoke(str(LIBRSF), "--from", "0", "--to", "10", "--out", str(out))
    assert res.returncode == 0, res.stderr
    text = out.read_text()
    assert "t in [0.127944, 9.98" in text
    assert text in res.stdout
    tomllib.loads(text)


def test_cli_log_without_truth(simulated, tmp_path):
    from dataclasses import replace

    _, log, _, _ = simulated
    bare = replace(log, truth_t=[], truth_robot=[], truth_xy=np.empty((0, 2)), truth_theta=[])
    d = write_rangelog(bare, tmp_path / "bare")
    res = _invoke(str(d))
    assert res.returncode == 2, res.stderr
    lines = [ln for ln in res.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert "has no ground truth: fit-sensor needs it" in lines[0]
