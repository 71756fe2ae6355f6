"""The documentation site builds: ``mkdocs build --strict`` (no broken link, anchor or
cross-reference, every docstring page renders), offline, and covers the public API.

Needs the docs extra (mkdocs-material, mkdocstrings-python, jupytext); skipped with the
reason when it is not installed (``make docs`` installs it).
"""

from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS_PACKAGES = ("mkdocs", "material", "mkdocstrings", "mkdocstrings_handlers.python", "jupytext")


def _missing() -> list[str]:
    out = []
    for name in DOCS_PACKAGES:
        try:
            found = importlib.util.find_spec(name) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            out.append(name)
    return out


pytestmark = pytest.mark.skipif(
    bool(_missing()),
    reason=f"docs extra not installed (missing {', '.join(_missing())}): "
    'pip install -e ".[docs]" or make docs',
)


def _exports() -> dict[str, str]:
    tree = ast.parse((ROOT / "src" / "avtflock" / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "_EXPORTS":
            return ast.literal_eval(node.value)
    raise AssertionError("no _EXPORTS in avtflock/__init__.py")


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"mkdocs build --strict failed:\n{done.stderr[-6000:]}"
    return out


def test_build_strict(site):
    for page in (
        "index.html",
        "getting-started.html",
        "paper.html",
        "scenarios.html",
        "estimators.html",
        "real-data.html",
        "sweeps.html",
        "seeing-a-run.html",
        "extending.html",
        "readme.html",
        "reference/api.html",
    ):
        assert (site / page).is_file(), page


def test_api_page_covers_the_exports(site):
    html = (site / "reference" / "api.html").read_text(encoding="utf-8")
    missing = [name for name in _exports() if f'id="avtflock.{name}"' not in html]
    assert not missing, f"public names not documented on reference/api.html: {missing}"


def test_tutorial_pages(site):
    scripts = sorted((ROOT / "docs" / "tutorials").glob("[0-9][0-9]_*.py"))
    assert scripts
    for script in scripts:
        page = site / "tutorials" / f"{script.stem}.html"
        assert page.is_file(), page
        html = page.read_text(encoding="utf-8")
        assert "Run it yourself" in html and 'class="highlight"' in html, page
        assert (site / "tutorials" / script.name).is_file()  # the script, to download


def test_offline(site):
    """No page loads anything from the network (web fonts, CDN scripts)."""
    for page in site.rglob("*.html"):
        html = page.read_text(encoding="utf-8")
        assert "fonts.googleapis.com" not in html, page
        for tag in ('<script src="http', '<link href="http', '<script src="//'):
            assert tag not in html, (page, tag)
