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
# # Tutorial 3: estimators and the bounds
#
# A GPS-denied robot estimates its position from noisy ranges to GPS robots. This tutorial
# takes the pieces apart: the Adaptive Value Tracker on one range channel, multilateration
# of one snapshot against its Cramér–Rao bound, then every registered estimator on the
# `paper` scenario with both bounds, and finally `run_compare`, the engine of
# `avtflock compare`. Background: [Estimators and the bounds](../estimators.md).
#
# The simulations are shortened (120 s, robot 3 losing its GPS at 20 s, metrics after
# 20 s of settling; the comparison with two seeds), so the numbers are indicative, not the
# README's 20-seed results.
#
# Writes, in the current directory: `avt_channel.png`, `estimators.png` and `compare/`
# (with `compare.md`, `compare.csv`, `error_vs_time.png`, `rmse_vs_noise.png`).

# %%
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import avtflock
from avtflock.estimation.bounds import range_crlb_rmse
from avtflock.viz.compare_figures import save_compare_figures

rng = np.random.default_rng(0)

# %% [markdown]
# ## One range channel: the Adaptive Value Tracker
#
# Algorithm 1 of the paper: the tracker compares its value with each new reading, moves by
# a step Δ in the reading's direction, doubles Δ (λ_inc) when the direction repeats and
# divides it (λ_dec) on a reversal or when the error is within the tolerance (PRESERVE).
# It uses only the sign of the error, so Δ_min must sit well below the noise. The `paper`
# values: Δ_min = 0.002 m, Δ_max = 0.05 m, λ_inc = 2, λ_dec = 3, tolerance 0.025 m = σ/2.
#
# A range that is constant at 2 m, then grows by 2 mm per step (0.1 m/s at 50 Hz), read
# with σ = 0.05 m.
# On this channel a moving mean of 10 readings does a little better than the AVT, as on
# `paper` (the README's comparison: AVT, moving mean and Kalman filter within each other's
# intervals at σ = 0.05 m).

# %%
n = 400
truth = np.where(np.arange(n) < 200, 2.0, 2.0 + 0.002 * (np.arange(n) - 200))
readings = truth + rng.normal(0.0, 0.05, n)

avt = avtflock.AdaptiveValueTracker(
    0.0, 10.0, 0.002, 0.05, initial=readings[0], increase_factor=2.0, decrease_factor=3.0
)
tracked = np.array([avt.track(z, tolerance=0.025) for z in readings])
window = 10
mean = np.array([readings[max(0, k - window + 1) : k + 1].mean() for k in range(n)])

for name, series in (("readings", readings), ("AVT", tracked), ("moving mean (10)", mean)):
    err = series[50:] - truth[50:]
    print(f"{name:18s} RMS error {np.sqrt(np.mean(err**2)):.4f} m")

fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(readings, ".", ms=2, color="0.6", label="readings (σ = 0.05 m)")
ax.plot(mean, color="tab:green", lw=1, label="moving mean, W = 10")
ax.plot(tracked, color="tab:blue", lw=1.2, label="AVT")
ax.plot(truth, "k--", lw=0.8, label="true range")
ax.set_xlabel("step")
ax.set_ylabel("range [m]")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig("avt_channel.png", dpi=100)

# %% [markdown]
# ## One snapshot: multilateration and its Cramér–Rao bound
#
# Four GPS robots at known positions, one robot ranging to them. `multilaterate` solves
# eq. (18)–(20) (sign-corrected) in the least-squares sense; `range_crlb_rmse` is the
# bound on the RMSE of *any* unbiased estimator of one snapshot of ranges,
# √trace(J⁻¹) with J = Σ u uᵀ/σ². The linear least squares sits above it: it is not
# efficient (the README measured 1.8× on `paper`; `estimator.refine = "gauss-newton"`
# reaches the bound).

# %%
anchors = np.array([[0.0, 0.0], [0.4, 0.0], [0.0, 0.4], [0.45, 0.45]])
position = np.array([0.25, -0.3])
sigma = 0.05
true_ranges = np.linalg.norm(anchors - position, axis=1)

