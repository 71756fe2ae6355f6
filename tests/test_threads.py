"""Threads (issue 12, ``simulation.threads``, avtflock.sim.threads): the count never changes
a number; "auto" uses one thread below THREADS_FROM robots and in a sweep's workers; a count
the process cannot start is one clear error; waiting threads sleep unless told otherwise."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import avtflock
from avtflock.experiments._executors import _run_one
from avtflock.io.config import to_toml
from avtflock.sim import threads as _threads
from avtflock.sim.threads import (
    THREADS_FROM,
    ThreadChooser,
    ThreadCountError,
    pinned,
    resolve_threads,
)
from tests.helpers import invoke, run_cli

MANY = numba.config.NUMBA_NUM_THREADS
needs_two = pytest.mark.skipif(MANY < 2, reason="one core: nothing to compare")


@needs_two
@pytest.mark.parametrize("safety", [False, True])
def test_bit_identical_whatever_the_thread_count(safety):
    """The serial build (1 thread) and the threaded one (every core) give the same bits, cell
    lists, slots and the safety filter included."""
    over = {"robots.count": 300, "simulation.duration": 4.0, "safety.enabled": safety}
    runs = {}
    for threads in (1, MANY):
        sc = avtflock.load_scenario("swarm", {**over, "simulation.threads": threads})
        runs[threads] = avtflock.simulate(sc, seed=7)
        assert runs[threads].metrics["threads"] == threads
    for key, arr in runs[1].series().items():
        np.testing.assert_array_equal(arr, runs[MANY].series()[key], err_msg=key)
    assert (
        runs[1].metrics["min_interrobot_distance_run_m"]
        == runs[MANY].metrics["min_interrobot_distance_run_m"]
    )


@pytest.mark.parametrize("room", [1, 4])
def test_neighbour_lists_that_outgrow_their_room_change_nothing(monkeypatch, room):
    """Cell-mode neighbour lists are filled in one walk per robot, each block of robots in its
    share of ``nbr_idx``; a list past its share is walked again at its place (and the array
    grown). Starting with room for 1 or 4 neighbours a robot (the swarm has ≈ 6) takes that
    path at the first step: the same bits as the default room, on one thread and on all."""
    from avtflock.sim import _state

    over = {"robots.count": 300, "simulation.duration": 1.0}
    ref = avtflock.simulate(avtflock.load_scenario("swarm", over), seed=3).series()
    monkeypatch.setattr(_state, "CELL_NEIGHBOURS", room)
    for threads in sorted({1, MANY}):
        sc = avtflock.load_scenario("swarm", {**over, "simulation.threads": threads})
        got = avtflock.simulate(sc, seed=3).series()
        for key, arr in ref.items():
            np.testing.assert_array_equal(arr, got[key], err_msg=f"{key}, {threads} threads")


def test_auto_uses_one_thread_below_the_crossover():
    assert resolve_threads("auto", 6) == 1
    assert resolve_threads("auto", THREADS_FROM - 1) == 1
    assert resolve_threads("auto", THREADS_FROM) == numba.get_num_threads()
    assert resolve_threads(1, 100_000) == 1
    r = avtflock.simulate(avtflock.load_scenario("paper", {"simulation.duration": 0.2}))
    assert r.metrics["threads"] == 1


def test_pinned_makes_auto_one_thread_and_restores():
    before = numba.get_num_threads()
    with pinned(1):
        assert resolve_threads("auto", 10 * THREADS_FROM) == 1
    assert numba.get_num_threads() == before


@needs_two
def test_sweep_workers_run_auto_on_one_thread():
    """A pool's or Dask's worker (``pin``) runs "auto" on one thread; in-process, as usual."""
    sc = avtflock.load_scenario("swarm", {"robots.count": THREADS_FROM, "simulation.duration": 0.1})
    text = to_toml(sc)
    assert _run_one(text, 0, True)["threads"] == 1
    assert _run_one(text, 0)["threads"] == numba.get_num_threads()


def test_too_many_threads_is_one_clear_error():
    sc = avtflock.load_scenario("paper", {"simulation.threads": MANY + 1})
    with pytest.raises(ThreadCountError, match=rf"simulation.threads: at most {MANY} here"):
        avtflock.Simulation(sc)
    with pytest.raises(avtflock.ScenarioError, match="simulation.threads"):
        avtflock.load_scenario("paper", {"simulation.threads": 0})


def test_cli_threads_option(tmp_path):
    """``--threads``: a count the process cannot start, or not a count, is one line, exit 2,
    and no run directory."""
    res = run_cli("run", "paper", "--threads", str(MANY + 1), "--out", str(tmp_path / "r"))
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().splitlines() == [
        f"error: simulation.threads: at most {MANY} here (the threads numba may start: "
        f"NUMBA_NUM_THREADS or the cores), got {MANY + 1}"
    ]
    assert not (tmp_path / "r").exists()
    res = invoke("run", "paper", "--threads", "two", "--out", str(tmp_path / "r"))
    assert res.exit_code == 2 and "simulation.threads" in res.output


def test_waiting_threads_spin_briefly_unless_the_environment_says_otherwise():
    code = (
        "import avtflock.sim.threads, os; "
        "print(os.environ['OMP_WAIT_POLICY'], os.environ.get('GOMP_SPINCOUNT'))"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}

    def policy(**extra: str) -> str:
        out = subprocess.run([sys.executable, "-c", code], env={**env, **extra},
                             capture_output=True, text=True)  # fmt: skip
        return out.stdout.strip()

    assert policy() == f"PASSIVE {_threads.SPIN_COUNT}"
    assert policy(OMP_WAIT_POLICY="active") == "active None"
    assert policy(OMP_WAIT_POLICY="PASSIVE") == "PASSIVE None"  # asked for: no spinning
    assert policy(GOMP_SPINCOUNT="0") == "PASSIVE 0"
    assert _threads.max_threads() == MANY


class _Clock:
    """A clock the test moves: ``run(threads, steps)`` advances it by the steps' cost."""

    def __init__(self, step_seconds: dict[int, float]) -> None:
        self.t = 0.0
        self.step_seconds = step_seconds

    def __call__(self) -> float:
        return self.t

    def run(self, chooser: ThreadChooser, max_steps: int = 1024) -> tuple[int, int]:
        n_threads, steps = chooser.next_call(max_steps)
        seconds = steps * self.step_seconds[n_threads]
        self.t += seconds
        chooser.record(n_threads, steps, seconds)
        return n_threads, steps


