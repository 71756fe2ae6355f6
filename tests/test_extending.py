"""docs/extending.md, done word for word: a toy estimator added to a copy of the package as
the page says (its two code blocks, taken from the page) runs through ``simulate``.

The copy is compiled afresh in a subprocess (about a minute: the loop's numba cache is
keyed by the sources, which changed).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "extending.md"


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _apply_the_page(package: Path) -> None:
    """Write the module and edit the registry exactly as docs/extending.md says."""
    module, registration = _python_blocks(DOC.read_text(encoding="utf-8"))[:2]
    first = module.splitlines()[0]
    assert first.startswith("# src/avtflock/"), first
    (package.parent / first[2:].strip().removeprefix("src/")).write_text(module)
    lines = registration.splitlines()
    imp = next(x for x in lines if x.endswith("# registry: import")).split("#")[0].rstrip()
    entry = next(x for x in lines if "# registry: entry" in x).split("#")[0].rstrip()
    registry = package / "estimation" / "registry.py"
    text = registry.read_text().splitlines()
    last_import = max(i for i, x in enumerate(text) if x.startswith("from avtflock.estimation"))
    text.insert(last_import + 1, imp)
    start = next(i for i, x in enumerate(text) if x.startswith("ESTIMATORS"))
    close = next(i for i in range(start, len(text)) if text[i] == ")")
    text.insert(close, entry)
    registry.write_text("\n".join(text) + "\n")


SCRIPT = textwrap.dedent(
    """
    import json, sys, warnings
    import numpy as np
    import avtflock
    from avtflock.estimation import registry
    from avtflock.io.config import ScenarioError
    warnings.simplefilter("ignore")
    base = {"simulation.duration": 12.0, "simulation.settle_time": 0.0,
            "simulation.record_dt": 0.02}
    out = {"kinds": list(registry.ESTIMATOR_KINDS)}
    runs = {}
    for kind, extra in (("ewma", {"estimator.ewma.weight": 0.3}), ("raw", {})):
        sc = avtflock.load_scenario("paper", {**base, "estimator.kind": kind, **extra})
        r = avtflock.simulate(sc, seed=0)
        runs[kind] = r
        out[kind] = r.metrics["position_rmse_m"]["6"]
    r = runs["ewma"]
    np.save(sys.argv[1] + "/measured.npy", r.range_measured[:, 5])
    np.save(sys.argv[1] + "/filtered.npy", r.range_filtered[:, 5])
    try:
        avtflock.load_scenario("paper", {"estimator.kind": "ewma", "estimator.ewma.weight": 2})
        out["error"] = None
    except ScenarioError as exc:
        out["error"] = str(exc)
    print(json.dumps(out))
    """
)


def test_a_toy_estimator_added_as_the_page_says_runs_through_simulate(tmp_path):
    package = tmp_path / "src" / "avtflock"
    shutil.copytree(
        ROOT / "src" / "avtflock", package, ignore=shutil.ignore_patterns("__pycache__")
    )
    _apply_the_page(package)
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "src")}
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["kinds"][-1] == "ewma" and "avt" in out["kinds"]
    # The toy filter smooths the ranges: the GPS-denied robot's estimate beats raw ranges.
    assert np.isfinite(out["ewma"]) and out["ewma"] < out["raw"]
    # Its parameter is validated at load, with the key and the bound.
    assert out["error"] is not None and "estimator.ewma.weight" in out["error"]
    # The recorded filtered ranges are the EWMA of the readings, recomputed here.
    measured = np.load(tmp_path / "measured.npy")
    filtered = np.load(tmp_path / "filtered.npy")
    checked = 0
    for j in range(measured.shape[1]):
        readings = measured[:, j]
        steps = np.flatnonzero(np.isfinite(readings))
        if steps.size < 50 or np.any(np.diff(steps[:200]) != 1):
            continue  # a channel read at every step from its start (no restart in between)
        r = readings[steps[0]]
        for k in steps[:200]:
            r = readings[k] if k == steps[0] else r + 0.3 * (readings[k] - r)
            assert filtered[k, j] == r or abs(filtered[k, j] - r) < 1e-12
            checked += 1
    assert checked >= 200
