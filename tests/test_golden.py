"""Behaviour unchanged (issue 10): every case of ``tests/golden/results.json`` — every estimator
on ``paper`` seeds 0–4, ``paper-table1`` seed 0 and a 200-robot, 20 s ``swarm`` — rerun and
compared with the stored metrics and time-series fingerprints (rules in ``golden_cases``).

Bit-identical series pass; series whose bits differ but whose checksums agree to 1e-12 pass
with a ``GoldenBitsDiffer`` warning (expected on another CPU or after an operation-order
change, which the commit must say); anything else fails naming the case and the arrays.
Regenerate the file only for an intended result change: ``scripts/make_golden.py``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from golden_cases import (
    RTOL,
    Case,
    GoldenBitsDiffer,
    all_cases,
    compare_array,
    compare_metrics,
    compare_series,
    estimator_kinds,
    fingerprint_array,
)

GOLDEN = Path(__file__).parent / "golden" / "results.json"
RECORDS = json.loads(GOLDEN.read_text())["cases"]
REGENERATE = "scripts/make_golden.py (only for an intended result change, said in the commit)"


def test_golden_file_covers_every_case():
    """The file holds exactly the cases golden_cases.all_cases() lists — in particular every
    estimator the package offers (a new one: ``scripts/make_golden.py --missing``)."""
    stored = [r["id"] for r in RECORDS]
    wanted = [c.id for c in all_cases()]
    assert sorted(set(wanted) - set(stored)) == [], f"not in the golden file; run {REGENERATE}"
    assert sorted(set(stored) - set(wanted)) == [], "stale cases in the golden file"
    kinds = {r["overrides"]["estimator.kind"] for r in RECORDS}
    assert set(estimator_kinds()) <= kinds


def test_comparison_rules():
    """The comparator itself: equal bits pass; a rounding-sized change passes as "bits
    differ"; a real change, a NaN moved or an integer changed fails; metrics compare NaN as
    equal and types strictly (through JSON, as the golden file is read)."""
    a = np.random.default_rng(0).normal(size=(300, 6, 2))
    a[3, 2, 1] = np.nan
    golden = json.loads(json.dumps(fingerprint_array(a)))
    assert compare_array("a", golden, fingerprint_array(a.copy())) == (True, [])
    assert compare_array("a", golden, fingerprint_array(a * (1 + 1e-14))) == (False, [])
    b = a.copy()
    b[-1, -1, -1] += 1e-7
    assert compare_array("a", golden, fingerprint_array(b))[1]
    b = a.copy()
    b[4, 2, 1] = np.nan
    assert compare_array("a", golden, fingerprint_array(b))[1] == ["a: nan 1 → 2"]
    m = np.zeros((10, 3), np.int8)
    g_int = fingerprint_array(m)
    m[1, 1] = 1
    assert compare_array("m", g_int, fingerprint_array(m))[1]

    metrics = {"x": 0.1, "d": {"3": float("nan")}, "n": 6, "b": False, "s": "avt", "z": None}
    assert compare_metrics(json.loads(json.dumps(metrics)), metrics) == []
    assert compare_metrics(metrics, {**metrics, "x": 0.1 * (1 + 1e-13)}) == []
    changed = {**metrics, "x": 0.1 * (1 + 1e-9), "n": 6.0, "b": 0, "w": 1}
    assert len(compare_metrics(metrics, changed)) == 4


@pytest.mark.golden  # ~50 full runs: `pytest -m "not golden"` skips them while iterating
@pytest.mark.parametrize("rec", RECORDS, ids=[r["id"] for r in RECORDS])
def test_same_results_as_golden(rec, simulated):
    case = Case.from_json(rec)
    run = simulated(case.scenario, case.overrides, case.seed)
    problems = [f"metric {d}" for d in compare_metrics(rec["metrics"], run.golden_metrics)]
    off_bits, series_problems = compare_series(rec["series"], run.series)
    problems += [f"series {p}" for p in series_problems]
    if problems:
        pytest.fail(
            f"{case.id}: results differ from tests/golden/results.json "
            f"(overrides {case.overrides}, seed {case.seed}):\n  " + "\n  ".join(problems),
            pytrace=False,
        )
    if off_bits:
        warnings.warn(
            GoldenBitsDiffer(
                f"{case.id}: bits differ from the golden file in {', '.join(off_bits)}, but "
                f"every checksum is within {RTOL:g} of the array's scale"
            ),
            stacklevel=1,
        )
