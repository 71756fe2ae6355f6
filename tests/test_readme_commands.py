"""Every command of the README, as written, in order, in one temporary directory (issue 9).

The commands are parsed from README.md itself, so the README cannot drift from the code:

- each line of a ```sh block that starts with ``avtflock`` runs as is (through bash, so
  ``> my.toml`` redirects as in a terminal), with this checkout's ``avtflock`` console script
  first on PATH; ``make run`` runs the ``run`` recipe of the Makefile (``avtflock run``);
  ``make test``, ``make bench`` and ``pip install`` are skipped (reasons in :data:`SKIPPED`);
  any other command fails the test until it is handled here;
- a plain ``` block of ``$ avtflock ...`` lines, each followed by the output it shows
  (``error: ...``), is a failure on purpose: it must exit with code 2 and print exactly those
  lines on stderr;
- a ```toml block headed ``# examples/FILE.toml`` must agree with that file.

Each command must exit 0 without a traceback, and the files it is said to write must exist:
paths in its comment (``# results/paper/animation.mp4 ...``), its ``--out`` and ``> FILE``,
the directory and files it prints (``Results in DIR: a, b``, ``Wrote PATH``), and the files
the README lists for each kind of command (:data:`README_FILES`, each checked to be named in
the README). Later commands use what earlier ones wrote (``avtflock animate results/paper``
after ``make run``), as a reader following the README would.

The ```python blocks run too, each as a script in an empty directory.

This is the slowest test of the suite: the two swarm runs, a sweep of 60 paper runs (then
resumed three ways), four comparisons (about 1 000 paper runs) and a 950-frame video; it prints
the time of every command (``pytest -s``).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAKEFILE = ROOT / "Makefile"
SRC = ROOT / "src"

# Commands of the README's ```sh blocks that are not run, with the reason.
SKIPPED = {
    "make test": "runs the whole test suite, of which this test is a part",
    "make bench": "the benchmarks (minutes of timing, not a test; tests/test_benchmarks_smoke.py)",
    "pip install": "installs packages (the test environment has them)",
}

# What each kind of command writes into its output directory, as the README lists it (each
# name must appear in README.md between backticks, so that this table follows the README).
README_FILES = {
    "run": ("metrics.json", "timeseries.npz", "scenario.toml", "report.html"),
    "run-figures": (
        "trajectories.png",
        "positions.png",
        "ranges.png",
        "interrobot_distances.png",
        "estimation_error.png",
    ),
    "sweep": ("runs/", "runs.csv", "runs.parquet", "aggregate.csv"),
    "compare": (
        "compare.md",
        "compare.csv",
        "rmse_vs_noise.csv",
        "error_vs_time.png",
        "rmse_vs_noise.png",
        "estimators/",
        "noise/",
    ),
}

COMMAND_TIMEOUT_S = 1200


@dataclass
class Command:
    """One README command: the line as written, what runs, its comment, where it is."""

    written: str
    run: str
    comment: str
    line: int
    expected_stderr: list[str] | None = None  # a failure on purpose: its output lines
    argv: list[str] = field(init=False)

    def __post_init__(self) -> None:
        self.argv = shlex.split(self.run, comments=True)

    @property
    def kind(self) -> str:
        return self.argv[1] if len(self.argv) > 1 else ""

    def option(self, name: str) -> str | None:
        for i, a in enumerate(self.argv):
            if a == name and i + 1 < len(self.argv):
                return self.argv[i + 1]
            if a.startswith(name + "="):
                return a.partition("=")[2]
        return None


def _split_comment(text: str) -> tuple[str, str]:
    """``command  # comment`` → (command, comment), ``#`` inside quotes kept."""
    quote = None
    for i, ch in enumerate(text):
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#" and (i == 0 or text[i - 1].isspace()):
            return text[:i].rstrip(), text[i + 1 :].strip()
    return text.rstrip(), ""


def _fences(text: str) -> list[tuple[str, int, list[str]]]:
    """The fenced code blocks of a Markdown text: (language, first line number, lines)."""
    blocks, lang, start, body = [], None, 0, []
    for no, line in enumerate(text.splitlines(), start=1):
        if line.startswith("```"):
            if lang is None:
                lang, start, body = line[3:].strip(), no + 1, []
            else:
                blocks.append((lang, start, body))
                lang = None
        elif lang is not None:
            body.append(line)
    assert lang is None, f"README.md: a ``` block opened at line {start - 1} is never closed"
    return blocks


def make_recipe(target: str) -> str:
    """The command of a one-line Makefile recipe, ``$(BIN)/`` dropped (``make run`` →
    ``avtflock run``)."""
    lines = MAKEFILE.read_text().splitlines()
    for i, line in enumerate(lines):
        if re.match(rf"{re.escape(target)}\s*:", line):
            recipe = [x.strip() for x in lines[i + 1 :] if x.startswith("\t")][:1]
            assert recipe, f"Makefile: no recipe for {target}"
            return recipe[0].replace("$(BIN)/", "")
    raise AssertionError(f"Makefile: no target {target!r} (README uses `make {target}`)")