def _run_for(clock: _Clock, chooser: ThreadChooser, seconds: float) -> None:
    end = clock.t + seconds
    while clock.t < end:
        clock.run(chooser)


def test_the_chooser_keeps_two_threads_where_they_pay_and_probes_less_and_less():
    clock = _Clock({2: 0.005, 1: 0.009})  # two threads 1.8x
    chooser = ThreadChooser(2, clock=clock)
    _run_for(clock, chooser, 60.0)
    assert chooser.current == 2 and chooser.switches == 0
    on_one = chooser.steps_on[1] / sum(chooser.steps_on.values())
    assert 0 < on_one < 0.01  # probes: 0.05 s after epochs of 0.05, 1, 2, 4, 8, 16, 16 … s
    assert chooser.most_used() == 2
    assert re.fullmatch(r"2 threads 99\.\d %, 1 thread 0\.\d % \(0 switches\)", chooser.summary())


@given(slower=st.floats(1.1, 10.0), step=st.floats(1e-4, 0.05), many=st.integers(2, 8))
@settings(max_examples=50, deadline=None)
def test_the_chooser_moves_to_one_thread_when_another_process_holds_a_core(slower, step, many):
    clock = _Clock({many: step * slower, 1: step})
    chooser = ThreadChooser(many, clock=clock)
    _run_for(clock, chooser, 60.0)
    assert chooser.current == 1 and chooser.switches == 1
    # the time lost against one thread all along: the first epoch, then the probes
    lost = chooser.steps_on[many] * step * (slower - 1)
    assert lost <= 0.5 * slower + 0.05 * 10 * (slower - 1) + 10 * step * slower


def test_the_chooser_follows_the_load_when_it_changes():
    clock = _Clock({2: 0.005, 1: 0.009})
    chooser = ThreadChooser(2, clock=clock)
    _run_for(clock, chooser, 30.0)
    assert chooser.current == 2
    clock.step_seconds = {2: 0.02, 1: 0.01}  # another process starts: two threads 0.5x
    _run_for(clock, chooser, 16.0 + 1024 * 0.02 + 1.0)  # an epoch, a call running over, a probe
    assert chooser.current == 1
    clock.step_seconds = {2: 0.005, 1: 0.009}  # it ends
    _run_for(clock, chooser, 16.0 + 1024 * 0.01 + 1.0)  # the same bound
    assert chooser.current == 2 and chooser.switches == 2


