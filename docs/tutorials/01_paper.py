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
# # Tutorial 1: the paper's experiment
#
# The seed paper's §5 experiment, from Python: six unicycle robots follow a 4 m circle, pass
# an obstacle twice, robot 6 never has GPS, robot 3 loses it at 600 s, and at 850 s the
# flock goes to (−4, 4). We run it with the paper's estimator (AVT) and without a range
# filter (`raw`), compare the headline metrics, write both run directories (metrics, time
# series, the five figures, the report page) and draw the position error of the two
# GPS-denied robots ourselves from the time series.
#
# The whole 950 s mission is cheap: the compiled engine runs it in about half a second,
# so this tutorial runs the real thing, not a shortened version. What the numbers mean is
# on [The paper's experiment](../paper.md) and in the README's
# [metrics table](../../README.md#what-the-numbers-mean-metricsjson).
#
# Writes, in the current directory: `paper-avt/` and `paper-raw/` (run directories) and
# `paper_error.png`.

# %%
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt
import numpy as np

import avtflock
from avtflock.io.rundir import write_run_files
from avtflock.viz.report import write_report
from avtflock.viz.run_figures import save_figures

# %% [markdown]
# ## Load the scenario and run it
#
# `load_scenario` takes a built-in name (`paper`, `swarm`, ...: `avtflock scenarios`) or a file,
# and optional overrides whose keys are the TOML keys (the same as `avtflock run --set`).
# `simulate` returns a `SimulationResult`: time-major arrays plus `.metrics`. The same seed
# gives bit-identical results.

# %%
scenario = avtflock.load_scenario("paper")
print(scenario.description.splitlines()[0])
print("duration", scenario.simulation.duration, "s, dt", scenario.simulation.dt, "s")

runs = {}
for kind in ("avt", "raw"):
    sc = avtflock.load_scenario("paper", overrides={"estimator.kind": kind})
    runs[kind] = avtflock.simulate(sc, seed=0)
    print(f"{kind}: simulated in {runs[kind].metrics['wall_time_s']:.2f} s")

# %% [markdown]
# ## The headline metrics
#
# `position_rmse_m` is per robot that lacked GPS at some time (robot ids are the paper's,
# 1-based): the RMS of ‖belief − truth‖ over the time it lacked GPS. With AVT the error is
# about a third of the raw pipeline's (the README's seed-0 table: 0.023 m against 0.079 m
# for robot 3).

# %%
keys = [
    "position_rmse_m",
    "max_position_error_m",
    "crlb_rmse_m",
    "min_interrobot_distance_m",
    "min_obstacle_clearance_m",
    "final_goal_error_m",
    "connected_fraction",
    "flock_broken",
]


def show(value):
    if isinstance(value, dict):
        return ", ".join(f"robot {k}: {v:.4f}" for k, v in value.items())
    if isinstance(value, float):
        return f"{value:.4f}"
    return str(value)


for key in keys:
    print(
        f"{key:28s} avt: {show(runs['avt'].metrics[key]):40s} raw: {show(runs['raw'].metrics[key])}"
    )

ratio = {
    r: runs["avt"].metrics["position_rmse_m"][r] / runs["raw"].metrics["position_rmse_m"][r]
    for r in ("3", "6")
}
print("AVT / raw RMSE:", {r: round(v, 2) for r, v in ratio.items()})
assert all(v < 0.6 for v in ratio.values()), ratio  # the paper's claim, seed 0

# %% [markdown]
# ## Write the run directories
#
# `avtflock.save_run(result, DIR)` writes `metrics.json`, `timeseries.npz` and
# `scenario.toml` all or nothing (built in a hidden temporary directory and swapped in).
# To add more files in the same swap, write everything inside `run_directory`, as
# `avtflock run` does with its figures and report. See [Seeing a run](../seeing-a-run.md)
# for what each file holds.

# %%
for kind, result in runs.items():
    with avtflock.run_directory(f"paper-{kind}") as tmp:
        write_run_files(result, tmp)  # what save_run writes
        figures = save_figures(result, tmp)  # trajectories, positions, ranges, distances, error
        write_report(result, tmp)  # report.html: one self-contained page
    print(f"paper-{kind}:", sorted(p.name for p in Path(f"paper-{kind}").iterdir()))

# %% [markdown]
# A run directory reads back into the same result:

# %%
again = avtflock.load_run("paper-avt")
assert np.array_equal(again.q_true, runs["avt"].q_true)
print(again.q_true.shape, "= (samples, robots, xy)")

# %% [markdown]
# ## The position error of the GPS-denied robots
#
# The arrays are time-major: `q_true` and `q_belief` are (T, N, 2), `gps` is (T, N). Robot
# 6 (index 5) never has GPS; robot 3 (index 2) estimates its position from t = 600 s on.
# The dashed line is the snapshot Cramér–Rao bound of raw multilateration for the same
# anchors (`crlb_rmse_m`); a filter that uses earlier readings can go below it — see
# [Estimators and the bounds](../estimators.md).

# %%
fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
for ax, robot in zip(axes, (3, 6), strict=True):
    i = robot - 1
    for kind, style in (("raw", "tab:orange"), ("avt", "tab:blue")):
        res = runs[kind]
        err = np.linalg.norm(res.q_belief[:, i] - res.q_true[:, i], axis=1)
        err[res.gps[:, i]] = np.nan  # no error while it has GPS
        ax.plot(
            res.t,
            err,
            color=style,
            lw=0.7,
            label=f"{kind} (RMSE {res.metrics['position_rmse_m'][str(robot)]:.3f} m)",
        )
    ax.axhline(
        runs["avt"].metrics["crlb_rmse_m"][str(robot)],
        color="k",
        ls="--",
        lw=0.8,
        label="CRLB (snapshot, RMS)",
    )
    ax.set_ylabel(f"robot {robot} error [m]")
    ax.legend(loc="upper left", fontsize=8)
axes[-1].set_xlabel("t [s]")
fig.suptitle("paper, seed 0: position error while GPS-denied")
fig.tight_layout()
fig.savefig("paper_error.png", dpi=100)
print("wrote paper_error.png")

# %% [markdown]
# ## From the command line
#
# The same experiment is one command (`make run` does exactly this, into `results/paper/`):
#
# ```sh
# avtflock run paper                    # AVT, seed 0
# avtflock run paper --estimator raw    # results/paper-raw
# ```
#
# Next: [change the scenario](02_change_a_scenario.md).
