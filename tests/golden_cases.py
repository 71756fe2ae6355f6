"""The golden-result cases and how one run is fingerprinted and compared (issue 10: behaviour
unchanged across the redesign). Shared by ``tests/test_golden.py``, ``tests/conftest.py`` and
``scripts/make_golden.py``; goes only through the public API (``avtflock.load_scenario``,
``avtflock.simulate``).

A run's record in ``tests/golden/results.json``:

- ``metrics``: ``result.metrics`` without the timing fields (``wall_time_s``, see
  :func:`strip_timing`), compared float by float to ``RTOL`` relative / ``ATOL`` absolute;
  ints, bools, strings and ``None`` exactly; NaN equals NaN; dicts key by key.
- ``series``: per array of ``result.series()`` a sha256 of its C-contiguous bytes (dtype and
  shape hashed too) and fallbacks for when the bits differ (another CPU, a reordered sum):
  dtype, shape, NaN and ±inf counts, and float64 checksums over the finite values — Σx, Σ|x|,
  Σx², max|x| — and the values at a few fixed flat indices. Bits equal: pass. Bits differ but
  every checksum within ``RTOL`` of the array's scale (Σ|x| for the sums, max|x| for single
  values, Σx² itself for Σx² at 2·RTOL): pass with a :class:`GoldenBitsDiffer` warning.
  Otherwise, or any integer/bool array, shape or dtype differing: fail.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import avtflock

RTOL = 1e-12
ATOL = 1e-15  # metrics only: for values that are (nearly) zero
N_SAMPLES = 8  # values kept per array at fixed flat indices (first, last and 6 spread out)

PAPER_SEEDS = (0, 1, 2, 3, 4)
# swarm cut to 200 robots and 20 s; settle_time (20 s in the file) must stay below the
# duration, and the random GPS losses (loss_window [20, 150] s in the file) are moved inside
# the run so that the 5 % of robots losing GPS is exercised too.
SWARM_OVERRIDES: dict[str, Any] = {
    "robots.count": 200,
    "simulation.duration": 20.0,
    "simulation.settle_time": 5.0,
    "sensors.gps.loss_window": [5.0, 15.0],
}


class GoldenBitsDiffer(UserWarning):
    """A run's time series are not bit-identical to the golden file, but within RTOL."""


@dataclass(frozen=True)
class Case:
    scenario: str
    seed: int
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def id(self) -> str:
        kind = self.overrides.get("estimator.kind", "default")
        return f"{self.scenario}-{kind}-seed{self.seed}"

    @property
    def key(self) -> tuple[str, str, int]:
        """Hashable identity, for caching runs within a test session."""
        return run_key(self.scenario, self.overrides, self.seed)

    def as_json(self) -> dict[str, Any]:
        return {"id": self.id, "scenario": self.scenario, "overrides": self.overrides,
                "seed": self.seed}  # fmt: skip

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Case:
        return cls(scenario=d["scenario"], seed=int(d["seed"]), overrides=dict(d["overrides"]))


def run_key(scenario: str, overrides: dict[str, Any], seed: int) -> tuple[str, str, int]:
    return (scenario, json.dumps(overrides, sort_keys=True), int(seed))


def estimator_kinds() -> tuple[str, ...]:
    """Every estimator the package offers (one place to update if the name moves)."""
    from avtflock.sim.scenario import ESTIMATOR_KINDS

    return tuple(ESTIMATOR_KINDS)


def all_cases(kinds: tuple[str, ...] | None = None) -> list[Case]:
    """paper seeds 0–4, paper-table1 seed 0 and the 200-robot swarm, each with every
    estimator."""
    kinds = estimator_kinds() if kinds is None else kinds
    cases = [Case("paper", s, {"estimator.kind": k}) for s in PAPER_SEEDS for k in kinds]
    cases += [Case("paper-table1", 0, {"estimator.kind": k}) for k in kinds]
    cases += [Case("swarm", 0, {**SWARM_OVERRIDES, "estimator.kind": k}) for k in kinds]
    return cases