@pytest.mark.parametrize("one_step", [0.1, 2.0])  # 100 000 robots; a million and more
def test_probes_that_are_one_long_step_stay_a_small_share_of_the_time(one_step):
    clock = _Clock({2: 0.6 * one_step, 1: one_step})
    chooser = ThreadChooser(2, clock=clock)
    clock.run(chooser)  # the first call
    start, on_one = clock.t, chooser.steps_on[1]
    _run_for(clock, chooser, 600.0)
    probes = (chooser.steps_on[1] - on_one) * one_step
    assert chooser.current == 2 and probes <= 0.05 * (clock.t - start) + one_step


def test_the_chooser_does_not_flap_between_two_about_equal():
    clock = _Clock({2: 0.0100, 1: 0.0099})  # one thread 1 % faster: within the 3 % margin
    chooser = ThreadChooser(2, clock=clock)
    _run_for(clock, chooser, 60.0)
    assert chooser.switches == 0


def test_a_call_that_compiled_does_not_count():
    clock = _Clock({2: 0.005, 1: 0.009})
    chooser = ThreadChooser(2, clock=clock)
    _run_for(clock, chooser, 1.0)
    n_threads, steps = chooser.next_call(1024)
    assert n_threads == 1  # the probe, which (say) loaded the serial build: 3 s
    clock.t += 3.0
    chooser.record(1, steps, 3.0, measured=False)
    assert chooser.next_call(1024)[0] == 1  # probed again, not judged by the load
    with pytest.raises(ValueError, match="many: a choice needs at least 2 threads"):
        ThreadChooser(1)


class _Alternating:
    """A stand-in chooser that switches the thread count at every call of a few steps."""

    def __init__(self, many: int) -> None:
        self.current, self.many, self.calls = many, many, []

    def next_call(self, max_steps: int) -> tuple[int, int]:
        self.current = 1 if self.current == self.many else self.many
        return self.current, min(max_steps, 3)

    def record(self, n_threads, steps, seconds, measured=True) -> None:
        self.calls.append((n_threads, steps, measured))

    def most_used(self) -> int:
        return self.many

    def summary(self) -> str:
        return "alternating"


@needs_two
def test_switching_threads_between_calls_changes_no_bit():
    """The engine may change the thread count (and build) at any call: the same bits as one
    thread throughout; the calls after each build's first are timed (they went the fast way)."""
    over = {"robots.count": 300, "simulation.duration": 1.0}
    ref = avtflock.simulate(avtflock.load_scenario("swarm", over), seed=5).series()
    sc = avtflock.load_scenario("swarm", {**over, "simulation.threads": MANY})
    sim = avtflock.Simulation(sc, seed=5)
    sim._chooser = chooser = _Alternating(MANY)
    result = sim.run()
    for key, arr in ref.items():
        np.testing.assert_array_equal(arr, result.series()[key], err_msg=key)
    assert {t for t, _, _ in chooser.calls} == {1, MANY}
    assert [m for _, _, m in chooser.calls].count(False) == 1  # the serial build's first call
    assert result.metrics["threads_steps"] == "alternating"


@needs_two
def test_auto_from_the_crossover_measures_and_says_so():
    sc = avtflock.load_scenario("swarm", {"robots.count": THREADS_FROM, "simulation.duration": 0.3})
    r = avtflock.simulate(sc, seed=0, metrics=False)
    assert r.metrics["threads"] in (1, MANY)
    assert re.fullmatch(rf"{MANY} threads [\d.]+ %, 1 thread [\d.]+ % \(\d+ switch(es)?\)",
                        r.metrics["threads_steps"])  # fmt: skip
    fixed = avtflock.load_scenario(
        "swarm", {"robots.count": THREADS_FROM, "simulation.duration": 0.3,
                  "simulation.threads": MANY},
    )  # fmt: skip
    assert "threads_steps" not in avtflock.simulate(fixed, seed=0, metrics=False).metrics


def test_the_cli_help_states_the_crossover_in_use():
    """``--threads``' help writes the crossover out (the CLI does not import numba for it)."""
    res = invoke("run", "--help")
    text = " ".join(res.output.replace("│", " ").split())
    assert f"below {THREADS_FROM:,} robots".replace(",", " ") in text, text
