"""Compiling kernels with numba so that a changed source always recompiles what depends on it.

numba's on-disk cache (``cache=True``) is keyed by a function's qualified name and
invalidated only when the file that defines the function changes. A constant or a function
imported from another module is frozen into the machine code, so editing that other module
leaves stale code running (numba issue 1833). :func:`kernel` compiles a function under a name
salted with a hash of the sources it can depend on: its own module and, transitively, every
module of the same package that module imports. Any edit of one of those files changes the
name, hence the cache entry, and the kernel is compiled afresh.

Usage::

    from avtflock._jit import kernel

    @kernel                       # njit(cache=True) with a source-salted name
    def f(x: float) -> float: ...

    @kernel(parallel=True, name="step_parallel")   # options and a base name of its own
    @kernel(_nrt=False)           # a kernel that takes arrays and allocates none (below)

Two choices made for speed (measured with ``perf`` on ``paper``: the step went from 16.8 to
≈ 10 µs, results bit for bit the same):

- ``error_model="numpy"`` for every kernel: a float division by zero gives ±inf or NaN as in
  numpy instead of raising ZeroDivisionError, so numba emits no zero test and no exception
  path around every division (13.6 → 12.1 µs of the ``paper`` step, measured once mid-change).
- ``_nrt=False`` (numba's option for code compiled without its reference-counting runtime)
  for the kernels called per robot that take arrays and allocate nothing: numba otherwise
  increments and decrements the count of each array argument at every call, two atomic
  operations per array (31 % of the ``paper`` step before). Such a kernel cannot create an
  array (numba refuses to compile it). In the step loops, NamedTuple array fields read inside
  per-robot loops are bound to local names once for the same reason.
"""

from __future__ import annotations

import ast
import hashlib
import sys
import types
import warnings
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

from numba import njit
from numba.core.errors import NumbaExperimentalFeatureWarning

from avtflock._signals import hold_signals_while_compiling

# Ctrl-C while numba compiles or loads any kernel is delivered once it has finished.
hold_signals_while_compiling()

# The estimator registry dispatches over a tuple of compiled kernels (numba.literal_unroll):
# numba calls that its "first-class function type" feature and warns at every compile.
warnings.filterwarnings(
    "ignore", message="First-class function type", category=NumbaExperimentalFeatureWarning
)

#: Hex digits of the source hash in a kernel's name.
SALT_DIGITS = 12


def _package_root(module: str) -> tuple[str, Path] | None:
    """The top-level package of ``module`` and its directory (None for a module without one)."""
    top = module.split(".")[0]
    pkg = sys.modules.get(top)
    files = getattr(pkg, "__path__", None)
    if not files:
        return None
    return top, Path(list(files)[0])


def _module_file(name: str, root: tuple[str, Path]) -> Path | None:
    top, folder = root
    if name != top and not name.startswith(top + "."):
        return None
    rel = Path(*name.split(".")[1:])
    for candidate in (folder / rel.with_suffix(".py"), folder / rel / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(path: Path, module: str) -> set[str]:
    """Absolute names of the modules ``path`` imports (relative imports resolved)."""
    package = module.rpartition(".")[0] if path.name != "__init__.py" else module
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parts = parts[: len(parts) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)  # submodules imported by name
    return names


@cache
def source_salt(module: str) -> str:
    """A hash of the sources of ``module`` and of every module of its package it imports,
    transitively (sorted by name, so the order of imports does not matter)."""
    root = _package_root(module)
    mod = sys.modules.get(module)
    own = Path(getattr(mod, "__file__", "") or "")
    if root is None or not own.is_file():
        return "0" * SALT_DIGITS
    seen: dict[str, Path] = {module: own}
    todo = [module]
    while todo:
        name = todo.pop()
        for dep in _imports(seen[name], name):
            path = _module_file(dep, root)
            if path is not None and dep not in seen and path not in seen.values():
                seen[dep] = path
                todo.append(dep)
    digest = hashlib.sha256()
    for name in sorted(seen):
        digest.update(name.encode() + b"\0" + seen[name].read_bytes() + b"\0")
    return digest.hexdigest()[:SALT_DIGITS]


def _renamed(func: Callable[..., Any], name: str) -> Callable[..., Any]:
    """A copy of ``func`` under another name (numba's cache files are named after it)."""
    copy = types.FunctionType(func.__code__, func.__globals__, name, func.__defaults__)
    copy.__qualname__ = name
    copy.__doc__ = func.__doc__
    copy.__module__ = func.__module__
    return copy


def kernel(func: Callable[..., Any] | None = None, *, name: str | None = None, **options: Any):
    """``numba.njit(cache=True, **options)`` under the name ``<name>__<source salt>``.

    ``name`` (default: the function's) lets one function be compiled twice with different
    options (a serial and a parallel build) without either loading the other's cached code.
    """

    def wrap(f: Callable[..., Any]) -> Any:
        base = name or f.__name__
        salted = _renamed(f, f"{base}__{source_salt(f.__module__)}")
        return njit(cache=True, **{"error_model": "numpy", **options})(salted)

    return wrap(func) if func is not None else wrap
