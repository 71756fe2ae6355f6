"""Run directories are written all or nothing, one writer at a time, never where they must not.

Issue 9, points 2 and 3: a rerun replaces the directory as a whole, Ctrl-C and concurrent runs
leave it intact, default names never overwrite a different run, bad ``--out`` paths and
scenario names are refused in one line before anything is simulated.
"""

from __future__ import annotations

import glob
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from helpers import SRC, invoke, one_error_line, run_cli

from avtflock.cli import _default_run_name
from avtflock.io.staging import (
    OutputDirectoryError,
    RunDirectoryBusyError,
    RunDirectoryWriter,
    run_directory,
    run_directory_lock,
)

SHORT = ["--set", "simulation.duration=4", "--set", "simulation.settle_time=1"]
RUN_FILES = {"metrics.json", "timeseries.npz", "scenario.toml", "report.html"}


def _snapshot(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.iterdir())}


def _siblings(directory: Path) -> list[str]:
    """Hidden leftovers of the writer next to ``directory`` (temp dirs, lock files)."""
    return sorted(p.name for p in directory.parent.glob(f".{directory.name}.*"))


def _no_simulation(monkeypatch):
    """Make any simulation fail loudly: the errors below must come before it."""

    def boom(*args, **kwargs):
        raise AssertionError("simulated although the output was refused")

    monkeypatch.setattr("avtflock.sim.engine.simulate", boom)


