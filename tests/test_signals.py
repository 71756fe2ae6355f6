"""Ctrl-C held over the steps that must not be cut (avtflock._signals)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading

import pytest

from avtflock._signals import signals_deferred


def _as_in_a_terminal() -> None:
    """A shell starts background jobs (CI) with SIGINT ignored; Python then never raises
    KeyboardInterrupt. Restore the default so the child behaves as in a terminal."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(autouse=True)
def ctrl_c_raises():
    """In this process too: Ctrl-C raises KeyboardInterrupt during each test."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_a_signal_inside_the_block_is_delivered_after_it() -> None:
    reached_end = False
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):  # many bytecode boundaries: the handler would have run here
                pass
            reached_end = True
    assert reached_end


def test_a_signal_sent_from_another_thread_is_held_too() -> None:
    reached_end = False
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            t = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGINT))
            t.start()
            t.join()
            reached_end = True
    assert reached_end


def test_an_ignored_signal_stays_ignored() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with signals_deferred():
        os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_handlers_are_restored_and_nothing_pending_means_nothing_raised() -> None:
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with signals_deferred():
        pass
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_ctrl_c_during_a_numba_compile_waits_for_the_compile(tmp_path) -> None:
    """A SIGINT while numba compiles a kernel (any kernel, not only the step loop) arrives
    after the compile: the function is usable afterwards and llvmlite prints nothing."""
    script = textwrap.dedent(
        """
        import os, signal
        import avtflock._jit  # installs the compile guard
        from numba import njit
        from numba.core import event

        class CtrlC(event.Listener):  # Ctrl-C exactly while numba compiles (deterministic)
            def on_start(self, e):
                os.kill(os.getpid(), signal.SIGINT)

            def on_end(self, e):
                pass

        event.register("numba:compile", CtrlC())

        def body(x):
            s = 0.0
            for i in range(x):
                s += (i % 7) * 0.5 + (i % 3) * 0.25 - (i % 5)
            return s

        f = njit(body)
        try:
            f(10)
            print("no interrupt")
        except KeyboardInterrupt:
            print("interrupted after compile; overloads:", len(f.overloads))
        print("result", f(10))
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300,
        env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, preexec_fn=_as_in_a_terminal,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "interrupted after compile; overloads: 1" in out.stdout, out.stdout
    assert "Traceback" not in out.stderr and "Exception ignored" not in out.stderr, out.stderr


def test_ctrl_c_while_the_cli_starts_is_one_line_and_130(tmp_path) -> None:
    """Ctrl-C while numpy, numba and typer are still loading: one line, exit code 130."""
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "avtflock.cli", "run", "paper", "--out", str(tmp_path / "x")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        preexec_fn=_as_in_a_terminal,
    )  # fmt: skip
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted (Ctrl-C)" in stderr, stderr
    assert not (tmp_path / "x").exists()
