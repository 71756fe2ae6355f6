"""Convention tests: one-way imports between layers, matplotlib and argument parsing confined."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "avtflock"

# Lower number = lower layer. A module may import only modules of strictly lower layers.
# Leaves (layer 1) must not import each other: they sit side by side over geometry.
LAYERS = {
    "errors": 0,
    "_jit": 0,
    "geometry": 0,
    "avt": 1,
    "sensing": 1,
    "multilateration": 1,
    "obstacles": 1,
    "unicycle": 1,
    "reference": 1,
    "noise": 1,
    "bounds": 1,
    "rangefilters": 1,
    "ekf": 1,
    "flocking": 2,
    "compiled": 2,
    "scenario": 3,
    "staging": 3,
    "results": 4,
    "metrics": 5,
    "engine": 6,
    "config": 7,
    "rundir": 8,
    "sweep": 9,
    "plots": 10,
    "animate": 10,
    "export": 10,
    "report": 11,
    "compare": 11,
    "cli": 12,
    "__init__": 13,
}
# The only modules that may import matplotlib (figures and videos).
MATPLOTLIB_OK = {"plots", "animate"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module == "avtflock":
            names.update(f"avtflock.{a.name}" for a in node.names)  # from avtflock import X
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def _modules() -> list[Path]:
    return sorted(p for p in SRC.glob("*.py"))


def test_every_module_has_a_layer():
    missing = [p.stem for p in _modules() if p.stem not in LAYERS]
    assert not missing, f"add these modules to LAYERS: {missing}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.stem)
def test_imports_only_go_down(path: Path):
    own = LAYERS[path.stem]
    for name in _imports(path):
        if not name.startswith("avtflock"):
            continue
        target = name.split(".")[1] if "." in name else "__init__"
        if target == "scenarios":
            continue
        assert LAYERS[target] < own, (
            f"{path.stem} (layer {own}) imports {target} ({LAYERS[target]})"
        )


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.stem)
def test_matplotlib_only_in_plots_and_parsing_only_in_cli(path: Path):
    imports = _imports(path)
    if path.stem not in MATPLOTLIB_OK:
        assert not any(i.startswith("matplotlib") for i in imports), path.stem
    if path.stem != "cli":
        assert not any(i.split(".")[0] in {"typer", "argparse", "click"} for i in imports), (
            path.stem
        )


def test_kernels_do_no_io():
    for stem, layer in LAYERS.items():
        # _jit reads the package's own source files to name cache entries: compile-time
        # plumbing under the kernels, not a kernel.
        if layer > 2 or stem == "_jit":
            continue
        text = (SRC / f"{stem}.py").read_text()
        for bad in ("open(", "print(", "np.random.seed", "import os", "pathlib"):
            assert bad not in text, f"{stem} uses {bad!r}"
