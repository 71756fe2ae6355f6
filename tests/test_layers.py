"""Convention tests: one-way imports between the packages, matplotlib and argument parsing
confined, kernels free of I/O, private modules named with ``_``.

The package tree is the layer diagram (lower number = lower layer; a unit may import only
units of strictly lower layers, or modules of its own package)::

    0  errors, _signals       exceptions; Ctrl-C held back over steps that must not be cut
    0.5  _jit                 numba compilation with source-salted cache names (and Ctrl-C
                              held while numba compiles)
    1  model/                 geometry, obstacles, flocking law, unicycle, reference
    2  sensing/, estimation/  ranging and noise; AVT, range filters, multilateration, EKF,
                              bounds, estimator registry (side by side: they do not import
                              each other)
    2.5  onboard/             what one robot runs (its estimator, flocking law and offset
                              point, on what it senses and hears) and the scenario's
                              parameters as the kernels' records
    3  sim/                   scenario, engine, the compiled step loop, results, metrics
    4  io/                    TOML config, built-in scenarios, run directories, export
    5  experiments/           sweeps and comparisons
    6  viz/                   figures, animation, report
    6.5  envs/                reinforcement learning: the PettingZoo environment and its
                              Gymnasium single-robot wrapper (the rl extra)
    7  cli                    the command line
    8  __init__               the curated public API
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "avtflock"

LAYERS = {
    "errors": 0,
    "_signals": 0,
    "_jit": 0.5,
    "model": 1,
    "sensing": 2,
    "estimation": 2,
    "onboard": 2.5,
    "sim": 3,
    "io": 4,
    "experiments": 5,
    "viz": 6,
    "envs": 6.5,
    "cli": 7,
    "__init__": 8,
}
# Data, not code: the built-in scenario files.
DATA = {"scenarios"}
# The only package that may import matplotlib (figures and videos).
MATPLOTLIB_OK = {"viz"}
# Pure numerical kernels: no I/O of any kind.
KERNEL_UNITS = {"model", "sensing", "estimation"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    package = ".".join(("avtflock", *path.relative_to(SRC).parent.parts))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
            if base == "avtflock":
                names.update(f"avtflock.{a.name}" for a in node.names)  # from avtflock import X
    return names


def _unit(path: Path) -> str:
    """The layer unit of a source file: its top-level package or module under avtflock."""
    rel = path.relative_to(SRC)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _modules() -> list[Path]:
    return sorted(p for p in SRC.rglob("*.py") if _unit(p) not in DATA)


def _id(path: Path) -> str:
    return str(path.relative_to(SRC).with_suffix(""))


def test_every_unit_has_a_layer():
    missing = sorted({_unit(p) for p in _modules()} - set(LAYERS))
    assert not missing, f"add these packages or modules to LAYERS: {missing}"


def test_the_tree_has_the_layers_and_nothing_flat_beyond_them():
    flat = sorted(p.stem for p in SRC.glob("*.py"))
    assert flat == sorted(["__init__", "_jit", "_signals", "errors"])
    packages = sorted(p.parent.name for p in SRC.glob("*/__init__.py"))
    assert packages == sorted(set(LAYERS) - {"__init__", "_jit", "_signals", "errors"} | DATA)


def test_private_modules_start_with_an_underscore_and_public_ones_are_documented():
    """Every module has a docstring (the first thing a reader sees); a private module (_x)
    is not imported from outside its own package, except by tests."""
    for path in _modules():
        assert ast.get_docstring(ast.parse(path.read_text())) or path.name == "__init__.py", (
            f"{_id(path)} has no module docstring"
        )
    for path in _modules():
        own = path.relative_to(SRC).parts[0]
        for name in _imports(path):
            parts = name.split(".")
            if len(parts) >= 3 and parts[2].startswith("_") and parts[1] != own:
                raise AssertionError(f"{_id(path)} imports the private module {name}")


@pytest.mark.parametrize("path", _modules(), ids=_id)
def test_imports_only_go_down(path: Path):
    own_unit = _unit(path)
    own = LAYERS[own_unit]
    for name in _imports(path):
        if not name.startswith("avtflock"):
            continue
        parts = name.split(".")
        target = parts[1] if len(parts) > 1 else "__init__"
        if target in DATA or target == own_unit:
            continue
        assert LAYERS[target] < own, f"{_id(path)} (layer {own}) imports {name} ({LAYERS[target]})"


@pytest.mark.parametrize(
    "pair", [("sensing", "estimation"), ("estimation", "sensing")], ids=lambda p: "→".join(p)
)
def test_sensing_and_estimation_sit_side_by_side(pair):
    a, b = pair
    for path in (SRC / a).rglob("*.py"):
        assert not any(n.startswith(f"avtflock.{b}") for n in _imports(path)), _id(path)


@pytest.mark.parametrize("path", _modules(), ids=_id)
def test_matplotlib_only_in_viz_and_parsing_only_in_cli(path: Path):
    imports = _imports(path)
    if _unit(path) not in MATPLOTLIB_OK:
        assert not any(i.startswith("matplotlib") for i in imports), _id(path)
    if _unit(path) != "cli":
        assert not any(i.split(".")[0] in {"typer", "argparse", "click"} for i in imports), _id(
            path
        )


def test_kernels_do_no_io():
    for path in _modules():
        if _unit(path) not in KERNEL_UNITS:
            continue
        text = path.read_text()
        for bad in ("open(", "print(", "np.random.seed", "import os", "pathlib"):
            assert bad not in text, f"{_id(path)} uses {bad!r}"