# --------------------------------------------------------------------------- one run's record


def is_timing_key(key: str) -> bool:
    """Metrics that measure the machine, not the simulation (wall_time_s and its kind, the
    thread count: results do not depend on it, tests/test_threads.py)."""
    k = key.lower()
    return (
        k == "threads"
        or k.startswith("wall")
        or "elapsed" in k
        or k.endswith("_per_s")
        or "cpu_time" in k
    )


def _plain(value: Any) -> Any:
    """JSON-ready copy: numpy scalars to Python, tuples to lists, dict keys to str."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    return value


def strip_timing(metrics: dict[str, Any]) -> dict[str, Any]:
    """A plain copy of the metrics without the timing fields."""
    return {k: _plain(v) for k, v in metrics.items() if not is_timing_key(k)}


def sample_indices(size: int) -> list[int]:
    """N_SAMPLES fixed flat indices: first, last, and a multiplicative-hash spread between."""
    if size == 0:
        return []
    idx = {0, size - 1}
    idx.update((k * 2654435761) % size for k in range(1, N_SAMPLES - 1))
    return sorted(idx)


def fingerprint_array(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a)
    h = hashlib.sha256(f"{a.dtype.str}|{a.shape}|".encode())
    h.update(a.tobytes())
    flat = a.reshape(-1)
    x = flat.astype(np.float64)
    finite = x[np.isfinite(x)]
    idx = sample_indices(flat.size)
    return {
        "sha256": h.hexdigest(),
        "dtype": a.dtype.str,
        "shape": list(a.shape),
        "nan": int(np.isnan(x).sum()),
        "inf": int(np.isinf(x).sum()),
        "sum": float(finite.sum()),
        "sum_abs": float(np.abs(finite).sum()),
        "sum_sq": float(np.square(finite).sum()),
        "max_abs": float(np.abs(finite).max()) if finite.size else 0.0,
        "at": [[i, _plain(flat[i])] for i in idx],
    }


def fingerprint_series(series: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    return {name: fingerprint_array(arr) for name, arr in series.items()}


@dataclass
class Run:
    """What a test session keeps of one run: the metrics as simulate returned them (for
    fixtures such as ``paper_metrics``), the golden record (a separate copy) and the series'
    fingerprints. The arrays themselves are dropped (about 10 MB per paper run)."""

    metrics: dict[str, Any]
    golden_metrics: dict[str, Any]
    series: dict[str, dict[str, Any]]
    seconds: float


def run(scenario: str, overrides: dict[str, Any], seed: int) -> Run:
    t0 = time.perf_counter()
    result = avtflock.simulate(avtflock.load_scenario(scenario, dict(overrides)), seed=seed)
    seconds = time.perf_counter() - t0
    return Run(
        metrics=result.metrics,
        golden_metrics=strip_timing(result.metrics),
        series=fingerprint_series(result.series()),
        seconds=seconds,
    )


def record(case: Case, r: Run) -> dict[str, Any]:
    return {**case.as_json(), "metrics": r.golden_metrics, "series": r.series}


# --------------------------------------------------------------------------- comparison


def _close(a: float, b: float, rtol: float = RTOL, atol: float = ATOL) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * max(abs(a), abs(b)) + atol


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int"
    if isinstance(v, float):
        return "float"
    if isinstance(v, str):
        return "str"
    if isinstance(v, dict):
        return "dict"
    if isinstance(v, list):
        return "list"
    return type(v).__name__


def compare_metrics(golden: Any, new: Any, path: str = "") -> list[str]:
    """Differences between two metrics trees, one line each ('' when equal)."""
    where = path or "metrics"
    kg, kn = _kind(golden), _kind(new)
    if kg != kn:
        return [f"{where}: golden {golden!r} ({kg}), now {new!r} ({kn})"]
    if kg == "dict":
        out = []
        for k in sorted(golden.keys() - new.keys()):
            out.append(f"{path + '.' if path else ''}{k}: missing now (golden {golden[k]!r})")
        for k in sorted(new.keys() - golden.keys()):
            out.append(f"{path + '.' if path else ''}{k}: new key (now {new[k]!r})")
        for k in golden.keys() & new.keys():
            out += compare_metrics(golden[k], new[k], f"{path + '.' if path else ''}{k}")
        return sorted(out)
    if kg == "list":
        if len(golden) != len(new):
            return [f"{where}: length {len(golden)} → {len(new)}"]
        return [d for i, (g, n) in enumerate(zip(golden, new, strict=True)) for d in
                compare_metrics(g, n, f"{where}[{i}]")]  # fmt: skip
    if kg == "float":
        if _close(golden, new):
            return []
        rel = abs(new - golden) / max(abs(golden), abs(new), 1e-300)
        return [f"{where}: golden {golden!r}, now {new!r} (relative difference {rel:.2e})"]
    return [] if golden == new else [f"{where}: golden {golden!r}, now {new!r}"]


def compare_array(name: str, g: dict[str, Any], n: dict[str, Any]) -> tuple[bool, list[str]]:
    """(bits_equal, problems) for one array's fingerprints; problems empty means within RTOL."""
    if g["sha256"] == n["sha256"]:
        return True, []
    for key in ("dtype", "shape", "nan", "inf"):
        if g[key] != n[key]:
            return False, [f"{name}: {key} {g[key]} → {n[key]}"]
    if np.dtype(g["dtype"]).kind != "f":  # integers and bools have no rounding to forgive
        return False, [f"{name} ({g['dtype']}): values differ (Σx {g['sum']!r} → {n['sum']!r})"]
    problems = []
    scale_sum = max(g["sum_abs"], n["sum_abs"])
    scale_val = max(g["max_abs"], n["max_abs"])
    checks = [
        ("Σx", g["sum"], n["sum"], scale_sum, RTOL),
        ("Σ|x|", g["sum_abs"], n["sum_abs"], scale_sum, RTOL),
        ("Σx²", g["sum_sq"], n["sum_sq"], max(g["sum_sq"], n["sum_sq"]), 2 * RTOL),
        ("max|x|", g["max_abs"], n["max_abs"], scale_val, RTOL),
    ]
    if [i for i, _ in g["at"]] != [i for i, _ in n["at"]]:
        return False, [f"{name}: sample indices differ (size changed?)"]
    pairs = zip(g["at"], n["at"], strict=True)
    checks += [(f"x[{i}]", gv, nv, scale_val, RTOL) for (i, gv), (_, nv) in pairs]
    worst = None
    for label, gv, nv, scale, tol in checks:
        if isinstance(gv, float) and math.isnan(gv) or isinstance(nv, float) and math.isnan(nv):
            if not (math.isnan(gv) and math.isnan(nv)):
                problems.append(f"{label} {gv!r} → {nv!r}")
            continue
        dev = abs(nv - gv) / scale if scale > 0 else (0.0 if nv == gv else math.inf)
        if dev > tol:
            problems.append(f"{label} {gv!r} → {nv!r}")
            if worst is None or dev > worst:
                worst = dev
    if not problems:
        return False, []
    head = f"{name}: largest deviation {worst:.2e} of the array's scale" if worst else name
    return False, [f"{head}: " + "; ".join(problems[:4]) + (" …" if len(problems) > 4 else "")]


def compare_series(
    golden: dict[str, dict[str, Any]], new: dict[str, dict[str, Any]]
) -> tuple[list[str], list[str]]:
    """(arrays whose bits differ but are within RTOL, problems) for one run."""
    off_bits, problems = [], []
    for name in sorted(golden.keys() - new.keys()):
        problems.append(f"{name}: missing from result.series()")
    for name in sorted(new.keys() - golden.keys()):
        problems.append(f"{name}: new in result.series() (not in the golden file)")
    for name in golden.keys() & new.keys():
        same_bits, p = compare_array(name, golden[name], new[name])
        if p:
            problems += p
        elif not same_bits:
            off_bits.append(name)
    return sorted(off_bits), sorted(problems)
