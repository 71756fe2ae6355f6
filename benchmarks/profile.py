"""Where a large swarm's step goes (issue 12): ``python benchmarks/profile.py``.

The compiled loop has no timers inside, so the cost of each part is measured by taking it away:
µs per robot-step of the ``swarm`` scenario (one thread, cell lists, recording only the first
and last sample, metrics off) with every part, then without the GPS-denied robots (no ranging,
range filters or multilateration), with raw ranges instead of the AVT (no range filter),
without obstacles (no β terms), recording a sample every step, and the end-of-run metrics timed
on their own (per robot and recorded sample, on a 2 s run). The differences are the parts'
costs; the rest — GPS fixes, neighbour search on the beliefs (cell lists), the flocking law and
the motion — is what remains without them. The cell-list build (counting sort, serial) is timed
alone on the run's positions. Best of ``--repeat``; each variant changes the robots' paths a
little (the costs are per robot-step averages, not the same trajectory). Prints a Markdown
table and writes ``benchmarks/profile.md`` (unless ``--no-write``).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
from _common import publish  # benchmarks/ is on sys.path (a script)

import avtflock
from avtflock.sim._cells import build_cells

WARM_UP = 20  # steps before timing (the first steps of a run cost more: channels start)

VARIANTS = {
    "full": {},
    "no GPS-denied robots": {"sensors.gps.denied_fraction": 0.0, "sensors.gps.loss_fraction": 0.0},
    "raw ranges (no AVT)": {"estimator.kind": "raw"},
    "no obstacles": {"obstacles.circles": []},
}


def _scenario(n: int, extra: dict) -> avtflock.Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = {"robots.count": n, "simulation.threads": 1, "simulation.record_dt": 200.0}
        return avtflock.load_scenario("swarm", {**base, **extra})


def us_per_robot_step(sc: avtflock.Scenario, steps: int, repeat: int) -> tuple[float, object]:
    best, sim = np.inf, None
    for _ in range(repeat):
        sim = avtflock.Simulation(sc, seed=0, metrics=False)
        sim.step(WARM_UP)
        t0 = time.perf_counter()
        sim.step(steps)
        best = min(best, (time.perf_counter() - t0) / steps / sc.robots.count * 1e6)
    return best, sim


def profile(n: int, steps: int, repeat: int) -> list[tuple[str, float]]:
    full, sim = us_per_robot_step(_scenario(n, {}), steps, repeat)
    rows = [("whole step", full)]
    cost = {name: us_per_robot_step(_scenario(n, over), steps, repeat)[0]
            for name, over in VARIANTS.items() if name != "full"}  # fmt: skip
    ranging = full - cost["no GPS-denied robots"]
    avt = full - cost["raw ranges (no AVT)"]
    rows.append(("ranging, range filters (AVT), multilateration of the GPS-denied", ranging))
    rows.append(("  of which the AVT range filters", avt))
    rows.append(("obstacle terms (4 circles)", full - cost["no obstacles"]))
    # a sample every step, over a run just long enough (the buffers are allocated up front)
    short = min(steps, 70)
    every = _scenario(n, {"simulation.record_dt": 0.02, "simulation.duration": 2.0})
    rec, _ = us_per_robot_step(every, short, repeat)
    full_short, _ = us_per_robot_step(_scenario(n, {"simulation.duration": 2.0}), short, repeat)
    rows.append(("recording a sample every step (swarm default: every 50)", rec - full_short))
    q = np.ascontiguousarray(np.array(sim.pose)[:, :2])
    every_one = np.ones(n, dtype=np.bool_)
    build_cells(q, every_one, 0.6)
    t0 = time.perf_counter()
    for _ in range(20):
        build_cells(q, every_one, 0.6)
    rows.append(("one cell-list build (two per step)", (time.perf_counter() - t0) / 20 / n * 1e6))
    rest = full - ranging - (full - cost["no obstacles"])
    rows.append(("rest: GPS, neighbour lists, flocking law, inputs, motion", rest))
    short = _scenario(n, {"simulation.duration": 2.0, "simulation.record_dt": 0.2,
                          "simulation.settle_time": 1.0})  # fmt: skip
    sim = avtflock.Simulation(short, seed=0)
    sim.step(sim.n_steps)
    samples = sim.n_recorded
    t0 = time.perf_counter()
    sim.result()
    per_sample = (time.perf_counter() - t0) / samples / n * 1e6
    rows.append(("end-of-run metrics, per robot and recorded sample (swarm: one per 50 steps)",
                 per_sample))  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--robot-steps", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    started = time.strftime("%Y-%m-%d %H:%M")
    load0 = os.getloadavg()[0]
    tables = {n: profile(n, max(10, args.robot_steps // n), args.repeat) for n in sizes}
    head = "| part | " + " | ".join(f"N = {n}: µs per robot-step" for n in sizes) + " |"
    lines = [head, "|---|" + "---:|" * len(sizes)]
    for i, (name, _) in enumerate(tables[sizes[0]]):
        lines.append(f"| {name} | " + " | ".join(f"{tables[n][i][1]:.3f}" for n in sizes) + " |")
    text = "\n".join([
        f"Measured {started} with `python benchmarks/profile.py` ({os.cpu_count()} cores, one "
        f"thread; 1-minute load average {load0:.2f} → {os.getloadavg()[0]:.2f}).", "",
        *lines, "",
        "Each line is a difference of two best-of timings whose own spread on this shared "
        "machine is ±10–20 % of the whole step: differences below ≈ 0.5 µs (and negative ones) "
        "are within that noise. What holds from run to run: the rest (neighbour lists on the "
        "beliefs, the flocking law, inputs, motion) is most of the step; the cell-list builds "
        "are negligible; a recorded sample costs ≈ 0.2–0.3 µs per robot-step if taken every "
        "step.",
    ])  # fmt: skip
    publish(text, "profile.md", args.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
