"""Regenerate the README's result tables: `python scripts/paper_tables.py [--seeds 40]`.

Runs `paper` and `paper-table1` with the AVT and raw estimators on seed 0 (table 1) and over
``--seeds`` seeds (table 2), and prints both as Markdown. Every number in the README's
"Results" section comes from this script.
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

import avtflock
from avtflock.sim.metrics import pair_distances

HEADLINE = [
    ("position_rmse_m.3", "RMSE robot 3 [m]"),
    ("position_rmse_m.6", "RMSE robot 6 [m]"),
    ("max_position_error_m.3", "max err robot 3 [m]"),
    ("min_interrobot_distance_m", "min distance [m]"),
    ("lattice_deviation", "lattice dev."),
    ("min_obstacle_clearance_m", "min clearance [m]"),
    ("final_goal_error_m", "goal error [m]"),
    ("connected_fraction", "connected"),
]


def get(metrics: dict, key: str) -> float:
    head, _, robot = key.partition(".")
    value = metrics[head]
    return value[robot] if robot else value


def run(name: str, estimator: str, seed: int) -> dict:
    return avtflock.simulate(
        avtflock.load_scenario(name, {"estimator.kind": estimator}), seed=seed
    ).metrics


def passes(avt: dict, raw: dict, d: float) -> dict[str, bool]:
    ratio = max(
        avt["position_rmse_m"][k] / raw["position_rmse_m"][k] for k in avt["position_rmse_m"]
    )
    return {
        "no collision (≥ 0.5 d)": avt["min_interrobot_distance_m"] >= 0.5 * d,
        "outside obstacle": avt["min_obstacle_clearance_m"] > 0,
        "goal ≤ 0.2 m": avt["final_goal_error_m"] <= 0.2,
        "RMSE ≤ 0.6 × raw": ratio <= 0.6,
    }


def divergence(n_seeds: int) -> None:
    """How often robot 3's estimate is off by more than d, or a robot ends the run isolated."""
    for est in ("raw", "avt"):
        off = isolated = 0
        worst = []
        for seed in range(n_seeds):
            sc = avtflock.load_scenario("paper", {"estimator.kind": est})
            r = avtflock.simulate(sc, seed=seed)
            end = pair_distances(r.q_true[-1:])[0]
            np.fill_diagonal(end, np.inf)
            isolated += bool(end.min(axis=1).max() > sc.flocking.r)
            err = r.position_error[~r.gps[:, 2], 2]
            off += bool(err.max() > sc.flocking.d)
            worst.append(err.max())
        print(
            f"- {est}: robot 3 error > d in {off}/{n_seeds}, a robot ends > r from all others "
            f"in {isolated}/{n_seeds}, median worst robot-3 error {np.median(worst):.2f} m"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=40)
    parser.add_argument(
        "--divergence", action="store_true", help="only count flock breaks, raw vs AVT"
    )
    args = parser.parse_args()
    if args.divergence:
        divergence(args.seeds)
        return
    runs = {(n, e): run(n, e, 0) for n in ("paper", "paper-table1") for e in ("avt", "raw")}
    print("| scenario | estimator | " + " | ".join(label for _, label in HEADLINE) + " |")
    print("|---|---|" + "---|" * len(HEADLINE))
    for (name, est), m in runs.items():
        cells = " | ".join(f"{get(m, key):.3g}" for key, _ in HEADLINE)
        print(f"| `{name}` | {est} | {cells} |")
    print()
    for name in ("paper", "paper-table1"):
        d = avtflock.load_scenario(name).flocking.d
        counts: dict[str, int] = {}
        ratios = {"3": [], "6": []}
        for seed in range(args.seeds):
            avt, raw = run(name, "avt", seed), run(name, "raw", seed)
            for k, ok in passes(avt, raw, d).items():
                counts[k] = counts.get(k, 0) + ok
            for r in ratios:
                ratios[r].append(avt["position_rmse_m"][r] / raw["position_rmse_m"][r])
        cells = ", ".join(f"{k}: {v}/{args.seeds}" for k, v in counts.items())
        mean = {r: statistics.mean(v) for r, v in ratios.items()}
        worst = {r: max(v) for r, v in ratios.items()}
        print(
            f"- `{name}`, seeds 0–{args.seeds - 1}: {cells}; AVT/raw RMSE ratio mean "
            f"{mean['3']:.2f} (robot 3), {mean['6']:.2f} (robot 6), worst "
            f"{worst['3']:.2f}, {worst['6']:.2f}"
        )


if __name__ == "__main__":
    main()