def readme_commands() -> tuple[list[Command], list[tuple[str, str]]]:
    """The README's commands in order, and the skipped ones with their reasons."""
    commands: list[Command] = []
    skipped: list[tuple[str, str]] = []
    for lang, start, body in _fences(README.read_text()):
        if lang == "sh":
            for offset, raw in enumerate(body):
                written, comment = _split_comment(raw.strip())
                if not written:
                    continue
                line = start + offset
                reason = next((r for p, r in SKIPPED.items() if written.startswith(p)), None)
                if reason is not None:
                    skipped.append((written, reason))
                elif written == "make run":
                    commands.append(Command(written, make_recipe("run"), comment, line))
                elif written.startswith("avtflock "):
                    commands.append(Command(written, written, comment, line))
                else:
                    raise AssertionError(
                        f"README.md line {line}: {written!r} is neither an avtflock command nor "
                        "a skipped one; teach tests/test_readme_commands.py about it"
                    )
        elif lang == "":
            current: Command | None = None
            for offset, raw in enumerate(body):
                if raw.startswith("$ "):
                    written = raw[2:].strip()
                    assert written.startswith("avtflock "), (start + offset, raw)
                    current = Command(written, written, "", start + offset, expected_stderr=[])
                    commands.append(current)
                elif current is not None and raw.strip():
                    current.expected_stderr.append(raw.strip())
    return commands, skipped


def readme_example_files() -> list[tuple[int, str, dict]]:
    """The ```toml blocks headed ``# examples/FILE.toml``: (line, path, content)."""
    out = []
    for lang, start, body in _fences(README.read_text()):
        if lang == "toml" and body and re.fullmatch(r"#\s*(examples/\S+\.toml)", body[0].strip()):
            path = body[0].strip().lstrip("#").strip()
            out.append((start, path, tomllib.loads("\n".join(body))))
    return out


# ---------------------------------------------------------------- fast checks of the parsing


def test_readme_parses_into_commands():
    commands, skipped = readme_commands()
    runs = [c.run for c in commands]
    assert "avtflock run" in runs  # make run
    assert "avtflock run swarm" in runs
    assert any(c.kind == "sweep" for c in commands) and any(c.kind == "compare" for c in commands)
    assert any(c.expected_stderr for c in commands)
    assert all(c.expected_stderr != [] for c in commands if c.expected_stderr is not None)
    assert {w for w, _ in skipped} >= {"make test"}


def test_readme_names_the_files_this_test_checks():
    text = README.read_text()
    for kind, names in README_FILES.items():
        for name in names:
            assert f"`{name}`" in text or f"`{name.rstrip('/')}" in text, (
                f"README.md no longer names `{name}` ({kind}); update README_FILES"
            )


def test_readme_example_files_match():
    examples = readme_example_files()
    assert examples, "README.md shows no ```toml block of an examples/ file"
    for line, path, shown in examples:
        actual = tomllib.loads((ROOT / path).read_text())
        for key, value in shown.items():
            assert actual.get(key) == value, f"README.md line {line}: {path} {key} differs"


# ---------------------------------------------------------------- running them


def _env(bin_dir: Path) -> dict[str, str]:
    return {
        **os.environ,
        "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(SRC),
        "COLUMNS": "250",  # no wrapping of the "Results in ..." lines
        "MPLBACKEND": "Agg",
    }


def _console_script(tmp: Path) -> Path:
    """A directory holding an ``avtflock`` that runs this checkout's console script: the
    installed one next to the interpreter, else ``python -m avtflock.cli``."""
    script = Path(sys.executable).parent / "avtflock"
    if script.is_file() and os.access(script, os.X_OK):
        return script.parent
    shim = tmp / ".bin"
    shim.mkdir()
    (shim / "avtflock").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m avtflock.cli "$@"\n')
    (shim / "avtflock").chmod(0o755)
    return shim


def _printed_paths(stdout: str) -> list[str]:
    """Paths a command says it wrote (directories end with ``/``): ``Results in DIR: a, b``,
    ``Wrote in DIR: a, b``, ``Wrote PATH: ...`` / ``Wrote PATH (...)``."""
    out: list[str] = []
    for line in stdout.splitlines():
        line = line.strip()
        m = re.match(r"(?:Results in|Wrote in) (.+?): (.+)$", line)
        if m:
            out.append(m[1].rstrip("/") + "/")
            out += [str(Path(m[1]) / name.strip()) for name in m[2].split(",") if name.strip()]
            continue
        m = re.match(r"Wrote (\S+?)(?::| \()", line)
        if m:
            out.append(m[1])
    return out


def _results_dir(cmd: Command, stdout: str, cwd: Path) -> Path | None:
    """The output directory of a run, sweep or compare: the printed one, else its --out."""
    for line in stdout.splitlines():
        m = re.match(r"\s*Results in (.+?): ", line)
        if m:
            return cwd / m[1]
    out = cmd.option("--out")
    return cwd / out if out else None


