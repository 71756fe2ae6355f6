"""Simulation's fast calling path (sim._fastpath.FastPath): after the first call through numba's
dispatcher, the compiled overload is called directly — with the same numbers, only while the
argument types cannot have changed, and never without the JIT."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from avtflock.io.config import load_scenario
from avtflock.sim import _loop
from avtflock.sim.engine import Simulation, simulate


def _short(**extra):
    return load_scenario(
        "paper", {"simulation.duration": 6.0, "simulation.settle_time": 2.0,
                  "sensors.gps.lost_at": {"3": 2.0}, **extra},
    )  # fmt: skip


class _Counting:
    """A stand-in for the loop's dispatcher that counts the calls it is given (and, with
    ``refuse``, raises instead of running them: a new type would compile a new overload)."""

    def __init__(self, dispatcher, refuse: bool = False) -> None:
        self.dispatcher = dispatcher
        self.refuse = refuse
        self.calls: list[tuple] = []

    @property
    def overloads(self):
        return self.dispatcher.overloads

    def __call__(self, *args):
        self.calls.append(args)
        if self.refuse:
            raise _Refused
        return self.dispatcher(*args)


class _Refused(Exception):
    pass


def _watched(sim: Simulation, refuse: bool = False) -> _Counting:
    n = sim._current_threads
    sim._loops[n] = watch = _Counting(sim._loops[n], refuse)
    return watch


def test_fast_path_taken_after_the_first_call_and_equal_to_simulate():
    scenario = _short()
    ref = simulate(scenario, seed=4, metrics=False)
    sim = Simulation(scenario, seed=4, metrics=False)
    assert sim._fast[1].entry is not None  # resolved by reset()
    assert sim._loops == {1: _loop.run_chunk}  # one thread: the serial build only
    watch = _watched(sim)
    while not sim.done:
        sim.step(1)
    assert watch.calls == []  # every step went to the entry point, none to the dispatcher
    got = sim.result()
    for name in ("q_true", "theta", "q_belief", "gps", "mode", "range_measured",
                 "range_filtered", "command", "inputs", "q_ref"):  # fmt: skip
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


def test_the_threaded_build_takes_its_packed_fast_path_and_equals_simulate():
    """A large swarm on two threads runs the parallel build: its own packed wrapper."""
    scenario = load_scenario(
        "swarm", {"robots.count": 120, "simulation.duration": 1.0, "simulation.threads": 2}
    )
    ref = simulate(scenario, seed=2, metrics=False)
    sim = Simulation(scenario, seed=2, metrics=False)
    assert sim._current_threads == 2 and sim._fast[2].entry is not None
    assert sim._loops == {1: _loop.run_chunk, 2: _loop.run_chunk_parallel}
    watch = _watched(sim)
    while not sim.done:
        sim.step(1)
    assert watch.calls == []
    got = sim.result()
    for name in ("q_true", "q_belief", "mode", "command", "inputs"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)


def test_sense_act_through_the_fast_path_equals_simulate():
    scenario = _short(**{"estimator.kind": "ekf"})
    ref = simulate(scenario, seed=1, metrics=False)
    sim = Simulation(scenario, seed=1, metrics=False)
    watch = _watched(sim)
    sim.sense()
    k = 0
    while not sim.done:
        expert = None
        if k % 3 == 0:
            sim.sense()  # (done already unless the last act did not sense the next step)
            expert = sim.command.copy()  # the law's own: the same numbers
        sim.act(expert, sense_next=k % 5 != 4)
        k += 1
    assert watch.calls == []
    np.testing.assert_array_equal(sim.result().q_true, ref.q_true)
    np.testing.assert_array_equal(sim.result().q_belief, ref.q_belief)


def test_a_new_world_of_the_same_types_keeps_the_fast_path():
    sim = Simulation(_short(), seed=0)
    sim.step(3)
    watch = _watched(sim)
    sim._world = sim._world._replace()  # a new object (as when the reference window moves)
    sim.step(2)
    assert watch.calls == []
    assert sim._fast[1].world is sim._world


def test_the_reference_window_moving_keeps_the_fast_path(monkeypatch):
    import avtflock.sim.engine as engine

    scenario = _short()
    ref = simulate(scenario, seed=2, metrics=False)
    sim = Simulation(scenario, seed=2, metrics=False)
    sim._chunk = 16  # the window holds 16 steps: it moves every 16 calls of step(1)
    watch = _watched(sim)
    worlds = set()
    while not sim.done:
        sim.step(1)
        worlds.add(id(sim._world))
    assert len(worlds) > 10 and watch.calls == []
    np.testing.assert_array_equal(sim.result().q_true, ref.q_true)
    assert engine.chunk_steps(6) != 16


@pytest.mark.parametrize(
    "change",
    [
        lambda sim: setattr(
            sim, "_world", sim._world._replace(q_ref=np.asfortranarray(sim._world.q_ref))
        ),  # another layout
        lambda sim: setattr(
            sim, "_world", sim._world._replace(gps_from=sim._world.gps_from.astype(np.float32))
        ),  # another dtype
        lambda sim: setattr(
            sim, "_state", sim._state._replace(pose=sim._state.pose[:, :2])
        ),  # a strided view: another layout
        lambda sim: setattr(
            sim, "_scratch", sim._scratch._replace(mode=sim._scratch.mode.astype(np.int64))
        ),
        lambda sim: setattr(
            sim,
            "_records",
            sim._records._replace(estimator_params=sim._records.estimator_params.reshape(1, 1)),
        ),  # another ndim
        lambda sim: setattr(sim, "_recording", tuple(sim._recording)),  # not the NamedTuple
    ],
    ids=[
        "world-layout",
        "world-dtype",
        "state-layout",
        "scratch-dtype",
        "record-ndim",
        "recording-tuple",
    ],  # fmt: skip
)
def test_a_changed_type_goes_back_to_the_dispatcher(change):
    sim = Simulation(_short(), seed=0)
    sim.step(2)
    watch = _watched(sim, refuse=True)
    change(sim)
    with pytest.raises(_Refused):  # the dispatcher got the call (it would compile a new overload)
        sim.step(1)
    assert len(watch.calls) == 1


def test_a_new_state_of_the_same_types_keeps_the_fast_path():
    sim = Simulation(_short(), seed=0)
    sim.step(2)
    watch = _watched(sim, refuse=True)
    sim._state = sim._state._replace(pose=sim._state.pose.copy())
    sim.step(1)
    assert watch.calls == [] and sim._fast[1].state is sim._state


def test_step_counts_must_be_integers():
    sim = Simulation(_short(), seed=0)
    assert sim.step(np.int64(2)) == 2
    with pytest.raises(TypeError):
        sim.step(1.5)
    assert sim.steps_done == 2


def test_no_fast_path_without_the_jit():
    code = (
        "import avtflock\n"
        "from avtflock.sim.engine import Simulation\n"
        "sc = avtflock.load_scenario('paper', {'simulation.duration': 0.1})\n"
        "sim = Simulation(sc, seed=0, metrics=False)\n"
        "assert sim._fast[1].entry is None, sim._fast\n"
        "sim.step(1); sim.sense(); sim.act(sense_next=True); sim.run()\n"
        "assert sim.done and sim._fast[1].entry is None\n"
        "print('ok')\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=600
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "ok"


def test_step_overhead_benchmark_runs():
    """benchmarks/step_overhead.py, tiny (nothing asserted about the times: a shared machine)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "step_overhead.py"
    spec = importlib.util.spec_from_file_location("step_overhead", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    r = bench.measure(calls=20, repeats=1)
    assert r["robots"] == 6
    assert all(r[k] > 0 for k in ("step1_us", "act_us", "fused_us"))
    assert r["step1_overhead_us"] == r["step1_us"] - r["fused_us"]
