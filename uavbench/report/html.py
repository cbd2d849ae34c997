"""``index.html``: the report as one static page (issue: a report a paper would print).

No framework and no network: the tables are pandas' HTML (each cell on one line, a table
wider than the page scrolls sideways), sortable by a click on a
header through a few lines of inline JavaScript; the figures are the PNGs beside the
page (``figures/``). When the page has loaded, a script counts the figures that failed
to decode and writes the result to ``<body data-figures="...">`` ("ok N" or
"broken K of N"), which the browser test reads.
"""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; padding: 0 1.5em; max-width: 1400px; }
div.wide { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; }
th, td { padding: 0.25em 0.6em; border-bottom: 1px solid #ddd; text-align: right; }
td { white-space: nowrap; }
th { cursor: pointer; background: #f4f4f4; position: sticky; top: 0; }
td:first-child, th:first-child { text-align: left; }
figure { display: inline-block; margin: 0.5em; }
img { max-width: 560px; border: 1px solid #eee; }
.note { color: #555; font-size: 0.9em; }
"""

SCRIPT = """
function sortTable(th) {
  const table = th.closest("table");
  const col = Array.from(th.parentNode.children).indexOf(th);
  const rows = Array.from(table.tBodies[0].rows);
  const asc = th.dataset.asc !== "1";
  const key = (row) => {
    const text = row.cells[col].innerText.trim();
    const num = parseFloat(text);
    return isNaN(num) ? text : num;
  };
  rows.sort((a, b) => {
    const x = key(a), y = key(b);
    const same = typeof x === typeof y;
    const cmp = same ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === "number" ? -1 : 1);
    return asc ? cmp : -cmp;
  });
  th.dataset.asc = asc ? "1" : "0";
  rows.forEach((row) => table.tBodies[0].appendChild(row));
}
document.querySelectorAll("table.sortable th").forEach((th) => {
  th.addEventListener("click", () => sortTable(th));
});
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const broken = imgs.filter((img) => !img.complete || img.naturalWidth === 0).length;
  const n = imgs.length;
  document.body.dataset.figures = broken ? `broken ${broken} of ${n}` : `ok ${n}`;
});
"""


def render(
    title: str,
    intro: str,
    tables: dict[str, tuple[pd.DataFrame, str]],
    figures,
    captions: dict[str, str] | None = None,
) -> str:
    """The page: a heading, one sortable table per ``tables`` entry (name -> (frame,
    caption)), then every PNG of ``figures`` (paths under the report's ``figures/``), each
    with its caption from ``captions`` (by file stem; the stem where none)."""
    captions = captions or {}
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="note">{html.escape(intro)}</p>',
        "<nav>" + " | ".join(f'<a href="#{n}">{html.escape(n)}</a>' for n in tables) + "</nav>",
    ]
    for name, (df, caption) in tables.items():
        parts.append(f'<h2 id="{html.escape(name)}">{html.escape(caption)}</h2>')
        frame = df if not df.empty else pd.DataFrame({"note": ["no rows"]})
        table = frame.to_html(index=False, escape=True, classes="sortable", border=0)
        parts.append(
            f'<div class="wide">{table}</div>'
        )  # a wide table scrolls, cells stay on one line
    parts.append('<h2 id="figures">Figures</h2>')
    for path in figures:
        path = Path(path)
        if path.suffix != ".png":
            continue
        src = f"figures/{html.escape(path.name)}"
        parts.append(
            f'<figure><img src="{src}" alt="{html.escape(path.stem)}" loading="eager">'
            f"<figcaption>{html.escape(captions.get(path.stem, path.stem))}</figcaption></figure>"
        )
    parts.append(f"<script>{SCRIPT}</script></body></html>")
    return "\n".join(parts) + "\n"
