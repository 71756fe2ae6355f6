# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial 4: replay real data
#
# Everything so far came from avtflock's own idealised world. `avtflock replay` runs the
# same estimators, through the same compiled kernels, on a *recorded* log, on its own time
# stamps, one reading at a time. The repository ships one real log as test data: libRSF's
# *Indoor UWB* set (one differential-drive robot, 30 s, four UWB anchors heard one at a
# time at 7.8 Hz, wheel odometry without a heading, ground truth; © Tim Pfeifer,
# TU Chemnitz, CC BY-SA 4.0, `tests/data/librsf-indoor-uwb/ATTRIBUTION.md`).
#
# We read the log, look at what it implies for the estimators, replay several of them,
# score them against the truth, look at the range residuals and fit the simulator's sensor
# model to the log. Background and the full results: [Real data: replay](../real-data.md).
#
# Writes, in the current directory: `replay_error.png`, `residuals.png`, `uwb-sensor.toml`
# and `results/replay-uwb/` (written by the command line).

# %%
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from avtflock.experiments import replay as rp
from avtflock.experiments.fit_sensor import fit_sensor, toml_block
from avtflock.io.rangelog import load_log


def repository_root() -> Path:
    """The checkout this tutorial lives in (docs/tutorials/ → two levels up)."""
    here = Path(__file__).resolve().parent if "__file__" in globals() else Path.cwd()
    for folder in (here, *here.parents):
        if (folder / "tests" / "data" / "librsf-indoor-uwb").is_dir():
            return folder
    raise FileNotFoundError("run this tutorial from an avtflock checkout (it needs tests/data)")


LOG = repository_root() / "tests" / "data" / "librsf-indoor-uwb" / "Indoor_UWB_Input.txt"

# %% [markdown]
# ## Read the log
#
# `load_log` reads a libRSF text file (its `_GT` sibling is the truth) or an avtflock range
# log directory. A bad log gets one line naming the file and line (`RangeLogError`).

# %%
log = load_log(LOG)
print(
    f"{LOG.name}: {log.ranges_t.size} ranges, {log.odom_t.size} odometry readings, "
    f"truth: {log.has_truth}"
)
print("anchors:", log.anchors())
for note in log.notes:
    print("note:", note)

# %% [markdown]
# ## What the log implies: the log defaults
#
# The paper's parameters suit 50 Hz ranging with σ = 5 cm. This log reads each anchor every
# 0.5 s, so the estimators' parameters are picked from the log's rates, speeds and stated
# variances — never from its truth — and printed (`avtflock replay --no-log-defaults` keeps
# the paper's values).

# %%
prepared = rp.prepare(log)
defaults = rp.log_defaults(log, prepared)
for key, value in sorted(defaults.items()):
    print(f"{key} = {value:.4g}" if isinstance(value, float) else f"{key} = {value}")

# %% [markdown]
# ## Replay the estimators and score them
#
# `scenario_for` builds the scenario of one estimator (the base scenario, then the log
# defaults, then your `--set` keys); `replay_log` runs it; `score` compares the estimates
# with the truth. The README's table has all of them; `raw` (each anchor's latest range,
# then multilateration) is the baseline to beat, and the pose EKF, which estimates the
# heading, a range bias and the odometry's turn-rate scale, beats it clearly.

# %%
kinds = ["raw", "avt", "kf", "ekf", "pose-ekf"]
results, scores = {}, {}
for kind in kinds:
    scenario, _ = rp.scenario_for(log, prepared, kind, "paper", {})
    results[kind] = rp.replay_log(log, scenario, prepared)
    scores[kind] = rp.score(log, results[kind])
    s, us = scores[kind], results[kind].us_per_reading
    print(
        f"{kind:9s} RMSE {s['position_rmse_m']:.3f} m  p95 {s['p95_error_m']:.3f} m  "
        f"max {s['max_error_m']:.3f} m  ({us:.2f} µs/reading)"
    )

# the range-bias state of the least squares: (x, y, b) per epoch
scenario, _ = rp.scenario_for(log, prepared, "raw", "paper", {"estimator.range_bias": True})
biased = rp.score(log, rp.replay_log(log, scenario, prepared))
print(f"raw + range_bias RMSE {biased['position_rmse_m']:.3f} m")
assert scores["pose-ekf"]["position_rmse_m"] < scores["raw"]["position_rmse_m"]
assert biased["position_rmse_m"] < scores["raw"]["position_rmse_m"]

# %% [markdown]
# The error of each estimator against time, from the replayed estimates and the truth
# interpolated at their time stamps:

# %%
fig, ax = plt.subplots(figsize=(8, 3.5))
for kind, res in results.items():
    truth = rp.truth_at(log, res.robot, res.t)
    err = np.hypot(*(res.xy - truth).T)
    ax.plot(res.t, err, lw=0.9, label=f"{kind} ({scores[kind]['position_rmse_m']:.3f} m)")
ax.set_xlabel("t [s]")
ax.set_ylabel("position error [m]")
ax.set_title(LOG.name)
ax.legend(fontsize=8, ncol=3)
fig.tight_layout()
fig.savefig("replay_error.png", dpi=100)

# %% [markdown]
# ## The range residuals: the error is mostly bias
#
# `link_residuals` compares every range with the distance from the true position to its
# anchor. Every link reads long by several centimetres: a bias common to the links, which
# is what `estimator.range_bias` and the pose EKF's bias state remove.

# %%
links = rp.link_residuals(log)
fig, ax = plt.subplots(figsize=(8, 3.5))
for key, d in links.items():
    print(
        f"{key}: bias {d['bias_m']:+.3f} m, σ {d['sigma_m']:.3f} m, "
        f"outliers {100 * d['outlier_fraction']:.0f} %"
    )
    ax.plot(d["t"], d["residual"], ".", ms=3, label=key)
ax.axhline(0.0, color="k", lw=0.8)
ax.set_xlabel("t [s]")
ax.set_ylabel("range − true distance [m]")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig("residuals.png", dpi=100)

# %% [markdown]
# ## Fit the simulator's sensor model to the log
#
# `fit_sensor` (the `avtflock fit-sensor` command) estimates the range model (bias per link,
# σ, heavy tails, outliers, rate, schedule) and the odometry's calibration against the
# truth, and `toml_block` prints a `[sensors.range]` / `[sensors.odometry]` block to paste
# into a scenario, so that the simulator produces ranges like these.

# %%
fit = fit_sensor(log, t_to=10.0)
block = toml_block(fit, LOG.name)
Path("uwb-sensor.toml").write_text(block, encoding="utf-8")
print(block)

# %% [markdown]
# ## From the command line
#
# The same in one command, with every estimator, the figures and the tables
# (`metrics.json`, `estimates.csv`, `trajectory.png`, `error.png`, `residuals.png`,
# `compare.md`):

# %%
cmd = [sys.executable, "-m", "avtflock.cli", "replay", str(LOG), "--out", "results/replay-uwb"]
done = subprocess.run(cmd, capture_output=True, text=True, check=True)
print(done.stdout[-1500:])
assert Path("results/replay-uwb/compare.md").is_file()
