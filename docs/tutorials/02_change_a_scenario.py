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
# # Tutorial 2: change a scenario
#
# A scenario is a TOML file; every parameter is one key, and the same dotted key works in
# the file, in `avtflock run --set`, in a sweep's grid, in `load_scenario(overrides=...)`
# and as an attribute (`scenario.sensors.range.noise_std`). Here we print the `paper`
# scenario, write a modified copy, run it from Python and from the command line, see what a
# bad value gets, and change the range noise to watch the estimation error grow. The keys
# are listed on [Writing a scenario](../scenarios.md).
#
# To stay quick, every run here is shortened to 120 s (`simulation.duration = 120`) and
# robot 3 loses its GPS at 20 s instead of 600 s.
#
# Writes, in the current directory: `my.toml`, `results/my/` (a run directory written by
# the command line) and `noise.png`.

# %%
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import tomli_w

import avtflock
from avtflock.io.config import to_toml

# %% [markdown]
# ## The built-in scenarios and their keys
#
# `avtflock scenarios` lists the built-ins, `avtflock show paper` prints one with every key
# (defaults included). From Python, `builtin_scenarios()` and `to_toml(scenario)`:

# %%
for name, description in avtflock.builtin_scenarios().items():
    print(f"{name:14s} {description[:90]}")

paper = avtflock.load_scenario("paper")
text = to_toml(paper)
print(text[text.index("[sensors.range]") :][:400])

# %% [markdown]
# The scenario object is that tree, frozen: `sensors.range.noise_std` in the file is
# `scenario.sensors.range.noise_std`.

# %%
print(
    "σ =",
    paper.sensors.range.noise_std,
    "m;",
    "robots:",
    paper.robots.count,
    ";",
    "GPS never:",
    paper.sensors.gps.never,
    "; lost at:",
    paper.sensors.gps.lost_at,
)

# %% [markdown]
# ## Write your own scenario file
#
# Take the full TOML, change a few keys and save it. A file may also give only some keys
# (the others take their defaults), but starting from `avtflock show` keeps every value in
# view.

# %%
data = tomllib.loads(text)
data["name"] = "my"
data["simulation"]["duration"] = 120.0
data["sensors"]["gps"]["lost_at"] = {"3": 20.0}
data["sensors"]["range"]["noise_std"] = 0.08
Path("my.toml").write_text(tomli_w.dumps(data), encoding="utf-8")

mine = avtflock.load_scenario("my.toml")
result = avtflock.simulate(mine, seed=0)
print("my.toml:", {k: round(v, 4) for k, v in result.metrics["position_rmse_m"].items()})

# %% [markdown]
# ## The same from the command line
#
# `avtflock run FILE --set KEY=VALUE --out DIR`: the `--set` keys are the TOML keys, and
# `--set` wins over the file. (`sys.executable -m avtflock.cli` is the `avtflock` command of
# this environment.)

# %%
command = (
    "avtflock run my.toml --set estimator.kind=kf --set robots.count=8"
    ' --set "sensors.gps.never=[6, 8]" --out results/my'
)
cmd = [sys.executable, "-m", "avtflock.cli", *shlex.split(command)[1:]]
done = subprocess.run(cmd, capture_output=True, text=True, check=True)
print(done.stdout[-600:])
assert Path("results/my/metrics.json").is_file()
assert Path("results/my/report.html").is_file()

# %% [markdown]
# ## Bad input gets one line naming the key
#
# Every value is validated when the scenario is loaded; the error is a `ScenarioError`
# (the command line prints it as one line and exits with code 2):

# %%
for bad in ({"flocking.h": 1.5}, {"estimator.moving.window": 0}, {"sensors.range.noise_sd": 0.1}):
    try:
        avtflock.load_scenario("paper", overrides=bad)
    except avtflock.ScenarioError as exc:
        print("error:", exc)

bad_cli = subprocess.run(
    [sys.executable, "-m", "avtflock.cli", "run", "--set", "flocking.h=1.5"],
    capture_output=True,
    text=True,
)
print("exit code", bad_cli.returncode, "|", bad_cli.stderr.strip())
assert bad_cli.returncode == 2

# %% [markdown]
# ## One change, several values: the range noise
#
# `overrides` takes the same keys as `--set`. Raising the range noise σ raises the position
# error of the GPS-denied robots; AVT keeps it well below the raw pipeline's at each σ. (A
# grid of values × seeds, run in parallel and resumable, is a sweep: see
# [Sweeps and Dask](../sweeps.md).)

# %%
short = {"simulation.duration": 120.0, "sensors.gps.lost_at": {"3": 20.0}}
sigmas = [0.02, 0.05, 0.1]
rmse = {"avt": [], "raw": []}
for kind in rmse:
    for sigma in sigmas:
        sc = avtflock.load_scenario(
            "paper", overrides={**short, "estimator.kind": kind, "sensors.range.noise_std": sigma}
        )
        rmse[kind].append(avtflock.simulate(sc, seed=0).metrics["position_rmse_all_m"])
    print(kind, [f"{v:.4f}" for v in rmse[kind]])
assert all(a < r for a, r in zip(rmse["avt"], rmse["raw"], strict=True))

fig, ax = plt.subplots(figsize=(5, 3.5))
for kind, values in rmse.items():
    ax.plot(sigmas, values, "o-", label=kind)
ax.set_xlabel("range noise σ [m]")
ax.set_ylabel("pooled position RMSE [m]")
ax.set_title("paper (120 s), seed 0")
ax.legend()
fig.tight_layout()
fig.savefig("noise.png", dpi=100)
print("wrote noise.png")

# %% [markdown]
# Next: [estimators and the bounds](03_estimators.md).
