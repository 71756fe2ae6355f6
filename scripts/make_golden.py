"""Regenerate the golden results that ``tests/test_golden.py`` holds the simulator to.

    python scripts/make_golden.py                 # all cases → tests/golden/results.json
    python scripts/make_golden.py --check         # compare with the file, write nothing
    python scripts/make_golden.py --missing       # add cases the file lacks (a new estimator)
    python scripts/make_golden.py --only swarm    # just the cases whose id contains "swarm"

When to run it
--------------
Only when a change of simulation results is *intended*, and then say so in the commit message
(what changed and why, e.g. "golden regenerated: the EKF now uses the exact Jacobian"). A
refactoring must leave the file untouched: run ``--check`` (or the test) instead. ``--missing``
adds the cases of a newly added estimator without touching the others; ``--only`` rewrites
just the matching cases. Review ``git diff tests/golden/results.json`` before committing.

What is in the file
-------------------
Every estimator (``avtflock.sim.scenario.ESTIMATOR_KINDS``) on ``paper`` seeds 0–4,
``paper-table1`` seed 0 and ``swarm`` cut to 200 robots and 20 s (overrides in
``tests/golden_cases.py``). Per run: the metrics without timing fields, and per time-series
array a sha256 of its bytes plus checksums that let the test tell "bits differ by rounding"
(another CPU, a reordered sum: within 1e-12, passes with a warning) from "really different".
The format and the comparison rules are in ``tests/golden_cases.py``.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import numba  # noqa: E402
import numpy as np  # noqa: E402
from golden_cases import (  # noqa: E402
    ATOL,
    RTOL,
    Case,
    all_cases,
    compare_metrics,
    compare_series,
    record,
    run,
)

import avtflock  # noqa: E402

GOLDEN = ROOT / "tests" / "golden" / "results.json"
FORMAT = 1


def _git_head() -> str:
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT,
                             capture_output=True, text=True, check=True)  # fmt: skip
        return out.stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _header() -> dict:
    return {
        "format": FORMAT,
        "about": "Golden results for tests/test_golden.py; regenerate only with "
        "scripts/make_golden.py when a result change is intended (say so in the commit).",
        "rtol": RTOL,
        "atol": ATOL,
        "generated_with": {
            "avtflock": avtflock.__version__,
            "git": _git_head(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "machine": platform.machine(),
        },
    }


def _dump(data: dict, path: Path) -> None:
    """Indented JSON, but each array's fingerprint on one line (a small, reviewable diff)."""
    compact: dict[str, str] = {}
    cases = []
    for case in data["cases"]:
        series = {}
        for name, fp in case["series"].items():
            token = f"@@{len(compact)}@@"
            compact[f'"{token}"'] = json.dumps(fp, allow_nan=True)
            series[name] = token
        cases.append({**case, "series": series})
    text = json.dumps({**data, "cases": cases}, indent=1, allow_nan=True) + "\n"
    text = re.sub(r'"@@\d+@@"', lambda m: compact[m.group(0)], text)
    canonical = lambda d: json.dumps(d, sort_keys=True, allow_nan=True)  # noqa: E731
    assert canonical(json.loads(text)) == canonical(data), "compact layout lost something"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=GOLDEN, help="file to write or check")
    ap.add_argument("--check", action="store_true", help="compare with --out, write nothing")
    ap.add_argument("--only", default="", help="only the cases whose id contains this")
    ap.add_argument("--missing", action="store_true", help="only cases the file lacks")
    args = ap.parse_args(argv)

    existing: dict[str, dict] = {}
    if args.out.exists():
        existing = {c["id"]: c for c in json.loads(args.out.read_text())["cases"]}
    if args.check:
        if not existing:
            sys.exit(f"{args.out}: no golden file to check against")
        cases = [Case.from_json(c) for c in existing.values()]
    else:
        cases = all_cases()
    cases = [c for c in cases if args.only in c.id]
    if args.missing:
        cases = [c for c in cases if c.id not in existing]

    t_start = time.perf_counter()
    new: dict[str, dict] = {}
    n_bad = 0
    for i, case in enumerate(cases, 1):
        r = run(case.scenario, case.overrides, case.seed)
        new[case.id] = record(case, r)
        status = ""
        if args.check:
            g = existing[case.id]
            problems = compare_metrics(g["metrics"], r.golden_metrics)
            off_bits, series_problems = compare_series(g["series"], r.series)
            problems += series_problems
            n_bad += bool(problems)
            status = (
                "DIFFERENT: " + "; ".join(problems) if problems
                else f"bits differ, within {RTOL:g}: {', '.join(off_bits)}" if off_bits
                else "identical"
            )  # fmt: skip
        print(f"[{i}/{len(cases)}] {case.id:32s} {r.seconds:6.2f} s  {status}", flush=True)
    total = time.perf_counter() - t_start
    print(f"{len(cases)} runs in {total:.1f} s")

    if args.check:
        print(f"{n_bad} of {len(cases)} cases different" if n_bad else "all cases as golden")
        return 1 if n_bad else 0

    # A full run replaces the file; --only / --missing keep the records not rerun. The file
    # stays in all_cases() order (records of cases no longer listed go last).
    merged = {**existing, **new} if (args.only or args.missing) else new
    order = [c.id for c in all_cases()]
    cases_out = [merged[i] for i in order if i in merged]
    cases_out += [merged[i] for i in merged if i not in set(order)]  # stale: listed last
    _dump({**_header(), "cases": cases_out}, args.out)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KiB, {len(cases_out)} cases)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
