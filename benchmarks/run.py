"""Benchmarks of avtflock.simulate against a dense NumPy baseline: ``python benchmarks/run.py``.

Cases: the ``paper`` scenario (the full 950 s run, recording as in the scenario) and the
``swarm`` scenario at N = 1 000, 10 000 and 100 000 robots (as many steps as fit in about
``--seconds`` s, recording only the first and last sample). Each measurement runs in a fresh
subprocess, so that its peak resident memory (VmHWM) is its own and a runaway allocation is
stopped by an address-space limit instead of the machine's OOM killer:

1. the engine worker loads the scenario, warms up (numba compilation or cache load, first-call
   imports) with a short run of the same case, times a 1-step run (the fixed cost of a call:
   initial placement, GPS events, the fixed part of the end-of-run metrics), then times one
   ``simulate()`` call of n steps. steps/s = (n − 1) / (wall(n) − wall(1)), the stepping loop
   plus the metrics work that grows with the run length; the whole call is reported too;
2. the baseline worker runs :func:`baseline.run_baseline` (dense (N, N) NumPy, see
   ``benchmarks/baseline.py``) for a few warm-up steps, then for as many steps as fit in the
   baseline budget. It is skipped ("—") where its (N, N) arrays would not fit in
   ``--baseline-max-gb``.

3. the safety case (``swarm+safety``, issue 13): the ``swarm`` case at N = 1 000 with
   ``--set safety.enabled=true`` (the CBF safety filter), timed as above and reported beside
   ``swarm`` 1 000 (target: a step costs ≤ 1.5× without the filter). The ratio is measured in
   the same worker: calls with and without the filter alternate (A B B A ..., n/4 steps
   each) so that both see the same load, the median over the rounds; the ratio of the two
   table rows, measured minutes apart, is printed too. The worker then reruns the case
   untimed for ``SAFETY_CHECK_S`` s (the flock crosses the obstacle field; the timed run's
   length depends on the machine's speed), recording every ``SAFETY_RECORD_DT`` s, for the
   true minimum distance between two robots over the run against ``safety.min_distance`` (and the
   closest approach to an obstacle, and how often the filter acted). The dense baseline has
   no safety filter: not run for this case.

4. the end-to-end case (``e2e``) runs the README's large-swarm command as a user would,
   ``avtflock run swarm --set robots.count=N --set simulation.duration=D --out TMP`` with
   figures and report (N = 10 000 for 20 s, and 100 000 for 1 s), in a fresh process: its
   wall time, CPU time and peak RSS (``ru_maxrss`` of that child, from ``os.wait4``) and
   the size of its ``report.html``. An untimed 100-robot run first loads (or, after a
   change, compiles) the engine's numba cache.

The tables are printed as Markdown and written to ``benchmarks/results.md`` (raw numbers in
``benchmarks/results.json``). ``--cases e2e`` alone replaces only the end-to-end section of
those files. ``--quick`` runs tiny step counts (and a 100-robot, 1 s end-to-end run) and writes
nothing unless ``--out`` is given (used by the smoke test).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from _common import section, splice  # benchmarks/ is on sys.path (a script)

HERE = Path(__file__).resolve().parent
RESULT_PREFIX = "BENCH-RESULT "
BUSY = "while True: pass"
"""The busy process of the "busy core" column: a Python loop holding one core."""
PAPER_STEPS = 47_500  # 950 s at dt = 0.02 s
SWARM_SIZES = (1_000, 10_000, 100_000)
TARGETS = {
    "paper_steps_per_s": 50_000.0,
    "paper_speedup": 20.0,
    "swarm_10k_steps_per_s": 100.0,
    "swarm_100k_steps_per_s": 10.0,
    "swarm_100k_peak_mb": 2_000.0,
    "robot_step_growth": 3.0,
    "e2e_10k_wall_s": 60.0,
    "e2e_10k_peak_mb": 1_500.0,
    "e2e_10k_report_mb": 10.0,
}
E2E_RUNS = ((10_000, 20.0), (100_000, 1.0))
"""(robots, duration s) of the end-to-end runs; the first one has the issue-9 targets."""
E2E_QUICK = ((100, 1.0),)
SAFETY_N = 1_000
SAFETY_RECORD_DT = 0.1
"""s: sampling of the safety case's check run (5 steps at dt = 0.02 s; as ``paper``)."""
SAFETY_CHECK_S = 800.0
"""s: length of the safety case's check run: fixed (not the timed run's length, which grows
with the machine's speed), and long enough for the 1 000-robot flock to cross the obstacle
field (the reference reaches x = 16 m at 800 s; the obstacles are at x = 9-13 m). --quick:
the timed run's length."""
SAFETY_COST_RATIO = 1.5
CASES = ("paper", "swarm", "swarm+safety", "e2e")
E2E_BEGIN, E2E_END = "<!-- e2e -->", "<!-- /e2e -->"
PROFILE_MARKERS = ("<!-- profile -->", "<!-- /profile -->")  # benchmarks/perf_profile.py's


# ------------------------------------------------------------------------------- worker side


