"""numba's on-disk cache never runs stale code (issue 10): a kernel's cache entry is named
after a hash of every source it can depend on, so editing a constant in another module
recompiles it. Checked in fresh processes on a throw-away package, next to plain
``njit(cache=True)``, which keeps the stale value (numba issue 1833) — so the test can fail."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from helpers import SRC

KERNELS = """
from numba import njit

from avtflock._jit import kernel
from pkgx.consts import VALUE


@kernel
def salted() -> float:
    return VALUE


@njit(cache=True)
def plain() -> float:
    return VALUE
"""


def _values(root: Path) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": f"{root}{os.pathsep}{SRC}"}
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run(
        [sys.executable, "-c", "import pkgx.kern as k; print(k.salted(), k.plain())"],
        capture_output=True,
        text=True,
        env=env,
        check=True,
        timeout=300,
    ).stdout.split()
    return float(out[0]), float(out[1])


def test_editing_an_imported_constant_recompiles_the_kernel(tmp_path):
    pkg = tmp_path / "pkgx"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "consts.py").write_text("VALUE = 1.0\n")
    (pkg / "kern.py").write_text(textwrap.dedent(KERNELS))
    assert _values(tmp_path) == (1.0, 1.0)
    assert list((pkg / "__pycache__").glob("kern.salted__*.nbi"))  # it did use the cache
    (pkg / "consts.py").write_text("VALUE = 2.0\n")
    salted, plain = _values(tmp_path)
    assert salted == 2.0  # recompiled with the new constant
    assert plain == 1.0  # plain njit(cache=True): the stale machine code (why _jit exists)


def test_salt_covers_the_modules_imported_from_the_package():
    from avtflock import _jit
    from avtflock.sim import _loop as compiled

    salt = _jit.source_salt("avtflock.sim._loop")
    assert compiled.run_chunk.py_func.__name__ == f"run_chunk_serial__{salt}"
    assert compiled.run_chunk_parallel.py_func.__name__ == f"run_chunk_parallel__{salt}"
    assert len(salt) == _jit.SALT_DIGITS
    assert _jit.source_salt("avtflock.estimation.ekf") != salt
