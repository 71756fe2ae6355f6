"""MkDocs hook: pages made at build time from files that live elsewhere.

- ``readme.md``: the repository's README.md (the front door), with its ``docs/...`` links
  and images made relative to the site, so pages can link to its sections.
- ``tutorials/NN_name.md``: one page per tutorial script ``docs/tutorials/NN_name.py``
  (jupytext "percent" format): markdown cells as text, code cells as Python blocks. The
  scripts run in the test suite (tests/test_tutorials.py), not during the build.
- ``reference/api.md``: the public API, from the ``_EXPORTS`` table of
  ``src/avtflock/__init__.py`` (what ``import avtflock`` offers): a table of the names and
  their modules, then each name documented from its docstring by mkdocstrings.

And links to ``../README.md#section`` in any page (they work on GitHub and in an editor)
are pointed at the site's README page.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import jupytext
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
INIT = ROOT / "src" / "avtflock" / "__init__.py"
TUTORIALS = ROOT / "docs" / "tutorials"


def exports() -> dict[str, str]:
    """``_EXPORTS`` of avtflock/__init__.py, read without importing the package."""
    tree = ast.parse(INIT.read_text(encoding="utf-8"))
    for node in tree.body:
        target = node.targets[0] if isinstance(node, ast.Assign) else getattr(node, "target", None)
        if isinstance(target, ast.Name) and target.id == "_EXPORTS":
            return ast.literal_eval(node.value)
    raise RuntimeError(f"{INIT}: no _EXPORTS table")


def api_page() -> str:
    by_module: dict[str, list[str]] = {}
    for name, module in exports().items():
        by_module.setdefault(module, []).append(name)
    lines = [
        "# Public API",
        "",
        "Everything below is importable from the top-level package (`import avtflock`; "
        "`avtflock.simulate`, `avtflock.load_scenario`, ...): this page is generated from the "
        "`_EXPORTS` table of `avtflock/__init__.py`, so it lists exactly what the package "
        "exports. The names are imported at first use, so `import avtflock` stays fast.",
        "",
        "```python",
        "import avtflock",
        'scenario = avtflock.load_scenario("paper", overrides={"estimator.kind": "raw"})',
        "result = avtflock.simulate(scenario, seed=0)",
        'result.metrics["position_rmse_m"]',
        "```",
        "",
        "The modules these names come from, with everything else they hold, are documented "
        "under *Modules* (one page per layer of the package: [sim](sim.md), [io](io.md), "
        "[estimation](estimation.md), [experiments](experiments.md), "
        "[model and sensing](model.md), [viz](viz.md)).",
        "",
        "| name | defined in |",
        "|---|---|",
    ]
    for module in by_module:
        for name in by_module[module]:
            lines.append(f"| [`avtflock.{name}`][avtflock.{name}] | [`{module}`][{module}] |")
    lines.append("")
    names = [name for module in by_module for name in by_module[module]]
    lines += [
        "::: avtflock",
        "    options:",
        "      show_root_heading: false",
        "      show_root_toc_entry: false",
        "      show_submodules: false",
        "      heading_level: 2",
        "      members_order: alphabetical",
        f"      members: {names!r}",
        "",
    ]
    return "\n".join(lines)


def readme_page() -> str:
    text = README.read_text(encoding="utf-8")
    text = re.sub(r"\]\(docs/", "](", text)  # docs/x.png and docs/x.md as seen from docs/
    note = (
        "!!! note\n"
        "    This page is the repository's `README.md`, included as it is: the project's "
        "front door. The other pages of this site go into each topic; they link back to the "
        "README's sections.\n\n"
    )
    title, _, rest = text.partition("\n")
    return f"{title}\n\n{note}{rest}"


def tutorial_page(path: Path) -> str:
    notebook = jupytext.reads(path.read_text(encoding="utf-8"), fmt="py:percent")
    parts: list[str] = []
    for i, cell in enumerate(notebook.cells):
        source = cell.source.strip("\n")
        if not source:
            continue
        if cell.cell_type == "markdown":
            parts.append(source)
            if i == 0:
                parts.append(
                    f'!!! info "Run it yourself"\n'
                    f"    This page is the script [`docs/tutorials/{path.name}`]({path.name}), "
                    f'a [jupytext](https://jupytext.readthedocs.io) "percent" notebook. Run it '
                    f"with `.venv/bin/python docs/tutorials/{path.name}` (it writes its files "
                    f"into the current directory), or open it as a notebook with "
                    f"`jupytext --to notebook docs/tutorials/{path.name}`. The test suite runs "
                    f"it (`tests/test_tutorials.py`), so what it shows works."
                )
        else:
            parts.append(f"```python\n{source}\n```")
    return "\n\n".join(parts) + "\n"


def on_files(files: Files, config) -> Files:
    files.append(File.generated(config, "readme.md", content=readme_page()))
    files.append(File.generated(config, "reference/api.md", content=api_page()))
    for script in sorted(TUTORIALS.glob("[0-9][0-9]_*.py")):
        files.append(
            File.generated(config, f"tutorials/{script.stem}.md", content=tutorial_page(script))
        )
    return files


LINK = re.compile(r"(\]\()([^)#\s]+)((?:#[^)\s]*)?\))")


def on_page_markdown(markdown: str, page, config, files) -> str:
    """Links to the repository's README.md (``../README.md#section``, which work on GitHub
    and in an editor) point at the README page of the site."""
    here = (Path(config.docs_dir) / page.file.src_uri).parent
    depth = len(Path(page.file.src_uri).parent.parts)

    def fix(match: re.Match[str]) -> str:
        target = match.group(2)
        if "://" in target or not target.endswith("README.md"):
            return match.group(0)
        if (here / target).resolve() != README:
            return match.group(0)
        return f"{match.group(1)}{'../' * depth}readme.md{match.group(3)}"

    return LINK.sub(fix, markdown)


def on_config(config):
    # Tutorial sources and docs pages also rebuild `mkdocs serve` when edited.
    config.watch.append(str(README))
    config.watch.append(str(ROOT / "src" / "avtflock"))
    return config