def _status_kb(key: str) -> float:
    """A ``/proc/self/status`` field in kB (VmHWM, VmRSS); NaN where /proc is missing."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return float(line.split()[1])
    except OSError:
        pass
    if key == "VmHWM":  # ru_maxrss is in kB on Linux
        return float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    return math.nan


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _load(name: str, overrides: dict[str, Any]):
    import avtflock

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # e.g. settle_time >= duration for a short run
        return avtflock.load_scenario(name, overrides)


def _with_steps(spec: dict[str, Any], dt: float, n_steps: int) -> dict[str, Any]:
    over = dict(spec["overrides"])
    duration = n_steps * dt
    over["simulation.duration"] = duration
    if spec.get("record_once"):
        over["simulation.record_dt"] = duration
        over["simulation.settle_time"] = 0.0
    return over


def _timed_simulate(scenario, seed: int) -> dict[str, Any]:
    """One ``simulate()`` call: its wall and CPU time and its ``progress`` callback times."""
    import avtflock

    marks: list[tuple[float, int]] = []

    def progress(step: int, total: int) -> None:
        marks.append((time.perf_counter(), step))

    cpu0 = _cpu_s()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = avtflock.simulate(scenario, seed=seed, progress=progress)
    wall = time.perf_counter() - t0
    cpu = _cpu_s() - cpu0
    n_steps = scenario.n_steps
    out = {
        "n_steps": n_steps,
        "wall_s": wall,
        "whole_call_steps_per_s": n_steps / wall,
        "cpu_over_wall": cpu / wall if wall > 0 else math.nan,
        "backend": result.metrics.get("backend"),
        "neighbours": result.metrics.get("neighbours"),
        "finite": bool(np.all(np.isfinite(result.q_true[-1]))),
        "callbacks": len(marks),
        "callback_steps_per_s": math.nan,
    }
    if len(marks) >= 3 and marks[-1][0] > marks[0][0]:  # cross-check when chunks are small
        out["callback_steps_per_s"] = (marks[-1][1] - marks[0][1]) / (marks[-1][0] - marks[0][0])
    return out


def _engine_job(spec: dict[str, Any]) -> dict[str, Any]:
    """Warm up, measure the fixed cost (a 1-step run), calibrate, then time the case.

    steps/s = (n − 1) / (wall(n) − wall(1)): the per-step cost of the stepping loop, without
    the per-run setup (initial placement, GPS events) and end-of-run metrics, which are
    reported as ``overhead_s`` = wall(1).
    """
    import avtflock  # noqa: F401  (import cost outside the measurements)

    try:
        import avtflock.sim._loop  # noqa: F401  (numba and LLVM, for rss_after_import_mb)
    except ImportError:
        pass
    rss_import = _status_kb("VmRSS") / 1e3
    base = _load(spec["scenario"], spec["overrides"])
    dt = base.simulation.dt if hasattr(base, "simulation") else base.dt  # (older checkouts)
    seed = spec["seed"]

    def run(n_steps: int) -> dict[str, Any]:
        return _timed_simulate(_load(spec["scenario"], _with_steps(spec, dt, n_steps)), seed)

    warm = run(spec["warm_steps"])  # numba compilation / cache load, first-call imports
    overhead = run(1)["wall_s"]
    if spec.get("steps"):
        n_steps = int(spec["steps"])
    else:
        n_cal = spec["warm_steps"]
        cal = run(n_cal)
        while cal["wall_s"] - overhead < spec["budget_s"] / 20 and n_cal < spec["max_steps"]:
            n_cal *= 4
            cal = run(n_cal)
        rate = (n_cal - 1) / max(cal["wall_s"] - overhead, 1e-9)
        n_steps = max(spec["min_steps"], min(spec["max_steps"], int(spec["budget_s"] * rate)))
    runs = sorted(
        (run(n_steps) for _ in range(max(1, spec.get("repeat", 1)))), key=lambda r: r["wall_s"]
    )
    out = runs[len(runs) // 2]  # the median call
    out["repeat_walls_s"] = [r["wall_s"] for r in runs]
    loop = out["wall_s"] - overhead
    out["steps_per_s"] = (n_steps - 1) / loop if loop > 0 else out["whole_call_steps_per_s"]
    out["overhead_s"] = overhead
    out["warmup_wall_s"] = warm["wall_s"]
    out["rss_after_import_mb"] = rss_import
    out["peak_rss_mb"] = _status_kb("VmHWM") / 1e3  # before the check run's recording
    if spec.get("paired_overrides") is not None:
        out["paired"] = _paired_ratio(spec, dt, n_steps, seed, overhead)
    if spec.get("check_record_dt"):
        out["check"] = _safety_check(spec, dt, n_steps, seed)
    return out


def _paired_ratio(
    spec: dict[str, Any], dt: float, n_steps: int, seed: int, overhead: float
) -> dict[str, Any]:
    """The case against ``paired_overrides`` (the same case without the safety filter) in
    this worker, alternating A B B A ... for ``pair_rounds`` rounds of n/4 steps each: the
    ratio of their steps/s per round (loop only, as steps/s), and its median. Calls taken
    side by side share the machine's load, which separate cases (minutes apart) do not."""
    plain = {**spec, "overrides": spec["paired_overrides"]}

    def timed(case: dict[str, Any], n: int) -> dict[str, Any]:
        return _timed_simulate(_load(case["scenario"], _with_steps(case, dt, n)), seed)

    timed(plain, spec["warm_steps"])  # the other configuration's first call
    overhead_plain = timed(plain, 1)["wall_s"]
    n = max(spec["min_steps"], n_steps // 4)
    ratios, cpu_ratios = [], []
    for k in range(spec.get("pair_rounds", 3)):
        order = (spec, plain) if k % 2 == 0 else (plain, spec)
        got = {id(case): timed(case, n) for case in order}
        a, b = got[id(spec)], got[id(plain)]
        rate_a = (n - 1) / max(a["wall_s"] - overhead, 1e-9)
        rate_b = (n - 1) / max(b["wall_s"] - overhead_plain, 1e-9)
        ratios.append(rate_b / rate_a)
        cpu_ratios.append((a["cpu_over_wall"] * a["wall_s"]) / (b["cpu_over_wall"] * b["wall_s"]))
    return {
        "n_steps": n,
        "ratios": ratios,
        "ratio_median": float(np.median(ratios)),
        "cpu_ratios": cpu_ratios,
        "cpu_ratio_median": float(np.median(cpu_ratios)),
    }


def _safety_check(spec: dict[str, Any], dt: float, n_steps: int, seed: int) -> dict[str, Any]:
    """The case again (untimed) for ``check_s`` s (``SAFETY_CHECK_S``; None: the timed run's
    n_steps), recording every ``check_record_dt`` s: the true minimum distance and obstacle
    clearance over the run, against the safety filter's bounds, and its activity (counted over
    every step). Not over the timed run's length, which grows with the machine's speed (22 s to
    778 s of ``swarm`` in different runs); over the scenario's 200 s the flock does not reach
    the obstacles."""
    import avtflock

    over = dict(spec["overrides"])
    over["simulation.duration"] = spec.get("check_s") or n_steps * dt
    over["simulation.record_dt"] = spec["check_record_dt"]
    over["simulation.settle_time"] = 0.0
    scenario = _load(spec["scenario"], over)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = avtflock.simulate(scenario, seed=seed).metrics
    sf = scenario.safety
    return {
        "n_steps": scenario.n_steps,
        "dt_s": scenario.simulation.dt,
        "record_dt_s": spec["check_record_dt"],
        "samples": m["samples"],
        "min_distance_bound_m": sf.resolve_min_distance(scenario.flocking.d),
        "obstacle_margin_m": sf.obstacle_margin,
        "min_interrobot_distance_run_m": m.get("min_interrobot_distance_run_m"),
        "min_obstacle_clearance_m": m.get("min_obstacle_clearance_m"),
        "safety_active_fraction": m.get("safety_active_fraction"),
        "safety_infeasible_count": m.get("safety_infeasible_count"),
    }


def _import_path() -> None:
    if str(HERE) not in sys.path:  # baseline.py sits next to this file
        sys.path.insert(0, str(HERE))


def _baseline_job(spec: dict[str, Any]) -> dict[str, Any]:
    _import_path()
    from baseline import run_baseline

    rss_import = _status_kb("VmRSS") / 1e3
    scenario = _load(spec["scenario"], spec["overrides"])
    seed = spec["seed"]
    warm_wall = run_baseline(scenario, seed, spec["warm_steps"])
    if spec.get("steps"):
        n_steps = int(spec["steps"])
    else:
        n_steps = int(spec["budget_s"] * spec["warm_steps"] / max(warm_wall, 1e-9))
        n_steps = max(spec["min_steps"], min(spec["max_steps"], n_steps))
    cpu0 = _cpu_s()
    wall = run_baseline(scenario, seed, n_steps)
    cpu = _cpu_s() - cpu0
    return {
        "n_steps": n_steps,
        "wall_s": wall,
        "steps_per_s": n_steps / wall,
        "cpu_over_wall": cpu / wall if wall > 0 else math.nan,
        "rss_after_import_mb": rss_import,
        "peak_rss_mb": _status_kb("VmHWM") / 1e3,
    }


def _worker(spec_json: str) -> None:
    spec = json.loads(spec_json)
    job = _engine_job if spec["kind"] == "engine" else _baseline_job
    try:
        out = {"ok": True, **job(spec)}
    except MemoryError:
        out = {"ok": False, "error": "MemoryError (address-space limit)"}
    except Exception as exc:  # reported in the table's notes, never hidden
        out = {"ok": False, "error": f"{type(exc).__name__}: {exc}".splitlines()[0][:300]}
    print(RESULT_PREFIX + json.dumps(out), flush=True)


# ------------------------------------------------------------------------------- end to end


def e2e_command(n: int, duration: float, out_dir: Path) -> list[str]:
    """The README's large-swarm command (figures and report) as an argv for this Python."""
    return [
        sys.executable,
        "-c",
        "import sys; from avtflock.cli import main; sys.argv[0] = 'avtflock'; main()",
        "run",
        "swarm",
        "--set",
        f"robots.count={n}",
        "--set",
        f"simulation.duration={duration:g}",
        "--out",
        str(out_dir),
    ]


def run_e2e(n: int, duration: float, mem_limit_gb: float, timeout_s: float) -> dict[str, Any]:
    """Run :func:`e2e_command` in a fresh process: wall, CPU, peak RSS, file sizes."""
    import avtflock

    src = str(Path(avtflock.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    limit = int(mem_limit_gb * 1e9)

    def limit_memory() -> None:  # runs in the child before exec
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    tmp = Path(tempfile.mkdtemp(prefix="avtflock-e2e-"))
    run_dir = tmp / "run"
    cmd = e2e_command(n, duration, run_dir)
    load0 = os.getloadavg()[0]
    try:
        with open(tmp / "stdout", "wb") as so, open(tmp / "stderr", "wb") as se:
            t0 = time.perf_counter()
            proc = subprocess.Popen(
                cmd, stdout=so, stderr=se, env=env, cwd=tmp, preexec_fn=limit_memory
            )
            deadline = t0 + timeout_s
            while True:  # os.wait4: the rusage of this child alone
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                if pid:
                    break
                if time.perf_counter() > deadline:
                    proc.kill()  # our own child, by its handle
                    os.wait4(proc.pid, 0)
                    proc.returncode = -9
                    return {"ok": False, "n": n, "error": f"timeout after {timeout_s:.0f} s"}
                time.sleep(0.05)
            wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        out = {
            "ok": proc.returncode == 0,
            "n": n,
            "duration_s": duration,
            "command": "avtflock " + " ".join(cmd[3:-2]),
            "exit_code": proc.returncode,
            "wall_s": wall,
            "cpu_s": usage.ru_utime + usage.ru_stime,
            "peak_rss_mb": usage.ru_maxrss / 1e3,  # kB on Linux
            "load": (load0, os.getloadavg()[0]),
        }
        report = run_dir / "report.html"
        if report.is_file():
            out["report_mb"] = report.stat().st_size / 1e6
        if run_dir.is_dir():
            out["files"] = {p.name: p.stat().st_size for p in sorted(run_dir.iterdir())}
        if proc.returncode != 0:
            tail = (tmp / "stderr").read_text(errors="replace").strip().splitlines()
            out["error"] = f"exit {proc.returncode}: " + (tail[-1][:300] if tail else "no output")
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _e2e_markdown(rows: list[dict[str, Any]], started: str) -> str:
    lines = [
        E2E_BEGIN,
        "End to end, `avtflock run swarm` with figures and report (issue 9), each in a fresh "
        f"process (measured {started}):",
        "",
        "| command | N | wall s | CPU s | peak RSS MB | report.html MB | exit |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        cmd = f"`{r['command']}`" if r.get("command") else "—"
        if r.get("wall_s") is None:
            lines.append(f"| {cmd} | {_fmt(r['n'], 6)} | — | — | — | — | {r.get('error')} |")
            continue
        lines.append(
            f"| {cmd} | {_fmt(r['n'], 6)} | {_fmt(r['wall_s'])} | {_fmt(r['cpu_s'])} | "
            f"{_fmt(r['peak_rss_mb'], 4)} | {_fmt(r.get('report_mb'))} | {r['exit_code']} |"
        )
    loads = ", ".join(f"{r['load'][0]:.2f}→{r['load'][1]:.2f}" for r in rows if r.get("load"))
    lines += [
        "",
        "*wall s*: from start to exit of the process (imports, numba cache load, simulation, "
        "metrics, run files, five figures, report), after an untimed warm-up run that loads "
        "or, after a change, compiles the numba cache; *CPU s*: its user + system time (both "
        "cores count); *peak RSS*: its `ru_maxrss`, MB = 10⁶ bytes. 1-minute load average "
        f"before→after: {loads or '—'}.",
        "",
    ]
    first = next((r for r in rows if r["n"] == E2E_RUNS[0][0]), None)
    if first is None or not first.get("ok"):
        lines.append(
            "- 10 000 robots for 20 s under 60 s, 1.5 GB, report under 10 MB: not measured"
        )
    else:
        ok = (
            first["wall_s"] < TARGETS["e2e_10k_wall_s"]
            and first["peak_rss_mb"] < TARGETS["e2e_10k_peak_mb"]
            and first.get("report_mb", math.inf) < TARGETS["e2e_10k_report_mb"]
        )
        lines.append(
            f"- 10 000 robots for 20 s under 60 s, 1.5 GB, report under 10 MB: "
            f"{'**met**' if ok else '**not met**'} — {_fmt(first['wall_s'])} s, "
            f"{_fmt(first['peak_rss_mb'], 4)} MB, {_fmt(first.get('report_mb'))} MB"
        )
    return "\n".join(lines) + "\n" + E2E_END + "\n"


def _splice_e2e(path: Path, section: str) -> str:
    """``path``'s text with its end-to-end section replaced by ``section`` (or appended)."""
    return splice(path, section, E2E_BEGIN, E2E_END)


# ------------------------------------------------------------------------------- parent side


def _run_worker(spec: dict[str, Any], mem_limit_gb: float, timeout_s: float) -> dict[str, Any]:
    limit = int(mem_limit_gb * 1e9)

    def limit_memory() -> None:  # runs in the child before exec
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    import avtflock

    # The workers import the same avtflock as this process (e.g. PYTHONPATH=src, any cwd).
    src = str(Path(avtflock.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=limit_memory,
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()  # our own child, by its handle
        proc.communicate()
        return {"ok": False, "error": f"timeout after {timeout_s:.0f} s"}
    for line in reversed(stdout.splitlines()):
        if line.startswith(RESULT_PREFIX):
            return json.loads(line[len(RESULT_PREFIX) :])
    tail = (stderr.strip().splitlines() or ["no output"])[-1][:300]
    return {"ok": False, "error": f"worker exited with {proc.returncode}: {tail}"}


@dataclass
class Case:
    label: str
    scenario: str
    overrides: dict[str, Any]
    engine_spec: dict[str, Any]
    baseline_spec: dict[str, Any]
    no_baseline: str = ""  # why the baseline is not run for this case ("": it is)
    n: int = 0
    no_gps: int = 0
    unavailable: str = ""
    engine: dict[str, Any] = field(default_factory=dict)
    engine_busy: dict[str, Any] = field(default_factory=dict)  # beside a busy process
    baseline: dict[str, Any] = field(default_factory=dict)
    load: tuple[float, float] = (math.nan, math.nan)


def _bytes_gb(n: int) -> float:
    _import_path()
    from baseline import dense_bytes_per_step

    return dense_bytes_per_step(n) / 1e9


def _prepare(case: Case, seed: int) -> None:
    """Check that the scenario loads (swarm may not exist yet); count robots and GPS-denied."""
    import avtflock
    from avtflock import ScenarioError

    try:
        scenario = _load(case.scenario, case.overrides)
    except ScenarioError as exc:
        if case.scenario == "swarm" and "swarm" not in avtflock.builtin_scenarios():
            case.unavailable = "swarm scenario not available"
        else:
            case.unavailable = f"scenario error: {exc}"
        return
    if hasattr(scenario, "robots"):
        case.n, schedule = scenario.robots.count, scenario.fixed_gps_schedule
    else:  # an older checkout
        case.n, schedule = scenario.n_robots, scenario.gps_schedule
    try:  # the run's random GPS events, drawn from the seed as the engine draws them
        from avtflock.sim.engine import resolve_gps_schedule

        events = np.random.default_rng(np.random.SeedSequence(seed).spawn(2)[1])
        schedule = resolve_gps_schedule(scenario, events)
    except ImportError:
        pass
    case.no_gps = int((~schedule.available(0.0)).sum())


def _fmt(x: float | None, digits: int = 3) -> str:
    if x is None or not isinstance(x, int | float) or not math.isfinite(x):
        return "—"
    if abs(x) >= 10**digits:
        return f"{x:,.0f}".replace(",", " ")
    return f"{x:.{digits}g}"


def _speedup(case: Case) -> float | None:
    if case.engine.get("ok") and case.baseline.get("ok"):
        return case.engine["steps_per_s"] / case.baseline["steps_per_s"]
    return None


def _table(cases: list[Case]) -> tuple[str, list[str]]:
    head = (
        "| case | N | no GPS | steps | wall s | steps/s | µs per robot-step | peak RSS MB "
        "| steps/s, busy core | baseline steps/s | speed-up |"
    )
    lines = [head, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    notes: list[str] = []
    for c in cases:
        if c.unavailable:
            n_text = _fmt(c.engine_spec["overrides"].get("robots.count", math.nan))
            lines.append(f"| {c.label} | {n_text} | {c.unavailable} | | | | | | | | |")
            continue
        e, b = c.engine, c.baseline
        no_gps = f"{c.no_gps} ({100.0 * c.no_gps / c.n:.0f} %)" if c.n else "—"
        if e.get("ok"):
            per = 1e6 / (e["steps_per_s"] * c.n)
            cells = [
                _fmt(e["n_steps"], 6),
                _fmt(e["wall_s"]),
                _fmt(e["steps_per_s"]),
                _fmt(per),
                _fmt(e["peak_rss_mb"], 4),
            ]
        else:
            cells = ["—"] * 5
            notes.append(f"{c.label} N = {c.n}: engine failed — {e.get('error')}")
        if b.get("ok"):
            base = _fmt(b["steps_per_s"])
        else:
            base = "—"
            if b.get("error"):
                notes.append(f"{c.label} N = {c.n}: baseline — {b['error']}")
        busy = c.engine_busy
        busy_text = _fmt(busy["steps_per_s"]) if busy.get("ok") else "—"
        if busy and not busy.get("ok") and busy.get("error"):
            notes.append(f"{c.label} N = {c.n}: engine beside a busy process — {busy['error']}")
        sp = _speedup(c)
        row = [c.label, _fmt(c.n, 6), no_gps, *cells, busy_text, base, f"{sp:.1f}×" if sp else "—"]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines), notes


def _walls(e: dict[str, Any]) -> str:
    walls = e.get("repeat_walls_s") or [e["wall_s"]]
    if len(walls) == 1:
        return "1 run"
    return f"{len(walls)} runs, {_fmt(min(walls))}–{_fmt(max(walls))} s"


def _find(cases: list[Case], label: str, n: int | None = None) -> Case | None:
    for c in cases:
        if c.label == label and (n is None or c.n == n) and not c.unavailable:
            return c
    return None


def _targets(cases: list[Case]) -> list[str]:
    out = []

    def verdict(ok: bool | None) -> str:
        return "not measured" if ok is None else ("**met**" if ok else "**not met**")

    p = _find(cases, "paper")
    if p and p.engine.get("ok"):
        whole = p.engine["whole_call_steps_per_s"]
        ok = whole >= TARGETS["paper_steps_per_s"] if p.engine["n_steps"] >= PAPER_STEPS else None
        out.append(
            f"- paper, full simulation ≥ 50 000 steps/s: {verdict(ok)} — "
            f"{_fmt(whole)} steps/s for the whole `simulate()` call "
            f"({p.engine['n_steps']} steps in {_fmt(p.engine['wall_s'])} s, the median of "
            f"{_walls(p.engine)}; "
            f"stepping loop alone {_fmt(p.engine['steps_per_s'])} steps/s)"
        )
        if p.baseline.get("ok"):
            sp_whole = whole / p.baseline["steps_per_s"]
            out.append(
                f"- paper, ≥ 20× the dense NumPy baseline: "
                f"{verdict(sp_whole >= TARGETS['paper_speedup'])} — {sp_whole:.1f}× on the "
                f"whole call, {_speedup(p):.1f}× on the stepping loop "
                f"(baseline {_fmt(p.baseline['steps_per_s'])} steps/s)"
            )
        else:
            out.append("- paper, ≥ 20× the dense NumPy baseline: not measured")
    else:
        out.append("- paper targets: not measured")
    s10 = _find(cases, "swarm", 10_000)
    if s10 and s10.engine.get("ok"):
        r = s10.engine["steps_per_s"]
        out.append(
            f"- swarm N = 10 000 ≥ 100 steps/s: {verdict(r >= TARGETS['swarm_10k_steps_per_s'])}"
            f" — {_fmt(r)} steps/s ({_fmt(s10.engine['whole_call_steps_per_s'])} on the whole "
            "call)"
        )
    else:
        out.append("- swarm N = 10 000 ≥ 100 steps/s: not measured")
    s100 = _find(cases, "swarm", 100_000)
    if s100 and s100.engine.get("ok"):
        r = s100.engine["steps_per_s"]
        m = s100.engine["peak_rss_mb"]
        ok = r >= TARGETS["swarm_100k_steps_per_s"] and m < TARGETS["swarm_100k_peak_mb"]
        out.append(
            f"- swarm N = 100 000 ≥ 10 steps/s with peak memory < 2 GB: {verdict(ok)} — "
            f"{_fmt(r)} steps/s, peak RSS {_fmt(m, 4)} MB"
        )
    else:
        out.append("- swarm N = 100 000 ≥ 10 steps/s, < 2 GB: not measured")
    s1 = _find(cases, "swarm", 1_000)
    out += _safety_targets(s1, _find(cases, "swarm+safety", SAFETY_N), verdict)
    if s1 and s100 and s1.engine.get("ok") and s100.engine.get("ok"):
        per1 = 1e6 / (s1.engine["steps_per_s"] * s1.n)
        per100 = 1e6 / (s100.engine["steps_per_s"] * s100.n)
        g = per100 / per1
        out.append(
            f"- time per robot-step from N = 1 000 to 100 000 grows ≤ 3×: "
            f"{verdict(g <= TARGETS['robot_step_growth'])} — {_fmt(per1)} → {_fmt(per100)} µs "
            f"({g:.2f}×)"
        )
    else:
        out.append("- time per robot-step growth N = 1 000 → 100 000 ≤ 3×: not measured")
    fractions = {c.no_gps / c.n for c in cases if c.label == "swarm" and c.n}
    if fractions and any(abs(f - 0.1) > 0.005 for f in fractions):
        out.append(
            "- note: the swarm targets are for 10 % robots without GPS; this run had "
            + ", ".join(f"{100 * f:.1f} %" for f in sorted(fractions))
        )
    return out


def _safety_targets(plain: Case | None, safe: Case | None, verdict: Any) -> list[str]:
    """The issue-13 lines: the filter's step cost against ``swarm`` at the same N, and the
    true minimum distance of the check run against ``safety.min_distance``."""
    head = f"- swarm N = {SAFETY_N:,} with the safety filter (issue 13)".replace(",", " ")
    if not (safe and safe.engine.get("ok")):
        return [f"{head}: not measured"]
    out = []
    rate = safe.engine["steps_per_s"]
    pair = safe.engine.get("paired")
    if pair:
        ratio = pair["ratio_median"]
        rounds = ", ".join(f"{r:.2f}" for r in pair["ratios"])
        out.append(
            f"{head}, step cost ≤ {SAFETY_COST_RATIO:g}× without it: "
            f"{verdict(ratio <= SAFETY_COST_RATIO)} — {ratio:.2f}×, the median of "
            f"{len(pair['ratios'])} rounds ({rounds}) of {pair['n_steps']} steps with and "
            f"without the filter timed side by side in one worker (CPU time of the whole call "
            f"{pair['cpu_ratio_median']:.2f}×)"
        )
    if plain and plain.engine.get("ok"):
        ratio = plain.engine["steps_per_s"] / rate
        whole = plain.engine["whole_call_steps_per_s"] / safe.engine["whole_call_steps_per_s"]

        def cpu_per_step(e: dict[str, Any]) -> float:  # less sensitive to other load
            return e["cpu_over_wall"] * e["wall_s"] / e["n_steps"]

        cpu = cpu_per_step(safe.engine) / cpu_per_step(plain.engine)
        lead = (
            f"{head}: the table's two rows, minutes apart, give"
            if pair
            else f"{head}, step cost ≤ {SAFETY_COST_RATIO:g}× without it: "
            f"{verdict(ratio <= SAFETY_COST_RATIO)} —"
        )
        out.append(
            f"{lead} {ratio:.2f}× ({_fmt(rate)} steps/s against "
            f"{_fmt(plain.engine['steps_per_s'])}; whole call {whole:.2f}×, CPU time per step "
            f"of the whole call {cpu:.2f}×)"
        )
    elif not pair:
        out.append(
            f"{head}, step cost ≤ {SAFETY_COST_RATIO:g}× without it: not measured (no "
            f"`swarm` {_fmt(SAFETY_N, 6)} case in this run; {_fmt(rate)} steps/s)"
        )
    c = safe.engine.get("check") or {}
    d_min, bound = c.get("min_interrobot_distance_run_m"), c.get("min_distance_bound_m")
    if d_min is None or bound is None:
        out.append(f"{head}, true minimum distance ≥ safety.min_distance: not measured")
        return out
    clear = c.get("min_obstacle_clearance_m")
    active = c.get("safety_active_fraction")
    out.append(
        f"{head}, true minimum distance ≥ safety.min_distance: {verdict(d_min >= bound)} — "
        f"closest two robots {_fmt(d_min)} m against D = {_fmt(bound)} m over "
        f"{c['n_steps']} steps ({c['n_steps'] * c['dt_s']:g} s; {c['samples']} samples, every "
        f"{c['record_dt_s']:g} s); "
        f"closest to an obstacle {_fmt(clear)} m (margin {_fmt(c.get('obstacle_margin_m'))} m); "
        f"filter active at {_fmt(100 * active if active is not None else None)} % of "
        f"robot-steps, infeasible at {c.get('safety_infeasible_count')}"
    )
    return out


def _machine() -> str:
    from _common import cpu_model  # benchmarks/ is the script's directory: on sys.path

    cpu = cpu_model()
    try:
        mem = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30)
    except (ValueError, OSError):
        mem = 0
    import numpy

    try:
        import numba

        nb = numba.__version__
    except ImportError:
        nb = "not installed"
    commit = "unknown"
    try:  # read-only queries
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=HERE,
            capture_output=True,
            text=True,
        ).stdout.strip()
        if dirty:
            commit += " + uncommitted changes"
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {mem} GiB; Python {platform.python_version()}, "
        f"NumPy {numpy.__version__}, numba {nb}; commit {commit}"
    )


def _markdown(cases: list[Case], args: argparse.Namespace, started: str) -> str:
    table, notes = _table(cases)
    loads = [c.load for c in cases if not c.unavailable]
    load_text = ", ".join(f"{a:.2f}→{b:.2f}" for a, b in loads) if loads else "—"
    cpu = [
        f"{c.label} {c.n}: {c.engine['cpu_over_wall']:.2f}"
        for c in cases
        if c.engine.get("ok") and math.isfinite(c.engine.get("cpu_over_wall", math.nan))
    ]
    parts = [
        table,
        "",
        f"Measured {started} with `python benchmarks/run.py{' --quick' if args.quick else ''}` "
        f"on {_machine()}. 1-minute load average before→after each case: {load_text}; engine "
        f"CPU time / wall time: {', '.join(cpu) or '—'} (≈ 1 for a single-threaded run that "
        "had a core to itself).",
        "",
        "*steps/s*: (n − 1) / (wall(n) − wall(1)) for `simulate()` calls of n steps and of 1 "
        "step of the same case, after a warm-up call (numba compilation excluded): the "
        "stepping loop without the fixed cost of a call (initial placement, GPS events, "
        "the fixed part of the end-of-run metrics; the part that grows with the run, e.g. "
        "the Cramér–Rao bounds, stays in); *wall s*: the whole n-step `simulate()` call, "
        "fixed cost included. *µs per robot-step*: "
        "1e6 / (steps/s × N). *peak RSS*: VmHWM of the fresh worker process that ran the "
        "warm-up and the timed run (includes ≈ "
        f"{_fmt(_median([c.engine.get('rss_after_import_mb') for c in cases]))} MB of "
        "interpreter and imports, numba included), in MB = 10⁶ bytes. *baseline*: "
        "`benchmarks/baseline.py`, the same step written densely in NumPy ((N, N) pair "
        "matrices, (N, N) AVT channels, a Python loop of `np.linalg.lstsq` over GPS-denied "
        f"robots), run in its own worker; “—” where its (N, N) arrays (≈ 320·N² bytes) would "
        f"exceed {args.baseline_max_gb:g} GB. *speed-up*: steps/s over baseline steps/s. "
        "*steps/s, busy core*: the same engine worker run again with a busy process beside "
        "it (a Python loop holding one core, started by the benchmark): what a user sharing "
        "the machine, or running a sweep, gets with the default `simulation.threads = "
        '"auto"`. '
        "Paper: the full run (`simulation.record_dt` as in the scenario), "
        f"{_calls(1 if args.quick else args.repeat)}; swarm: "
        "`simulation.record_dt` = duration (two samples), so that recording does not dominate"
        + (
            f"; swarm+safety: the same with `safety.enabled = true` (no baseline: it has no "
            f"safety filter), then an untimed check run of {SAFETY_CHECK_S:g} s, recording "
            f"every {SAFETY_RECORD_DT:g} s (the minimum distance is over those samples)."
            if any(c.label == "swarm+safety" for c in cases)
            else "."
        ),
        "",
        "Targets (issue 3):",
        "",
        *_targets(cases),
    ]
    if notes:
        parts += ["", "Notes:", "", *[f"- {n}" for n in notes]]
    return "\n".join(parts) + "\n"


def _calls(k: int) -> str:
    return f"median of {k} calls" if k > 1 else "one call"


def _median(values: list[Any]) -> float:
    xs = sorted(v for v in values if isinstance(v, int | float) and math.isfinite(v))
    return xs[len(xs) // 2] if xs else math.nan


def _swarm_engine_spec(
    args: argparse.Namespace, overrides: dict[str, Any], seed: int, quick: bool
) -> dict[str, Any]:
    """The engine worker's spec of a swarm case (as many steps as fit in ``--seconds``)."""
    return {
        "kind": "engine",
        "scenario": args.swarm_scenario,
        "overrides": overrides,
        "seed": seed,
        "record_once": True,
        "warm_steps": 8 if quick else 16,
        "budget_s": 1.0 if quick else args.seconds,
        "min_steps": 5,
        "max_steps": 200_000,
    }


def _cases(args: argparse.Namespace) -> list[Case]:
    cases = []
    quick = args.quick
    seed = args.seed
    if "paper" in args.cases:
        steps = args.paper_steps or (500 if quick else PAPER_STEPS)
        cases.append(
            Case(
                label="paper",
                scenario="paper",
                overrides={},
                engine_spec={
                    "kind": "engine",
                    "scenario": "paper",
                    "overrides": {},
                    "seed": seed,
                    "warm_steps": 100 if quick else 1000,
                    "steps": steps,
                    "repeat": 1 if quick else args.repeat,
                },
                baseline_spec={
                    "kind": "baseline",
                    "scenario": "paper",
                    "overrides": {},
                    "seed": seed,
                    "warm_steps": 10 if quick else 200,
                    "budget_s": args.baseline_seconds,
                    "min_steps": 20,
                    "max_steps": 100 if quick else PAPER_STEPS,
                },
            )
        )
    if "swarm" in args.cases:
        sizes = args.sizes or ((1_000,) if quick else SWARM_SIZES)
        extra = dict(args.set)
        for n in sizes:
            over = {"robots.count": n, **extra}
            cases.append(
                Case(
                    label="swarm",
                    scenario=args.swarm_scenario,
                    overrides=over,
                    engine_spec=_swarm_engine_spec(args, over, seed, quick),
                    baseline_spec={
                        "kind": "baseline",
                        "scenario": args.swarm_scenario,
                        "overrides": over,
                        "seed": seed,
                        "warm_steps": 2 if quick else 3,
                        "budget_s": 1.0 if quick else args.baseline_seconds,
                        "min_steps": 3,
                        "max_steps": 100_000,
                    },
                )
            )
    if "swarm+safety" in args.cases:
        over = {"robots.count": SAFETY_N, **dict(args.set), "safety.enabled": True}
        engine = {
            **_swarm_engine_spec(args, over, seed, quick),
            "check_record_dt": SAFETY_RECORD_DT,
            "check_s": None if quick else SAFETY_CHECK_S,
            # the same case without the filter, timed side by side with it (the ratio)
            "paired_overrides": {k: v for k, v in over.items() if k != "safety.enabled"},
            "pair_rounds": 1 if quick else 3,
        }
        cases.append(
            Case(
                label="swarm+safety",
                scenario=args.swarm_scenario,
                overrides=over,
                engine_spec=engine,
                baseline_spec={},
                no_baseline="the dense baseline has no safety filter",
            )
        )
    return cases


def _parse_set(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"--set needs KEY=VALUE (got {text!r})")
    return key.strip(), value.strip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="tiny step counts (smoke test)")
    ap.add_argument(
        "--cases",
        default=",".join(CASES),
        type=lambda s: [x.strip() for x in s.split(",") if x.strip()],
        help=f"comma-separated subset of {','.join(CASES)} (default all; swarm+safety: swarm "
        f"at N = {SAFETY_N} with the safety filter, beside swarm {SAFETY_N}; e2e alone updates "
        "only the end-to-end section of the results)",
    )
    ap.add_argument(
        "--sizes",
        type=lambda s: tuple(int(x) for x in s.split(",")),
        help="swarm sizes (default 1000,10000,100000; --quick: 1000)",
    )
    ap.add_argument("--swarm-scenario", default="swarm", help="scenario of the swarm cases")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        type=_parse_set,
        metavar="KEY=VALUE",
        help="extra override for the swarm cases, swarm+safety included (repeatable)",
    )
    ap.add_argument("--seconds", type=float, default=20.0, help="engine budget per swarm size")
    ap.add_argument("--baseline-seconds", type=float, default=10.0, help="baseline budget")
    ap.add_argument("--paper-steps", type=int, help=f"paper steps (default {PAPER_STEPS})")
    ap.add_argument("--baseline-max-gb", type=float, default=4.0)
    ap.add_argument(
        "--mem-limit-gb",
        type=float,
        help="address-space limit per worker (default min(12, 0.6 × available) GB, ≥ 2)",
    )
    ap.add_argument("--timeout", type=float, help="seconds per worker (default 1800, quick 120)")
    ap.add_argument("--repeat", type=int, default=3, help="paper: median of this many runs")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--out", type=Path, help="Markdown file (default benchmarks/results.md; --quick: none)"
    )
    ap.add_argument("--no-write", action="store_true", help="print only")
    ap.add_argument(
        "--no-busy", dest="busy", action="store_false",
        help="skip the second timing of each paper/swarm case beside a busy process",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.worker:
        _worker(args.worker)
        return 0
    unknown = set(args.cases) - set(CASES)
    if unknown:
        ap.error(f"--cases: unknown {sorted(unknown)} (use {', '.join(CASES)})")
    if args.mem_limit_gb is None:
        avail = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES") / 1e9
        args.mem_limit_gb = max(2.0, min(12.0, 0.6 * avail))
    timeout = args.timeout or (120.0 if args.quick else 1800.0)
    started = time.strftime("%Y-%m-%d %H:%M")

    cases = _cases(args)
    for case in cases:
        _prepare(case, args.seed)
        if case.unavailable:
            print(f"[bench] {case.label}: {case.unavailable}", file=sys.stderr)
            continue
        load0 = os.getloadavg()[0]
        print(f"[bench] {case.label} N={case.n}: engine …", file=sys.stderr, flush=True)
        case.engine = _run_worker(case.engine_spec, args.mem_limit_gb, timeout)
        print(f"[bench]   {_brief(case.engine)}", file=sys.stderr, flush=True)
        if args.busy and case.label in ("paper", "swarm"):
            print(f"[bench] {case.label} N={case.n}: engine beside a busy process …",
                  file=sys.stderr, flush=True)  # fmt: skip
            busy = subprocess.Popen([sys.executable, "-c", BUSY])
            try:
                time.sleep(1.0)
                case.engine_busy = _run_worker(case.engine_spec, args.mem_limit_gb, timeout)
            finally:
                busy.kill()
                busy.wait()
            print(f"[bench]   {_brief(case.engine_busy)}", file=sys.stderr, flush=True)
        need = _bytes_gb(case.n)
        if case.no_baseline:
            case.baseline = {"ok": False, "skipped": True, "error": f"not run: {case.no_baseline}"}
        elif need > args.baseline_max_gb:
            case.baseline = {
                "ok": False,
                "skipped": True,
                "error": f"skipped: its (N, N) arrays need ≈ {need:.0f} GB "
                f"(> --baseline-max-gb {args.baseline_max_gb:g})",
            }
        else:
            print(f"[bench] {case.label} N={case.n}: baseline …", file=sys.stderr, flush=True)
            case.baseline = _run_worker(case.baseline_spec, args.mem_limit_gb, timeout)
            print(f"[bench]   {_brief(case.baseline)}", file=sys.stderr, flush=True)
        case.load = (load0, os.getloadavg()[0])

    e2e_rows = []
    if "e2e" in args.cases:
        if not args.quick:  # numba compiles once after a change: not part of the timings
            print("[bench] e2e warm-up (compiles the engine if needed) …", file=sys.stderr)
            warm = run_e2e(*E2E_QUICK[0], args.mem_limit_gb, timeout)
            if not warm.get("ok"):
                print(f"[bench]   warm-up failed: {warm.get('error')}", file=sys.stderr)
        for n, duration in E2E_QUICK if args.quick else E2E_RUNS:
            print(f"[bench] e2e N={n}, {duration:g} s …", file=sys.stderr, flush=True)
            row = run_e2e(n, duration, args.mem_limit_gb, timeout)
            e2e_rows.append(row)
            brief = (
                f"wall {_fmt(row['wall_s'])} s, peak {_fmt(row['peak_rss_mb'], 4)} MB, "
                f"report {_fmt(row.get('report_mb'))} MB"
                if row.get("ok")
                else f"failed: {row.get('error')}"
            )
            print(f"[bench]   {brief}", file=sys.stderr, flush=True)
    e2e_text = _e2e_markdown(e2e_rows, started) if e2e_rows else ""
    e2e_raw = {"started": started, "machine": _machine(), "runs": e2e_rows}
    only_e2e = set(args.cases) == {"e2e"}
    if only_e2e:
        text = e2e_text
    else:
        text = _markdown(cases, args, started) + ("\n" + e2e_text if e2e_text else "")
    print(text)
    if args.out or not (args.no_write or args.quick):
        out = args.out or HERE / "results.md"
        out.parent.mkdir(parents=True, exist_ok=True)
        if only_e2e:  # the other sections as they were
            out.write_text(_splice_e2e(out, e2e_text))
            js = out.with_suffix(".json")
            raw = json.loads(js.read_text()) if js.is_file() else {}
            raw["e2e"] = e2e_raw
            js.write_text(json.dumps(raw, indent=1, default=str) + "\n")
            return 0
        kept = section(out.read_text() if out.is_file() else "", *PROFILE_MARKERS)
        out.write_text(text + ("\n" + kept if kept else ""))  # perf_profile.py's section
        raw = {
            "started": started,
            "machine": _machine(),
            "args": {k: str(v) for k, v in vars(args).items() if k != "worker"},
            "e2e": e2e_raw if e2e_rows else None,
            "cases": [
                {
                    "label": c.label,
                    "n": c.n,
                    "no_gps": c.no_gps,
                    "unavailable": c.unavailable,
                    "engine": c.engine,
                    "engine_busy": c.engine_busy,
                    "baseline": c.baseline,
                    "load": c.load,
                }
                for c in cases
            ],
        }
        out.with_suffix(".json").write_text(json.dumps(raw, indent=1, default=str) + "\n")
    return 0


def _brief(r: dict[str, Any]) -> str:
    if not r.get("ok"):
        return f"failed: {r.get('error')}"
    return (
        f"{r['n_steps']} steps, {_fmt(r['steps_per_s'])} steps/s, "
        f"wall {_fmt(r['wall_s'])} s, peak {_fmt(r['peak_rss_mb'], 4)} MB"
    )


if __name__ == "__main__":
    sys.exit(main())
