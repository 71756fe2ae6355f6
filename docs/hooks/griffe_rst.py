"""Griffe extension: read avtflock's reStructuredText-flavoured docstrings as Markdown.

The docstrings are NumPy-style (griffe parses their sections) but use a few reST idioms
that Markdown would print literally. This extension rewrites, in the docs only (the sources
are not changed):

- Sphinx roles ``:class:`~a.b.C```, ``:func:``, ``:mod:``, ``:data:``, ... → an optional
  cross-reference: a link when the target is documented on the site, plain code otherwise
  (so an undocumented target never breaks ``mkdocs build --strict``);
- reST double-backtick literals ````x```` → Markdown ```x```;
- a paragraph ending in ``::`` followed by an indented block → ``:`` and a fenced code block;
- reST "simple tables" (rows of ``=====  ====``) → a fenced text block, so their columns
  stay aligned.
"""

from __future__ import annotations

import html
import re
import textwrap
from typing import Any

from griffe import Extension, Object

ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|data|attr|exc|obj|const):`(~?)([^`<>]+?)`")
LITERAL = re.compile(r"``(.+?)``")
TABLE_RULE = re.compile(r"^\s*=+(?:\s+=+)+\s*$")


#: First components of role targets that are already absolute (others are relative to the
#: docstring's module, as Sphinx reads them).
ABSOLUTE = {
    "avtflock",
    "numpy",
    "np",
    "scipy",
    "matplotlib",
    "pandas",
    "dask",
    "pydantic",
    "numba",
    "fcntl",
    "os",
    "signal",
    "pathlib",
    "typing",
    "dataclasses",
    "enum",
    "collections",
    "concurrent",
    "multiprocessing",
    "warnings",
    "json",
    "math",
}


def _role(match: re.Match[str], module: str = "") -> str:
    _, tilde, target = match.groups()
    target = target.strip()
    label = target.rsplit(".", 1)[-1] if tilde else target
    if module and target.split(".")[0] not in ABSOLUTE:
        target = f"{module}.{target}"
    if match.group(1) in ("func", "meth"):
        label += "()"
    ident = html.escape(target, quote=True)
    return f'<autoref identifier="{ident}" optional><code>{html.escape(label)}</code></autoref>'


def _literal_blocks(lines: list[str]) -> list[str]:
    """``text::`` + indented block → ``text:`` + fenced block; reST tables → fenced text."""
    out: list[str] = []
    i = 0
    fence = False
    while i < len(lines):
        line = lines[i]
        if line.lstrip().startswith("```"):
            fence = not fence
            out.append(line)
            i += 1
            continue
        if fence:
            out.append(line)
            i += 1
            continue
        if TABLE_RULE.match(line):  # a reST simple table: up to its closing rule + blank line
            indent = line[: len(line) - len(line.lstrip())]
            block = [line]
            i += 1
            rules = 1
            while i < len(lines):
                block.append(lines[i])
                if TABLE_RULE.match(lines[i]):
                    rules += 1
                    if rules >= 3:
                        i += 1
                        break
                i += 1
            out += [f"{indent}```text", *block, f"{indent}```"]
            continue
        if line.rstrip().endswith("::") and not line.strip().startswith(".."):
            stripped = line.rstrip()
            head = stripped[:-2].rstrip()
            out.append(head + ":" if head else "")
            base = len(line) - len(line.lstrip())
            j = i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            block: list[str] = []
            while j < len(lines) and (
                not lines[j].strip() or len(lines[j]) - len(lines[j].lstrip()) > base
            ):
                block.append(lines[j])
                j += 1
            while block and not block[-1].strip():
                block.pop()
            if block:
                body = textwrap.dedent("\n".join(block)).splitlines()
                pad = " " * base
                out += ["", f"{pad}```", *[pad + b if b else "" for b in body], f"{pad}```", ""]
                i = j
                continue
            i += 1
            continue
        out.append(line)
        i += 1
    return out


SECTION_RULE = re.compile(r"^-{3,}\s*$")
ITEM_LINE = re.compile(r"^\*{0,2}[\w.]+(?:\s*,\s*\*{0,2}[\w.]+)*\s*(?::.*)?$")
ITEM_SECTIONS = {"parameters", "other parameters", "attributes"}


def _lift_prose(lines: list[str]) -> list[str]:
    """Move a prose paragraph written after the items of a Parameters/Attributes section to
    just above the section: NumPy style has no place for it there, and griffe would read its
    first word as a parameter name."""
    i = 0
    while i + 1 < len(lines):
        if lines[i].strip().lower() in ITEM_SECTIONS and SECTION_RULE.match(lines[i + 1]):
            start = i
            j = i + 2
            while j < len(lines):
                if j + 1 < len(lines) and SECTION_RULE.match(lines[j + 1]) and lines[j].strip():
                    break  # the next section
                line = lines[j]
                if line.strip() and not line[0].isspace() and not lines[j - 1].strip():
                    if not ITEM_LINE.match(line.strip()):  # prose at item level
                        k = j
                        while k < len(lines) and lines[k].strip():
                            k += 1
                        para = lines[j:k]
                        del lines[j:k]
                        lines[start:start] = [*para, ""]
                        start += len(para) + 1
                        j += len(para) + 1
                        continue
                j += 1
            i = start + 2
        else:
            i += 1
    return lines


def rst_to_markdown(text: str, module: str = "") -> str:
    lines = _literal_blocks(_lift_prose(text.splitlines()))
    converted: list[str] = []
    fence = False
    for line in lines:
        if line.lstrip().startswith("```"):
            fence = not fence
            converted.append(line)
            continue
        if not fence:
            line = ROLE.sub(lambda m: _role(m, module), line)
            line = LITERAL.sub(r"`\1`", line)
        converted.append(line)
    return "\n".join(converted)


class RstToMarkdown(Extension):
    """Rewrite every docstring of the loaded package (see the module docstring)."""

    def on_package(self, *, pkg: Object, **kwargs: Any) -> None:
        self._walk(pkg, set())

    def _walk(self, obj: Object, seen: set[int]) -> None:
        if id(obj) in seen:
            return
        seen.add(id(obj))
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value, obj.module.path)
        for member in obj.members.values():
            if not member.is_alias:
                self._walk(member, seen)