estimates = np.array(
    [
        avtflock.multilaterate(anchors, np.abs(true_ranges + rng.normal(0, sigma, 4)))
        for _ in range(2000)
    ]
)
rmse = np.sqrt(np.mean(np.sum((estimates - position) ** 2, axis=1)))
bound = float(range_crlb_rmse(anchors, position, np.ones(4, dtype=bool), sigma))
print(f"least squares RMSE {rmse:.4f} m, CRLB {bound:.4f} m, ratio {rmse / bound:.2f}")
assert rmse >= 0.95 * bound

try:
    avtflock.multilaterate(np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), np.ones(3))
except avtflock.DegenerateGeometryError as exc:
    print("collinear anchors:", exc)

# %% [markdown]
# ## Every estimator on the paper scenario
#
# The registry (`avtflock.ESTIMATOR_KINDS`) lists them in the order of reports: range
# filters (`raw`, `avt`, `mean`, `median`, `kf`) then multilateration, and position-level
# filters (`ekf`, `cooperative`, `pose-ekf`) that also use the robot's odometry. Every
# estimator gets the same noise draws for a seed. Besides the RMSE each run reports two
# bounds: `crlb_rmse_m` (one snapshot: raw cannot beat it, filters can) and
# `posterior_crlb_rmse_m` (all ranges so far plus odometry: no estimator of that
# information beats it; `cooperative` uses more information than it counts).

# %%
short = {
    "simulation.duration": 120.0,
    "simulation.settle_time": 20.0,
    "sensors.gps.lost_at": {"3": 20.0},
}
rows = []
for kind in avtflock.ESTIMATOR_KINDS:
    sc = avtflock.load_scenario("paper", overrides={**short, "estimator.kind": kind})
    m = avtflock.simulate(sc, seed=0).metrics
    rows.append(
        (
            kind,
            m["position_rmse_m"]["3"],
            m["position_rmse_m"]["6"],
            m["crlb_rmse_m"]["3"],
            m["posterior_crlb_rmse_m"]["3"],
        )
    )

print(f"{'estimator':12s} {'RMSE r3':>9s} {'RMSE r6':>9s} {'CRLB r3':>9s} {'post. CRLB r3':>14s}")
for kind, r3, r6, crlb, post in rows:
    print(f"{kind:12s} {r3:9.4f} {r6:9.4f} {crlb:9.4f} {post:14.4f}")
by_kind = {row[0]: row for row in rows}
assert by_kind["avt"][1] < by_kind["raw"][1]  # AVT beats raw ranges
assert by_kind["ekf"][1] < by_kind["avt"][1]  # the EKF uses the odometry too

fig, ax = plt.subplots(figsize=(7, 3.5))
x = np.arange(len(rows))
ax.bar(x - 0.2, [r[1] for r in rows], 0.4, label="RMSE robot 3")
ax.bar(x + 0.2, [r[2] for r in rows], 0.4, label="RMSE robot 6")
ax.plot(x, [r[3] for r in rows], "k_", ms=18, mew=2, label="snapshot CRLB robot 3")
ax.plot(x, [r[4] for r in rows], "r_", ms=18, mew=2, label="posterior CRLB robot 3")
ax.set_xticks(x, [r[0] for r in rows])
ax.set_yscale("log")
ax.set_ylabel("position error [m]")
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig("estimators.png", dpi=100)

# %% [markdown]
# ## `run_compare`: side by side with intervals
#
# `avtflock compare` runs several estimators with the same seeds (hence the same initial
# positions and noise draws), plus a noise sweep, and writes `compare.md`, `compare.csv`
# and two figures. `workers=1` runs everything in this process (with more workers a script
# needs the `if __name__ == "__main__":` guard). A rerun with the same arguments skips
# every finished run.

# %%
res = avtflock.run_compare(
    "paper",
    ["raw", "avt", "ekf"],
    seeds=2,
    out_dir="compare",
    noise_levels=[0.02, 0.1],
    noise_seeds=1,
    timeseries_seeds=1,
    overrides=short,
    workers=1,
)
figures = save_compare_figures(res)
print(res.markdown()[:1200])
print("figures:", [p.name for p in figures])

# %% [markdown]
# Next: [replay real data](04_replay_real_data.md).