def _popen(*args: str, cwd: Path) -> subprocess.Popen:
    """``avtflock ARGS`` in the background, with Ctrl-C (SIGINT) handled as in a terminal."""
    env = {**os.environ, "PYTHONPATH": str(SRC), "COLUMNS": "200"}
    return subprocess.Popen(
        [sys.executable, "-m", "avtflock.cli", *args],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # A shell starts background jobs with SIGINT ignored; Python then never raises
        # KeyboardInterrupt. Restore the default so the child behaves as in a terminal.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _wait_for(pattern: str, proc: subprocess.Popen, timeout: float = 240) -> None:
    end = time.monotonic() + timeout
    while not glob.glob(pattern):
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended ({proc.returncode}) before {pattern}: {out}{err}")
        if time.monotonic() > end:
            proc.kill()
            pytest.fail(f"no {pattern} after {timeout} s")
        time.sleep(0.05)


# ---------------------------------------------------------------- a rerun replaces it all


def test_second_run_replaces_the_first_completely(tmp_path):
    out = tmp_path / "X"
    first = run_cli("run", "paper", "--seed", "1", "--out", str(out), *SHORT, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert (out / "trajectories.png").is_file()
    second = run_cli(
        "run", "paper", "--seed", "2", "--estimator", "raw", "--no-plots", "--out", str(out),
        *SHORT, cwd=tmp_path,
    )  # fmt: skip
    assert second.returncode == 0, second.stderr
    assert {p.name for p in out.iterdir()} == RUN_FILES  # no stale figure of seed 1
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["seed"] == 2 and metrics["estimator"] == "raw"
    assert "trajectories.png" not in (out / "report.html").read_text()
    assert _siblings(out) == []  # no temp dir, no lock file left behind


def test_save_run_replaces_the_directory_as_a_whole(tmp_path, short_paper):
    from avtflock.io.rundir import load_run, save_run
    from avtflock.sim.engine import simulate

    out = tmp_path / "run"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    (out / "old.png").write_bytes(b"png")
    save_run(simulate(short_paper, seed=3), out)
    assert {p.name for p in out.iterdir()} == {"metrics.json", "timeseries.npz", "scenario.toml"}
    assert load_run(out).seed == 3
    assert _siblings(out) == []


# ---------------------------------------------------------------- Ctrl-C


@pytest.mark.parametrize("when", ["simulating", "drawing figures"])
def test_ctrl_c_leaves_the_previous_directory_byte_identical(tmp_path, when):
    out = tmp_path / "X"
    first = run_cli("run", "paper", "--no-plots", "--out", str(out), *SHORT, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    before = _snapshot(out)
    proc = _popen("run", "paper", "--seed", "7", "--out", str(out), cwd=tmp_path)
    # The staging directory appears before the simulation starts; a figure in it means the
    # simulation, metrics.json and timeseries.npz are done and the figures are being drawn.
    staged = str(tmp_path / ".X.tmp-*")
    _wait_for(staged if when == "simulating" else f"{staged}/*.png", proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr
    assert _snapshot(out) == before
    assert _siblings(out) == []


def test_an_exception_inside_run_directory_keeps_the_target(tmp_path):
    out = tmp_path / "X"
    with run_directory(out) as tmp:
        (tmp / "metrics.json").write_text('{"seed": 0}')
    before = _snapshot(out)
    for exc in (KeyboardInterrupt, RuntimeError):
        with pytest.raises(exc), run_directory(out) as tmp:
            (tmp / "metrics.json").write_text('{"seed": 1}')
            (tmp / "new.png").write_bytes(b"x")
            raise exc
        assert _snapshot(out) == before
        assert _siblings(out) == []


def test_leftovers_of_a_dead_writer_are_cleaned_and_a_cut_swap_undone(tmp_path):
    out = tmp_path / "X"
    # A writer killed between "old renamed away" and "new renamed in": X is missing.
    old = tmp_path / ".X.old-999999-abcd"
    old.mkdir()
    (old / "metrics.json").write_text('{"seed": 5}')
    stale = tmp_path / ".X.tmp-999999-ef01"
    stale.mkdir()
    (stale / "half.png").write_bytes(b"x")
    with RunDirectoryWriter(out) as writer:
        assert json.loads((out / "metrics.json").read_text()) == {"seed": 5}  # put back
        assert not old.exists() and not stale.exists()
        (writer.path / "metrics.json").write_text('{"seed": 6}')
    assert json.loads((out / "metrics.json").read_text()) == {"seed": 6}
    assert _siblings(out) == []


# ---------------------------------------------------------------- one writer at a time


def test_a_run_into_a_locked_directory_exits_2_in_one_line(tmp_path):
    out = tmp_path / "X"
    with run_directory(out) as tmp:
        (tmp / "metrics.json").write_text("{}")
    before = _snapshot(out)
    with run_directory_lock(out):  # this process is "the other run"
        p = run_cli("run", "paper", "--out", str(out), cwd=tmp_path)
        assert p.returncode == 2, (p.stdout, p.stderr)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1, p.stderr
        assert f"another avtflock run is writing here (pid {os.getpid()})" in lines[0]
        assert "--out" in lines[0]
        with pytest.raises(RunDirectoryBusyError, match="another avtflock run"):
            RunDirectoryWriter(out).__enter__()
    assert _snapshot(out) == before
    assert _siblings(out) == []


def test_two_concurrent_runs_the_second_refused_the_first_completes(tmp_path):
    out = tmp_path / "X"
    first = _popen("run", "paper", "--out", str(out), cwd=tmp_path)
    _wait_for(str(tmp_path / ".X.tmp-*"), first)
    second = run_cli("run", "paper", "--seed", "1", "--no-plots", "--out", str(out), cwd=tmp_path)
    still_running = first.poll() is None
    stdout, stderr = first.communicate(timeout=600)
    assert still_running, "the first run ended before the second started: test inconclusive"
    assert second.returncode == 2, (second.stdout, second.stderr)
    assert len([ln for ln in second.stderr.splitlines() if ln.strip()]) == 1, second.stderr
    assert f"(pid {first.pid})" in second.stderr
    assert first.returncode == 0, stderr
    assert json.loads((out / "metrics.json").read_text())["seed"] == 0
    assert (out / "trajectories.png").is_file() and (out / "report.html").is_file()
    assert _siblings(out) == []


# ---------------------------------------------------------------- default names


def test_default_name_rule():
    assert _default_run_name("paper", "paper", None, {}) == "paper"
    assert _default_run_name("paper", "paper", "raw", {}) == "paper-raw"
    a = _default_run_name("paper", "paper", None, {"robots.count": 8, "simulation.dt": 0.01})
    b = _default_run_name("paper", "paper", None, {"simulation.dt": 0.01, "robots.count": 8})
    c = _default_run_name("paper", "paper", None, {"robots.count": 9, "simulation.dt": 0.01})
    assert a == b != c and a.startswith("paper-") and len(a) == len("paper-") + 8
    assert _default_run_name("paper", "paper", "ekf", {"robots.count": 8}).startswith("paper-ekf-")
    # A file: its stem, not the name inside; a run directory's scenario.toml: the directory.
    assert _default_run_name("exp/my.toml", "paper", None, {}) == "my"
    assert _default_run_name("results/paper-raw/scenario.toml", "paper", None, {}) == "paper-raw"
    assert _default_run_name("my run!.toml", "paper", None, {}) == "my-run-"
    assert _default_run_name("..toml", "paper", None, {}) == "paper"


def test_default_directories_never_overwrite_a_different_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    short = ["--no-plots", *SHORT]
    results = tmp_path / "results"
    assert invoke("run", "paper", *short).exit_code == 0  # --set given: paper-<hash>
    (hashed,) = [p.name for p in results.iterdir()]
    assert hashed.startswith("paper-") and hashed != "paper"
    paper = results / "paper"
    paper.mkdir()
    (paper / "metrics.json").write_text('{"seed": 0}')
    (paper / "scenario.toml").write_text('name = "paper"\n')
    marker = _snapshot(paper)

    # `run my.toml`: named after the file, not after the name = "paper" inside it.
    shown = invoke("show", "paper", *SHORT)
    assert shown.exit_code == 0
    (tmp_path / "my.toml").write_text(shown.stdout)
    assert 'name = "paper"' in shown.stdout
    res = invoke("run", "my.toml", "--no-plots")
    assert res.exit_code == 0, res.output
    assert "results/my" in res.stdout
    seed0 = _snapshot(results / "my")

    # Another seed: a different run, so my-2 (then my-3); the same seed again: replaced.
    res = invoke("run", "my.toml", "--no-plots", "--seed", "1")
    assert res.exit_code == 0 and "results/my-2" in res.stdout, res.output
    res = invoke("run", "my.toml", "--no-plots", "--seed", "2")
    assert res.exit_code == 0 and "results/my-3" in res.stdout, res.output
    res = invoke("run", "my.toml", "--no-plots", "--seed", "1")
    assert res.exit_code == 0 and "results/my-2" in res.stdout, res.output
    assert json.loads((results / "my-2" / "metrics.json").read_text())["seed"] == 1
    assert _snapshot(results / "my") == seed0
    # A directory there that is not a run at all is skipped, never deleted.
    (results / "my-4").mkdir()
    (results / "my-4" / "notes.txt").write_text("mine")
    res = invoke("run", "my.toml", "--no-plots", "--seed", "4")
    assert res.exit_code == 0 and "results/my-5" in res.stdout, res.output
    assert (results / "my-4" / "notes.txt").read_text() == "mine"

    assert _snapshot(paper) == marker  # neither the --set run nor my.toml touched it
    assert sorted(p.name for p in results.iterdir()) == sorted(
        [hashed, "paper", "my", "my-2", "my-3", "my-4", "my-5"]
    )  # and nothing hidden is left behind


def test_default_directory_busy_with_another_run_is_numbered(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shown = invoke("show", "paper", *SHORT)
    (tmp_path / "my.toml").write_text(shown.stdout)
    (tmp_path / "results").mkdir()
    with run_directory_lock(tmp_path / "results" / "my-raw"):  # another run is writing it
        res = invoke("run", "my.toml", "--estimator", "raw", "--no-plots")
    assert res.exit_code == 0, res.output
    assert "results/my-raw-2" in res.stdout
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["my-raw-2"]


def test_numbered_writer_skips_files_and_other_runs(tmp_path):
    base = tmp_path / "paper"
    base.write_text("a file, not a run")
    with RunDirectoryWriter(base, numbered=('name = "paper"\n', 0)) as writer:
        (writer.path / "scenario.toml").write_text('name = "paper"\n')
        (writer.path / "metrics.json").write_text('{"seed": 0}')
    assert writer.target == tmp_path / "paper-2"
    with RunDirectoryWriter(base, numbered=('name = "paper"\n', 1)) as other:
        pass
    assert other.target == tmp_path / "paper-3"
    with RunDirectoryWriter(base, numbered=('name = "paper"\n', 0)) as same:
        (same.path / "metrics.json").write_text('{"seed": 0}')
    assert same.target == tmp_path / "paper-2"  # this very run: replaced
    assert base.read_text() == "a file, not a run"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper", "paper-2", "paper-3"]


# ---------------------------------------------------------------- bad paths and names


@pytest.mark.parametrize(
    ("out", "needle"),
    [
        ("", "--out '': empty path"),
        (".", "not a directory name of its own"),
        ("..", "not a directory name of its own"),
        ("afile", "--out afile: is a file, not a directory"),
        ("afile/sub", "afile is a file, not a directory"),
        ("userdir", "not an avtflock run directory"),
    ],
)
def test_bad_out_is_refused_before_simulating(out, needle, tmp_path, monkeypatch):
    # Running as root, a read-only directory is still writable: a path under a file stands
    # in for an unwritable one.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("not a directory")
    (tmp_path / "userdir").mkdir()
    (tmp_path / "userdir" / "thesis.tex").write_text("precious")
    _no_simulation(monkeypatch)
    line = one_error_line(invoke("run", "paper", "--out", out))
    assert needle in line
    assert (tmp_path / "afile").read_text() == "not a directory"
    assert (tmp_path / "userdir" / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "userdir"]


def test_out_that_is_the_current_directory_is_refused(tmp_path, monkeypatch):
    run = tmp_path / "run"
    with run_directory(run) as tmp:
        (tmp / "metrics.json").write_text("{}")
    monkeypatch.chdir(run)
    _no_simulation(monkeypatch)
    line = one_error_line(invoke("run", "paper", "--out", str(run)))
    assert "is the current directory" in line


@pytest.mark.parametrize("name", ["", "../../x", "a/b", ".hidden", "x" * 101, "é"])
def test_scenario_name_must_be_a_directory_name(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shown = invoke("show", "paper")
    text = shown.stdout.replace('name = "paper"', json.dumps(name).join(["name = ", ""]), 1)
    (tmp_path / "bad.toml").write_text(text)
    _no_simulation(monkeypatch)
    line = one_error_line(invoke("run", "bad.toml"))
    assert line.startswith("error: name: must be 1 to 100 letters")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_bad_name_refused_by_a_real_run_quickly(tmp_path):
    (tmp_path / "bad.toml").write_text(
        'name = "../../x"\n[reference]\nsegments = [{kind = "point", start = 0.0, '
        "position = [0.0, 0.0]}]\n"
    )
    p = run_cli("run", "bad.toml", cwd=tmp_path)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "name:" in lines[0] and "'../../x'" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_library_refuses_to_replace_an_unrelated_directory(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "data.csv").write_text("1,2")
    with pytest.raises(OutputDirectoryError, match="not an avtflock run directory"):
        with run_directory(user):
            pytest.fail("entered")
    assert (user / "data.csv").read_text() == "1,2"
    assert _siblings(user) == []


@pytest.mark.parametrize("command", ["sweep", "compare"])
@pytest.mark.parametrize(
    ("out", "needle"), [("", "empty path"), ("afile", "is a file"), ("afile/x", "is a file")]
)
def test_sweep_and_compare_check_out(command, out, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    sweep_file = Path(__file__).resolve().parents[1] / "examples" / "noise_sweep.toml"
    first = str(sweep_file) if command == "sweep" else "paper"
    line = one_error_line(invoke(command, first, "--out", out))
    assert line.startswith("error: --out") and needle in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
