"""Where a large swarm's step goes, sampled (issue 12): ``python benchmarks/perf_profile.py``.

Runs the ``swarm`` scenario (one thread, cell lists, metrics off, recording only the first and
last sample) in a child process, samples it with ``perf record`` while it steps, and names each
sample's function: libraries through perf, numba's compiled kernels (which perf cannot name)
through ``gdb``'s ``info symbol`` on the still-running child. Kernels are grouped into the parts
of a step (neighbour search, ranging, range filters, multilateration, flocking law, recording,
the loop's own inlined code, libm). Unlike ``benchmarks/profile.py`` (which takes parts away and
times the difference), every share is measured in the same run; numba inlines small kernels
into their callers, so a share is that of the named kernel and what it inlined.

Needs ``perf`` and ``gdb`` and the right to attach to a child (root, or
``kernel.perf_event_paranoid`` ≤ 1 and ``ptrace_scope`` 0); says so and exits 2 without them.
Prints a Markdown table and writes it into ``benchmarks/results.md`` between
``<!-- profile -->`` markers (unless ``--no-write``; ``benchmarks/run.py`` keeps that section).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

from _common import cores, splice  # benchmarks/ is on sys.path (a script)

HERE = Path(__file__).resolve().parent
BEGIN, END = "<!-- profile -->", "<!-- /profile -->"

# kernel (module-qualified name, demangled by gdb or not) → part of the step; first match wins
PARTS = [
    ("neighbour search (cell lists: build, walks, sort)", r"_cells"),
    ("ranging: choosing partners, readings", r"ranging"),
    ("range filters (AVT, channels)", r"(::|\d)(avt|channels|rangefilters)(::|\d)"),
    ("multilateration (eq. (18)-(20))", r"multilateration"),
    ("flocking law: α pairs, commands, obstacles", r"flocking|controllers|obstacles"),
    ("recording samples", r"_recording"),
    ("the loop's own code (GPS, offset points, inputs, motion; inlined)", r"_loop|run_chunk"),
    ("libm: cos, sin, log1p (headings, motion, bump, noise draws)", r"^libm "),
    ("reference counting (numba runtime)", r"NRT_"),
]

CHILD = textwrap.dedent(
    """
    import sys, time, warnings
    import avtflock
    n, steps = int(sys.argv[1]), int(sys.argv[2])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sc = avtflock.load_scenario("swarm", {"robots.count": n, "simulation.threads": 1,
                                              "simulation.record_dt": 1e6})
    sim = avtflock.Simulation(sc, seed=0, metrics=False)
    sim.step(20)  # compiled, channels started
    print("ready", flush=True)
    sys.stdin.readline()
    t0 = time.perf_counter()
    sim.step(steps)
    print("done", (time.perf_counter() - t0) / steps / n * 1e6, flush=True)
    sys.stdin.readline()  # kept alive (its code mapped) until the symbols are read
    """
)


def _part(name: str) -> str:
    for part, pattern in PARTS:
        if re.search(pattern, name):
            return part
    return "other (Python, kernel, libc)"


def _symbols(pid: int, addresses: list[str], tmp: Path) -> dict[str, str]:
    """gdb's name for each address in the live process ``pid`` (numba's JIT code)."""
    cmds = tmp / "gdb.txt"
    cmds.write_text("".join(f"info symbol 0x{a}\n" for a in addresses))
    out = subprocess.run(
        ["gdb", "-p", str(pid), "-batch", "-x", str(cmds)],
        capture_output=True, text=True, timeout=600,
    ).stdout  # fmt: skip
    answers = [line for line in out.splitlines() if " in section " in line or "No symbol" in line]
    names = {}
    for a, line in zip(addresses, answers, strict=False):
        name = line.split(" in section")[0].split("[abi")[0].split(" + ")[0]
        names[a] = re.sub(r"__[0-9a-f]{12}", "", name)
    return names


def profile(n: int, steps: int, frequency: int) -> tuple[float, dict[str, int]]:
    """(µs per robot-step of the sampled run, samples per part)."""
    with tempfile.TemporaryDirectory() as tmp_:
        tmp = Path(tmp_)
        child = subprocess.Popen(
            [sys.executable, "-c", CHILD, str(n), str(steps)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            assert child.stdout.readline().strip() == "ready"
            data = tmp / "perf.data"
            perf = subprocess.Popen(
                ["perf", "record", "-q", "-F", str(frequency), "-o", str(data), "-p",
                 str(child.pid)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            time.sleep(0.5)  # perf attached
            child.stdin.write("go\n")
            child.stdin.flush()
            done = child.stdout.readline().split()
            perf.send_signal(signal.SIGINT)
            perf.wait(timeout=120)
            us = float(done[1])
            script = subprocess.run(
                ["perf", "script", "-i", str(data), "-F", "ip,sym,dso"],
                capture_output=True, text=True, timeout=600,
            ).stdout  # fmt: skip
            leaves = []
            for line in script.splitlines():
                ip, _, rest = line.strip().partition(" ")
                if ip:
                    leaves.append((ip, rest))
            unknown = sorted({ip for ip, rest in leaves if "[unknown]" in rest})
            names = _symbols(child.pid, unknown, tmp)
        finally:
            child.kill()
            child.wait()
    counts: dict[str, int] = collections.Counter()
    for ip, rest in leaves:
        if "[unknown]" in rest:
            counts[_part(names.get(ip, "?"))] += 1
        else:  # "sym (dso)": libm's own functions are the libm part
            lib = "libm " if "libm" in rest else ""
            counts[_part(lib + rest)] += 1
    return us, counts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="10000,100000")
    ap.add_argument("--robot-steps", type=int, default=4_000_000, help="per size")
    ap.add_argument("--frequency", type=int, default=2000, help="samples per second")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    missing = [tool for tool in ("perf", "gdb") if shutil.which(tool) is None]
    if missing:
        print(f"perf_profile: needs {' and '.join(missing)} on PATH", file=sys.stderr)
        return 2
    sizes = [int(s) for s in args.sizes.split(",")]
    started = time.strftime("%Y-%m-%d %H:%M")
    load0 = os.getloadavg()[0]
    runs = {n: profile(n, max(10, args.robot_steps // n), args.frequency) for n in sizes}
    parts = [p for p, _ in PARTS] + ["other (Python, kernel, libc)"]
    lines = [
        "| part of the step | " + " | ".join(f"N = {n}" for n in sizes) + " |",
        "|---|" + "---:|" * len(sizes),
    ]
    for part in parts:
        cells = []
        for n in sizes:
            us, counts = runs[n]
            share = counts.get(part, 0) / max(sum(counts.values()), 1)
            cells.append(f"{100 * share:.1f} % ({share * us:.3f} µs)")
        lines.append(f"| {part} | " + " | ".join(cells) + " |")
    lines.append(
        "| **whole step, µs per robot-step** | "
        + " | ".join(f"**{runs[n][0]:.3f}**" for n in sizes)
        + " |"
    )
    text = "\n".join([
        BEGIN,
        f"Where the step goes (issue 12), sampled with `python benchmarks/perf_profile.py` "
        f"({started}, {cores()}, one thread; 1-minute load average {load0:.2f} → "
        f"{os.getloadavg()[0]:.2f}): `swarm`, metrics off, two recorded samples, "
        f"{args.robot_steps:,} robot-steps per size sampled at {args.frequency} Hz by `perf`, "
        "numba's kernels named by `gdb`. Share of the samples (and of the µs per robot-step); "
        "numba inlines small kernels into their callers, so a part counts what it inlined. "
        "The end-of-run metrics are not in the step: `benchmarks/profile.md` times them per "
        "robot and recorded sample.",
        "",
        *lines,
        END,
    ])  # fmt: skip
    print(text)
    if not args.no_write:
        out = HERE / "results.md"
        out.write_text(splice(out, text + "\n", BEGIN, END))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
