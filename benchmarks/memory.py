"""Peak memory of a large swarm, per robot (issue 12): ``python benchmarks/memory.py``.

For each swarm size N, a fresh process runs ``avtflock.simulate`` of the ``swarm`` scenario
(``--duration`` s, recording every ``simulation.record_dt`` = 1 s, end-of-run metrics on) and
reports its peak resident memory (VmHWM), the memory after the imports, and the recorded
series' bytes. The cost per robot is the slope between the two largest sizes (what one more
robot costs; the interpreter, numba and the compiled code are the intercept), with and without
the recorded series. Prints a Markdown table and writes ``benchmarks/memory.md`` (unless
``--no-write``). Targets (issue 12): < 400 MB at 100 000 robots; < 2 kB per robot plus the
recorded series.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from _common import cores, publish  # benchmarks/ is on sys.path (a script)

WORKER = """
import json, sys, warnings
warnings.simplefilter("ignore")
def mb(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) / 1e3
import avtflock, avtflock.sim._loop
after_import = mb("VmRSS")
n, duration = int(sys.argv[1]), float(sys.argv[2])
sc = avtflock.load_scenario("swarm", {"robots.count": n, "simulation.duration": duration,
                                      "simulation.record_dt": 1.0})
res = avtflock.simulate(sc, seed=0)
series = sum(getattr(res, k).nbytes for k in ("q_true", "theta", "q_belief", "gps", "mode",
                                               "command", "inputs"))
print(json.dumps({"n": n, "import_mb": after_import, "peak_mb": mb("VmHWM"),
                  "series_mb": series / 1e6, "samples": int(res.t.size)}))
"""


def measure(n: int, duration: float) -> dict:
    """One fresh process: peak RSS of a ``simulate()`` of N robots."""
    out = subprocess.run(
        [sys.executable, "-c", WORKER, str(n), str(duration)],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1000,50000,100000")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    sizes = sorted(int(s) for s in args.sizes.split(","))
    started = time.strftime("%Y-%m-%d %H:%M")
    measure(sizes[0], 1.0)  # compiles (or loads) the engine once: not part of the numbers
    rows = []
    for n in sizes:
        r = measure(n, args.duration)
        rows.append(r)
        print(f"N = {n}: peak {r['peak_mb']:.0f} MB", file=sys.stderr, flush=True)
    lines = [
        "| N | peak RSS MB | after imports MB | recorded series MB | samples |",
        "|---:|---:|---:|---:|---:|",
        *(
            f"| {r['n']} | {r['peak_mb']:.0f} | {r['import_mb']:.0f} | {r['series_mb']:.1f} "
            f"| {r['samples']} |"
            for r in rows
        ),
    ]
    a, b = rows[-2], rows[-1]
    per = (b["peak_mb"] - a["peak_mb"]) * 1e6 / (b["n"] - a["n"])
    series = (b["series_mb"] - a["series_mb"]) * 1e6 / (b["n"] - a["n"])
    text = "\n\n".join([
        f"Measured {started} with `python benchmarks/memory.py` on {cores()}: "
        f"`simulate()` of the `swarm` scenario for {args.duration:g} s, recording every 1 s, "
        "end-of-run metrics on, each size in a fresh process (peak = VmHWM, MB = 10⁶ bytes).",
        "\n".join(lines),
        f"Per robot (slope from N = {a['n']} to {b['n']}): {per:.0f} B, of which the recorded "
        f"series {series:.0f} B ({b['samples']} samples); {per - series:.0f} B without them.",
        "Targets (issue 12): peak < 400 MB at 100 000 robots; < 2 000 B per robot plus the "
        "recorded series.",
    ])  # fmt: skip
    publish(text, "memory.md", args.no_write)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
