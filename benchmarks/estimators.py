"""Cost per step of every estimator: ``python benchmarks/estimators.py``.

For each estimator kind: the ``paper`` scenario (6 robots, the full 950 s = 47 500 steps) and
the ``swarm`` scenario at 1 000 robots (``--swarm-steps`` steps, cell lists, all cores), each
timed after a warm-up run (numba compilation / cache load), median of ``--repeat`` runs.
Reported: steps/s and µs per step of the whole ``simulate()`` call (metrics included) and,
for the swarm, µs per robot-step. Prints a Markdown table and writes
``benchmarks/estimators.md`` (unless ``--no-write``).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import avtflock
from avtflock.sim.scenario import ESTIMATOR_KINDS

HERE = Path(__file__).resolve().parent


def _time(scenario, repeat: int) -> float:
    avtflock.simulate(scenario, seed=0)  # warm-up: compile or load the cache
    walls = []
    for seed in range(repeat):
        t0 = time.perf_counter()
        avtflock.simulate(scenario, seed=seed)
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--swarm-steps", type=int, default=500)
    ap.add_argument("--paper-duration", type=float, default=950.0, help="s of the paper run")
    ap.add_argument("--kinds", default=",".join(ESTIMATOR_KINDS))
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", avtflock.ScenarioWarning)
    rows = [
        "| estimator | paper steps/s | paper µs/step | swarm 1 000 steps/s | swarm µs/robot-step |",
        "|---|---|---|---|---|",
    ]
    for kind in args.kinds.split(","):
        paper = avtflock.load_scenario(
            "paper", {"estimator.kind": kind, "simulation.duration": args.paper_duration}
        )
        wall = _time(paper, args.repeat)
        swarm = avtflock.load_scenario(
            "swarm",
            {
                "estimator.kind": kind,
                "simulation.duration": args.swarm_steps * 0.02,
                "simulation.record_dt": args.swarm_steps * 0.02,
            },
        )
        s_wall = _time(swarm, args.repeat)
        row = (
            f"| {kind} | {paper.n_steps / wall:,.0f} | {1e6 * wall / paper.n_steps:.1f} "
            f"| {swarm.n_steps / s_wall:,.0f} "
            f"| {1e6 * s_wall / (swarm.n_steps * swarm.robots.count):.2f} |"
        )
        rows.append(row)
        print(row, flush=True)
    table = "\n".join(rows)
    print(table)
    if not args.no_write:
        (HERE / "estimators.md").write_text(
            "# Cost per step of each estimator\n\n"
            "`python benchmarks/estimators.py` (whole `simulate()` calls, metrics included, "
            "median of "
            f"{args.repeat}; swarm: {args.swarm_steps} steps of 0.02 s).\n\n" + table + "\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
