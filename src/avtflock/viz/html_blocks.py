"""Blocks of self-contained HTML pages: the page itself, tables, embedded PNGs, plotly figures.

:func:`html_page` turns a title and ``(heading, html)`` sections into a complete page (its
style inline, plotly.js inlined once in the head when asked, so that it needs no network to
be viewed); :func:`table_html`, :func:`image_html` (a PNG as a base64 ``data:`` URI) and
:func:`plotly_html` make section bodies; :func:`escape` makes plain text safe in them. The
run report (:mod:`avtflock.viz.report`) is built from these; so can pages of comparisons or
sweeps be.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1d1d1f;
       margin: 0; background: #f6f7f9; line-height: 1.45; }
header { background: #233044; color: #fff; padding: 18px 32px; }
header h1 { margin: 0; font-size: 1.6em; }
header p { margin: 4px 0 0; color: #c9d3e0; }
nav { padding: 8px 32px; background: #e8ecf1; font-size: 0.95em; }
nav a { margin-right: 16px; color: #233044; }
main { max-width: 1180px; margin: 0 auto; padding: 8px 24px 40px; }
section { background: #fff; border-radius: 8px; padding: 8px 24px 20px; margin: 18px 0;
          box-shadow: 0 1px 3px rgba(0,0,0,0.08); }
h2 { font-size: 1.3em; border-bottom: 1px solid #e1e4e8; padding-bottom: 6px; }
table { border-collapse: collapse; margin: 8px 0; font-size: 0.95em; }
th, td { text-align: left; padding: 5px 12px; border-bottom: 1px solid #eceff3;
         vertical-align: top; }
th { background: #f2f4f7; }
td.value { font-family: ui-monospace, Menlo, Consolas, monospace; white-space: nowrap; }
td.meaning { color: #444; }
figure { margin: 16px 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eceff3; }
figcaption { color: #555; font-size: 0.9em; }
pre { background: #f6f8fa; padding: 12px; overflow: auto; white-space: pre-wrap;
      font-size: 0.85em; border: 1px solid #eceff3; }
.muted { color: #666; }
footer { text-align: center; color: #777; font-size: 0.85em; padding: 16px; }
"""


def escape(text: object) -> str:
    """HTML-escape ``str(text)`` (quotes included)."""
    return html.escape(str(text), quote=True)


def _anchor(heading: str) -> str:
    slug = "".join(c if c.isalnum() else "-" for c in heading.lower()).strip("-")
    return "sec-" + ("-".join(p for p in slug.split("-") if p) or "section")


def html_page(
    title: str,
    sections: Sequence[tuple[str, str]],
    *,
    subtitle: str = "",
    plotly: bool = False,
    footer: str | None = None,
) -> str:
    """A complete, self-contained HTML page.

    Parameters
    ----------
    title : str
        Page title and top heading (plain text, escaped).
    sections : sequence of (heading, html)
        Each becomes a ``<section>`` with an ``<h2>`` (plain text, escaped) and the given
        body (HTML, inserted as is); a navigation bar links to every heading.
    subtitle : str
        A line under the title (plain text).
    plotly : bool
        Inline plotly.js once in the head (needed by :func:`plotly_html` bodies).
    footer : str, optional
        Plain text at the bottom; default "made by avtflock" with the time.
    """
    anchors: list[str] = []
    for heading, _ in sections:
        a = _anchor(heading)
        while a in anchors:
            a += "-x"
        anchors.append(a)
    nav = " ".join(
        f'<a href="#{a}">{escape(h)}</a>' for a, (h, _) in zip(anchors, sections, strict=True)
    )
    body = "\n".join(
        f'<section id="{a}">\n<h2>{escape(h)}</h2>\n{content}\n</section>'
        for a, (h, content) in zip(anchors, sections, strict=True)
    )
    script = ""
    if plotly:
        from plotly.offline import get_plotlyjs

        # "</script" cannot appear inside an inline script; plotly.js does not contain it,
        # but guard anyway so that the page can never break.
        script = "<script>" + get_plotlyjs().replace("</script", "<\\/script") + "</script>"
    if footer is None:
        footer = f"made by avtflock on {datetime.now(UTC):%Y-%m-%d %H:%M} UTC"
    sub = f"<p>{escape(subtitle)}</p>" if subtitle else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{escape(title)}</title>\n<style>{_CSS}</style>\n{script}\n</head>\n<body>\n"
        f"<header><h1>{escape(title)}</h1>{sub}</header>\n<nav>{nav}</nav>\n"
        f"<main>\n{body}\n</main>\n<footer>{escape(footer)}</footer>\n</body>\n</html>\n"
    )


def table_html(
    rows: Sequence[Sequence[str]],
    header: Sequence[str] | None = None,
    *,
    classes: Sequence[str] | None = None,
    table_id: str | None = None,
) -> str:
    """A ``<table>``; cells are HTML (escape plain text first with :func:`escape`).

    ``classes`` gives one CSS class per column (e.g. ``"value"``, ``"meaning"``).
    """
    cls = list(classes or [])

    def cell(tag: str, k: int, content: str) -> str:
        c = f' class="{cls[k]}"' if k < len(cls) and cls[k] else ""
        return f"<{tag}{c}>{content}</{tag}>"

    head = ""
    if header is not None:
        head = "<thead><tr>" + "".join(f"<th>{h}</th>" for h in header) + "</tr></thead>"
    body = "".join(
        "<tr>" + "".join(cell("td", k, c) for k, c in enumerate(row)) + "</tr>" for row in rows
    )
    tid = f' id="{escape(table_id)}"' if table_id else ""
    return f"<table{tid}>{head}<tbody>{body}</tbody></table>"


def image_html(png: bytes | str | Path, alt: str, caption: str = "") -> str:
    """A ``<figure>`` with the PNG embedded as a base64 data URI."""
    data = png if isinstance(png, bytes) else Path(png).read_bytes()
    b64 = base64.b64encode(data).decode("ascii")
    cap = f"<figcaption>{escape(caption)}</figcaption>" if caption else ""
    return f'<figure><img alt="{escape(alt)}" src="data:image/png;base64,{b64}">{cap}</figure>'


# Sliders and buttons of plotly figures are built with ``execute: False`` and run here, so
# that an animation interrupted by the next one (dragging the slider) does not leave an
# unhandled promise rejection ("Uncaught (in promise)") in the console.
_ANIMATE_JS = """
var gd = document.getElementById('{plot_id}');
function run(args) {
  if (!args) { return; }
  var p = Plotly.animate(gd, args[0], args[1]);
  if (p && p.catch) { p.catch(function () {}); }
}
gd.on('plotly_sliderchange', function (e) { run(e.step.args); });
gd.on('plotly_buttonclicked', function (e) {
  if (e.button.method === 'animate') { run(e.button.args); }
});
"""


def plotly_html(fig: Any, div_id: str, *, height: int | None = None) -> str:
    """A plotly figure as a ``<div>`` + script, without plotly.js (see ``html_page(plotly=True)``).

    Slider steps and buttons with ``method = "animate"`` and ``execute = False`` are run by
    a small script that swallows the rejection of an interrupted animation.
    """
    return fig.to_html(
        full_html=False,
        include_plotlyjs=False,
        div_id=div_id,
        default_height=f"{height}px" if height else "100%",
        config={"displaylogo": False, "responsive": True},
        post_script=_ANIMATE_JS,
        auto_play=False,
    )
