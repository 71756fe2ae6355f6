"""The Python overhead of stepping a :class:`avtflock.Simulation` one step at a time (issue 14:
≤ 20 µs per step for 6 robots): ``python benchmarks/step_overhead.py``.

For the ``paper`` scenario (6 robots) with ``simulation.record_dt`` = the duration (two
samples: the first and the last) and the end-of-run metrics off, it times

- ``step(1)``: µs per call, ``--calls`` calls in a row;
- ``act(sense_next=True)``: µs per call (the sense/act loop of an environment: each call
  finishes the step and senses the next one);
- ``step(20000)``: µs per step when the same steps are fused into few calls of the compiled
  loop (a step's cost changes along the run: GPS losses, obstacles; the three cover the same
  steps, 1 … ``--calls``);

each as the best of ``--repeats`` repeats (the machine is shared: the minimum is the least
disturbed), and prints the overhead of a call = (µs per call) − (µs per fused step).

It also times the whole ``paper`` run as the scenario defines it (950 s, a sample every
0.1 s) with the end-of-run metrics off, stepped after construction (issue 12: ≥ 300 000
steps/s): construction, the first step and :meth:`~avtflock.Simulation.result` are the fixed
cost of a run, outside the rate, as in ``benchmarks/run.py``'s steps/s.
"""

from __future__ import annotations

import argparse
import time

import avtflock
from avtflock.sim.engine import Simulation

FUSED_STEPS = 20_000


def _scenario(calls: int):
    # one repeat must not reach the end of the run
    steps = calls + 10
    duration = steps * 0.02
    return avtflock.load_scenario(
        "paper", {"simulation.duration": duration, "simulation.record_dt": duration}
    )


def measure(calls: int = FUSED_STEPS, repeats: int = 7) -> dict[str, float]:
    scenario = _scenario(calls)
    assert abs(scenario.simulation.dt - 0.02) < 1e-12, scenario.simulation.dt
    sim = Simulation(scenario, seed=0, metrics=False)

    def per_step_call() -> float:
        sim.reset()
        sim.step(1)  # the first call after reset: not timed
        t0 = time.perf_counter()
        for _ in range(calls):
            sim.step(1)
        return (time.perf_counter() - t0) / calls

    def per_act_call() -> float:
        sim.reset()
        sim.sense()
        t0 = time.perf_counter()
        for _ in range(calls):
            sim.act(sense_next=True)
        return (time.perf_counter() - t0) / calls

    def per_fused_step() -> float:
        sim.reset()
        sim.step(1)
        t0 = time.perf_counter()
        sim.step(calls)
        return (time.perf_counter() - t0) / calls

    per_fused_step()  # warm-up (the loop is compiled or loaded at construction)
    # interleaved repeats, so that a burst of load elsewhere spoils one of each, not all
    times: dict[str, list[float]] = {"step": [], "act": [], "fused": []}
    for _ in range(repeats):
        times["step"].append(per_step_call())
        times["act"].append(per_act_call())
        times["fused"].append(per_fused_step())
    step_call, act_call, fused = (min(times[k]) * 1e6 for k in ("step", "act", "fused"))
    return {
        "robots": scenario.robots.count,
        "step1_us": step_call,
        "act_us": act_call,
        "fused_us": fused,
        "step1_overhead_us": step_call - fused,
        "act_overhead_us": act_call - fused,
    }


def paper_rate(repeats: int = 5) -> float:
    """Steps/s of the whole ``paper`` run (its own recording, metrics off): best of
    ``repeats``, steps 1 … n_steps in one ``step()`` call after the first."""
    scenario = avtflock.load_scenario("paper")
    sim = Simulation(scenario, seed=0, metrics=False)
    best = float("inf")
    for _ in range(repeats):
        sim.reset()
        sim.step(1)
        t0 = time.perf_counter()
        sim.step(sim.n_steps - 1)
        best = min(best, time.perf_counter() - t0)
    return (sim.n_steps - 1) / best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--calls", type=int, default=FUSED_STEPS, help="calls (and fused steps) per repeat"
    )
    parser.add_argument("--repeats", type=int, default=7, help="repeats, the best kept (≥ 5)")
    args = parser.parse_args(argv)
    r = measure(args.calls, args.repeats)
    print(f"paper, {r['robots']} robots, best of {args.repeats} x {args.calls} calls")
    print(f"  step(1)                 {r['step1_us']:8.2f} µs per call")
    print(f"  act(sense_next=True)    {r['act_us']:8.2f} µs per call")
    print(f"  step({args.calls})            {r['fused_us']:8.2f} µs per step")
    print(f"  overhead step(1)        {r['step1_overhead_us']:8.2f} µs per step (target ≤ 20)")
    print(f"  overhead act            {r['act_overhead_us']:8.2f} µs per step (target ≤ 20)")
    rate = paper_rate(args.repeats)
    print(f"paper, whole run (its recording every 0.1 s), metrics off: {rate:,.0f} steps/s "
          f"(target ≥ 300,000; best of {args.repeats})")  # fmt: skip


if __name__ == "__main__":
    main()
