"""Threads (issue 12, ``simulation.threads``, avtflock.sim.threads): the count never changes
a number; "auto" uses one thread below THREADS_FROM robots and in a sweep's workers; a count
the process cannot start is one clear error; waiting threads sleep unless told otherwise."""

from __future__ import annotations

import os
import subprocess
import sys

import numba
import numpy as np
import pytest

import avtflock
from avtflock.experiments._executors import _run_one
from avtflock.io.config import to_toml
from avtflock.sim import threads as _threads
from avtflock.sim.threads import THREADS_FROM, ThreadCountError, pinned, resolve_threads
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


def test_waiting_threads_sleep_unless_the_environment_says_otherwise():
    code = "import avtflock.sim.threads, os; print(os.environ['OMP_WAIT_POLICY'])"
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "PASSIVE"
    env["OMP_WAIT_POLICY"] = "active"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "active"
    assert _threads.max_threads() == MANY
