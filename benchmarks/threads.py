"""Threads on an idle and on a shared machine (issue 12): ``python benchmarks/threads.py``.

For each swarm size N: steps/s of the ``swarm`` scenario on one thread
(``simulation.threads = 1``, the serial build), on every core (``simulation.threads`` = the
cores, the threaded build) and with ``"auto"`` (from THREADS_FROM robots it times both during
the run and runs the faster: avtflock.sim.threads.ThreadChooser; below, one thread); first
on the machine as it is, then with one busy process beside it (a Python loop, started here,
holding a core). Each number is the best of ``--repeat`` interleaved timings (1 2 auto auto
2 1 …) of ``--robot-steps`` robot-steps after two warm-up steps, recording only the first
and last sample, metrics off; "auto" includes its probes of the slower choice. Prints a
Markdown table and writes ``benchmarks/threads.md`` (unless ``--no-write``).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import warnings

import numba
from _common import cores, publish  # benchmarks/ is on sys.path (a script)

import avtflock
from avtflock.sim.threads import THREADS_FROM, resolve_threads

BUSY = "while True: pass"


def rate(n: int, threads: int | str, robot_steps: int) -> tuple[float, str]:
    """Steps/s of an N-robot swarm on ``threads`` threads (or "auto"), and how "auto" shared
    the steps between thread counts ("" for a fixed count)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = avtflock.load_scenario("swarm", {"robots.count": n, "simulation.threads": threads})
        sc = avtflock.load_scenario(
            "swarm",
            {"robots.count": n, "simulation.threads": threads,
             "simulation.record_dt": sc.simulation.duration},
        )  # fmt: skip
    sim = avtflock.Simulation(sc, seed=0, metrics=False)
    sim.step(2)
    steps = max(10, robot_steps // n)
    t0 = time.perf_counter()
    sim.step(steps)
    took = time.perf_counter() - t0
    chooser = sim._chooser
    return steps / took, chooser.summary() if chooser is not None else ""


def measure(sizes: list[int], repeat: int, robot_steps: int) -> list[dict]:
    many = numba.config.NUMBA_NUM_THREADS
    rows = []
    for n in sizes:
        measured = resolve_threads("auto", n) > 1  # below THREADS_FROM, auto is one thread
        order = (1, many, "auto", "auto", many, 1) if measured else (1, many, many, 1)
        got: dict[int | str, list[tuple[float, str]]] = {1: [], many: [], "auto": []}
        for _ in range(repeat):
            for t in order:
                got[t].append(rate(n, t, robot_steps))
        one, all_ = max(got[1])[0], max(got[many])[0]
        auto, split = max(got["auto"]) if measured else (one, "1 thread (below THREADS_FROM)")
        rows.append({"n": n, "one": one, "many": all_, "auto_rate": auto, "split": split})
        print(f"  N={n}: 1 thread {one:.1f}, {many} threads {all_:.1f}, auto {auto:.1f} "
              f"steps/s ({split})", flush=True)  # fmt: skip
    return rows


def _table(title: str, rows: list[dict], many: int) -> str:
    out = [f"**{title}**", "",
           f"| N | 1 thread steps/s | {many} threads steps/s | {many} / 1 | auto steps/s "
           "| auto / 1 | auto's steps |",
           "|---:|---:|---:|---:|---:|---:|---|"]  # fmt: skip
    for r in rows:
        out.append(
            f"| {r['n']} | {r['one']:.1f} | {r['many']:.1f} | {r['many'] / r['one']:.2f}× "
            f"| {r['auto_rate']:.1f} | {r['auto_rate'] / r['one']:.2f}× | {r['split']} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--sizes", default="100,1000,2000,10000,100000", help="comma-separated robot counts"
    )
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--robot-steps", type=int, default=6_000_000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    many = numba.config.NUMBA_NUM_THREADS
    started = time.strftime("%Y-%m-%d %H:%M")
    load0 = os.getloadavg()[0]
    print("as the machine is:", flush=True)
    idle = measure(sizes, args.repeat, args.robot_steps)
    load1 = os.getloadavg()[0]
    print("with one busy process:", flush=True)
    busy = subprocess.Popen([sys.executable, "-c", BUSY])
    try:
        time.sleep(1.0)
        shared = measure(sizes, args.repeat, args.robot_steps)
    finally:
        busy.kill()
        busy.wait()
    text = "\n\n".join([
        f"Measured {started} with `python benchmarks/threads.py` on {cores()} "
        f"(numba {numba.__version__}, threading layer {numba.threading_layer()}, "
        f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY')}, "
        f"GOMP_SPINCOUNT={os.environ.get('GOMP_SPINCOUNT')}); `auto` = one thread below "
        f"{THREADS_FROM} robots, from there measured during the run. 1-minute load average "
        f"{load0:.2f} → {load1:.2f} before the busy process.",
        _table("As the machine was", idle, many),
        _table("With one busy process beside it (a Python loop holding a core)", shared, many),
        "Targets (issue 12): with a busy core, auto ≥ 0.9× one thread at 100, 1 000 and 10 000 "
        "robots; idle, ≥ 1.6× one thread at 10 000 and 100 000.",
    ])  # fmt: skip
    publish(text, "threads.md", args.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