def _expected_paths(cmd: Command, stdout: str, cwd: Path) -> list[str]:
    """Every path the README or the command's output says this command writes."""
    paths = [m.rstrip(").,") for m in re.findall(r"results/[\w./-]+", cmd.comment)]
    m = re.search(r">\s*(\S+)\s*$", cmd.run)
    if m:
        paths.append(m[1])
    if cmd.kind in ("run", "sweep", "compare") and cmd.option("--out"):
        paths.append(cmd.option("--out") + "/")
    paths += _printed_paths(stdout)
    where = _results_dir(cmd, stdout, cwd)
    names: tuple[str, ...] = ()
    if cmd.kind == "run":
        names = README_FILES["run"]
        if "--no-plots" not in cmd.argv:
            names += README_FILES["run-figures"]
    elif cmd.kind == "sweep":
        names = README_FILES["sweep"]
        sweep_file = tomllib.loads((cwd / cmd.argv[2]).read_text())
        if "--no-plots" not in cmd.argv:
            names += tuple(f"{metric}.png" for metric in sweep_file.get("metrics", []))
    elif cmd.kind == "compare":
        names = README_FILES["compare"]
    if names:
        assert where is not None, "prints no 'Results in DIR' and has no --out"
        paths += [str(where.relative_to(cwd) / n) + ("/" if n.endswith("/") else "") for n in names]
    return list(dict.fromkeys(paths))


def _missing(paths: list[str], cwd: Path) -> list[str]:
    out = []
    for p in paths:
        full = cwd / p
        ok = full.is_dir() if p.endswith("/") else full.is_file() and full.stat().st_size > 0
        if not ok:
            out.append(p)
    return out


def _check(cmd: Command, proc: subprocess.CompletedProcess, cwd: Path) -> list[str]:
    """What is wrong with a finished command (empty: nothing)."""
    problems = []
    if "Traceback" in proc.stderr or "internal error" in proc.stderr:
        problems.append("printed a traceback or an internal error")
    if cmd.expected_stderr is not None:
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
        if proc.returncode != 2:
            problems.append(f"exit code {proc.returncode}, the README shows an error (exit 2)")
        if lines != cmd.expected_stderr:
            problems.append(f"printed {lines}, the README shows {cmd.expected_stderr}")
        return problems
    if proc.returncode != 0:
        problems.append(f"exit code {proc.returncode}")
        return problems
    try:
        missing = _missing(_expected_paths(cmd, proc.stdout, cwd), cwd)
    except AssertionError as exc:
        missing = [str(exc)]
    if missing:
        problems.append(f"did not write {', '.join(missing)}")
    return problems


def readme_python_blocks() -> list[tuple[int, str]]:
    """The ```python blocks of the README: (first line, code)."""
    return [(start, "\n".join(body)) for lang, start, body in _fences(README.read_text())
            if lang == "python"]  # fmt: skip


@pytest.mark.parametrize(("line", "code"), readme_python_blocks(), ids=lambda x: str(x)[:12])
def test_readme_python_block_as_a_script(tmp_path, line, code):
    """Each ```python block of the README, saved as a script and run as a reader would
    (``python snippet.py`` in an empty directory): exit 0, no traceback."""
    script = tmp_path / "snippet.py"
    script.write_text(code + "\n")
    env = _env(Path(sys.executable).parent)
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT_S,
    )
    tail = "\n".join(proc.stderr.strip().splitlines()[-3:])
    assert proc.returncode == 0, f"README.md line {line}: the python block fails:\n{tail}"


def test_every_readme_command_as_written(tmp_path):
    """Run the README's commands in order in one directory; each exits as the README says and
    writes what it says. Prints the time of each command."""
    commands, skipped = readme_commands()
    work = tmp_path / "readme"
    work.mkdir()
    shutil.copytree(ROOT / "examples", work / "examples")
    shutil.copytree(ROOT / "tests" / "data", work / "tests" / "data")  # the real UWB log
    env = _env(_console_script(tmp_path))

    times: list[tuple[float, Command]] = []
    failures: list[str] = []
    for cmd in commands:
        t0 = time.perf_counter()
        proc = subprocess.run(
            ["bash", "-c", cmd.run],
            cwd=work,
            env=env,
            capture_output=True,
            text=True,
            timeout=COMMAND_TIMEOUT_S,
        )
        times.append((time.perf_counter() - t0, cmd))
        for problem in _check(cmd, proc, work):
            tail = "\n    ".join((proc.stderr or proc.stdout).strip().splitlines()[-5:])
            failures.append(f"README.md line {cmd.line}: `{cmd.written}`: {problem}\n    {tail}")

    total = sum(t for t, _ in times)
    report = "\n".join(f"{t:8.1f} s  {c.written}" for t, c in times)
    skips = "\n".join(f"  skipped: {w} ({r})" for w, r in skipped)
    print(f"\nREADME commands ({len(times)}, {total:.0f} s in all):\n{report}\n{skips}")
    assert not failures, "\n".join(failures)
