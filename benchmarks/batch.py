"""Batched stepping (issue 14): ``python benchmarks/batch.py``.

``avtflock.BatchSimulation`` of ``paper`` (6 robots; recording only the first and last
sample, metrics off) for B copies: robot-steps/s when stepping many steps per call
(``step(n)``: Monte Carlo) and when stepping one step per call with commands from outside
(``act(commands, sense_next=True)``: what a learning loop does), best of ``--repeat``.
Reference: VMAS on this machine's CPU, ≈ 128 env-steps/s for one 6-agent environment
(issue 14), i.e. ≈ 770 robot-steps/s. Prints a Markdown table and writes
``benchmarks/batch.md`` (unless ``--no-write``).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numba
import numpy as np
from _common import cores, publish  # benchmarks/ is on sys.path (a script)

import avtflock

VMAS_ROBOT_STEPS = 128 * 6


def measure(b: int, steps: int, act_steps: int, repeat: int) -> tuple[float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = avtflock.load_scenario("paper", {"simulation.record_dt": 950.0})
    fused, per_step = 0.0, 0.0
    for _ in range(repeat):
        batch = avtflock.BatchSimulation(sc, range(b), metrics=False)
        batch.step(2)
        t0 = time.perf_counter()
        batch.step(steps)
        fused = max(fused, steps * b * 6 / (time.perf_counter() - t0))
        u = np.zeros((b, 6, 2))
        batch.sense()
        t0 = time.perf_counter()
        for _ in range(act_steps):
            batch.act(u, sense_next=True)
        per_step = max(per_step, act_steps * b * 6 / (time.perf_counter() - t0))
    return fused, per_step


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batches", default="1,8,64")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--act-steps", type=int, default=300)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    started = time.strftime("%Y-%m-%d %H:%M")
    load0 = os.getloadavg()[0]
    rows = ["| B | step(n): robot-steps/s | act() per step: robot-steps/s | × VMAS |",
            "|---:|---:|---:|---:|"]  # fmt: skip
    for b in (int(x) for x in args.batches.split(",")):
        fused, per_step = measure(b, args.steps, args.act_steps, args.repeat)
        rows.append(f"| {b} | {fused:,.0f} | {per_step:,.0f} | {fused / VMAS_ROBOT_STEPS:,.0f}× |")
        print(rows[-1], flush=True)
    load1 = os.getloadavg()[0]
    text = "\n".join([
        f"Measured {started} with `python benchmarks/batch.py` on {cores()} "
        f"(numba {numba.__version__}, {numba.get_num_threads()} threads); `paper`, N = 6; "
        f"1-minute load average {load0:.2f} → {load1:.2f}.", "", *rows, "",
        "Target (issue 14): ≥ 2 000 000 robot-steps/s at B = 64 (step(n)); VMAS (CPU) "
        f"≈ {VMAS_ROBOT_STEPS} robot-steps/s for one 6-agent environment.",
    ])  # fmt: skip
    publish(text, "batch.md", args.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
