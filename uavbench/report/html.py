"""``index.html``: the report as one static page (issue: a report a paper would print).

No framework and no network: the tables are plain HTML (each cell on one line, text
columns left and numeric ones right-aligned), sortable by a click on a header through a
few lines of inline JavaScript; a wide or long table scrolls inside its own box, whose
header row stays in view. The figures are the PNGs beside the page (``figures/``), each
a link to its full-size file, a wide one across the page; captions, the provenance line
and the optional "Findings" section are Markdown rendered by :func:`markdown_html`, a
small renderer that escapes everything first (no raw HTML gets through). When the page
has loaded, a script counts the figures that failed to decode and writes the result to
``<body data-figures="...">`` ("ok N" or "broken K of N") and whether the page fits
the window's width (no table pushing it sideways) to ``data-fits`` ("yes" or "no"),
which the browser tests read.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

import pandas as pd

from .latex import numeric_column

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; padding: 0 1.5em; max-width: 1400px; }
div.wide { overflow: auto; width: fit-content; max-width: 100%; max-height: 85vh;
  margin: 0.5em 0 1.5em; border: 1px solid #ddd; }
div.wide table { margin: 0; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; }
th, td { padding: 0.25em 0.6em; border-bottom: 1px solid #ddd; text-align: left; }
th.num, td.num { text-align: right; }
td { white-space: nowrap; }
table.md td { white-space: normal; min-width: 4em; }
table.md code { white-space: nowrap; }
th { background: #f4f4f4; position: sticky; top: 0; vertical-align: bottom; }
table.sortable th { cursor: pointer; }
figure { display: inline-block; vertical-align: top; margin: 0.5em; max-width: 560px; }
figure.full { display: block; max-width: 100%; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.9em; color: #333; }
code { background: #f4f4f4; padding: 0 0.2em; border-radius: 3px; font-size: 0.95em; }
section.findings { border-left: 4px solid #4a7bd0; padding: 0.1em 1em; margin: 1em 0 1.5em;
  background: #f8faff; }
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
  const page = document.documentElement;
  document.body.dataset.fits = page.scrollWidth <= page.clientWidth ? "yes" : "no";
});
"""


def render(
    title: str,
    intro: str,
    tables: dict[str, tuple[pd.DataFrame, str]],
    figures,
    captions: dict[str, str] | None = None,
    findings_md: str | None = None,
) -> str:
    """The page: a heading, ``findings_md`` (Markdown, :func:`markdown_html`) when given,
    the ``intro`` line (Markdown inline), one sortable table per ``tables`` entry (name ->
    (frame, caption)), then every PNG of ``figures`` (paths under the report's
    ``figures/``), each linked to its full-size file with its caption from ``captions``
    (Markdown inline, by file stem; the stem where none)."""
    captions = captions or {}
    links = ([("findings", "findings")] if findings_md else []) + [(n, n) for n in tables]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{STYLE}</style></head><body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    if findings_md:
        parts.append(f'<section id="findings" class="findings">\n{markdown_html(findings_md)}')
        parts.append("</section>")
    parts += [
        f'<p class="note">{inline_markdown(intro)}</p>',
        "<nav>"
        + " | ".join(f'<a href="#{html.escape(a)}">{html.escape(t)}</a>' for a, t in links)
        + ' | <a href="#figures">figures</a></nav>',
    ]
    for name, (df, caption) in tables.items():
        parts.append(f'<h2 id="{html.escape(name)}">{html.escape(caption)}</h2>')
        parts.append(f'<div class="wide">{table_html(df)}</div>')  # scrolls in its box
    parts.append('<h2 id="figures">Figures</h2>')
    for path in figures:
        path = Path(path)
        if path.suffix == ".png":
            parts.append(_figure(path, captions.get(path.stem, path.stem)))
    parts.append(f"<script>{SCRIPT}</script></body></html>")
    return "\n".join(parts) + "\n"


WIDE_FIGURE = 2.0
"""A figure at least this many times wider than high (a row of panels) may span the page,
up to its width at 100 dpi (the PNGs are 150 dpi); the others are at most 560 px wide."""


def _figure(path: Path, caption: str) -> str:
    """One figure: the image, a link to its full-size file, and its caption."""
    src = f"figures/{html.escape(path.name)}"
    size = png_size(path)
    wide = size is not None and size[0] >= WIDE_FIGURE * size[1]
    cls = f' class="full" style="max-width: {round(size[0] / 1.5)}px"' if wide else ""
    return (
        f"<figure{cls}>"
        f'<a href="{src}" title="the full-size figure">'
        f'<img src="{src}" alt="{html.escape(path.stem)}" loading="eager"></a>'
        f"<figcaption>{inline_markdown(caption)}</figcaption></figure>"
    )


def png_size(path: Path) -> tuple[int, int] | None:
    """(width, height) in pixels from a PNG's header, or None (no such file, not a PNG)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except OSError:
        return None
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def table_html(df: pd.DataFrame, classes: str = "sortable") -> str:
    """A frame as an HTML table, every cell escaped: numeric columns (those the LaTeX
    tables right-align) get ``class="num"``; an empty frame says "no rows"."""
    frame = df if not df.empty else pd.DataFrame({"note": ["no rows"]})
    num = [' class="num"' if numeric_column(frame[c]) else "" for c in frame.columns]
    head = "".join(
        f"<th{n}>{html.escape(str(c))}</th>" for c, n in zip(frame.columns, num, strict=True)
    )
    rows = [
        "<tr>"
        + "".join(f"<td{n}>{html.escape(str(v))}</td>" for v, n in zip(row, num, strict=True))
        + "</tr>"
        for row in frame.itertuples(index=False)
    ]
    body = "\n".join(rows)
    return (
        f'<table class="{classes}">\n<thead><tr>{head}</tr></thead>\n'
        f"<tbody>\n{body}\n</tbody></table>"
    )


# --------------------------------------------------------------------------- Markdown

_SAFE_URL = re.compile(r"^(?:https?://|mailto:|#|(?![\w+.-]*:))", re.IGNORECASE)
"""Link targets kept: web and mail addresses, anchors and relative paths (no other
scheme: ``javascript:`` and the like become plain text)."""

_EMPHASIS = (
    (re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*"), "strong"),
    (re.compile(r"(?<![\w*])\*(?=[^\s*])(.+?)(?<=[^\s*])\*(?![\w*])"), "em"),
    (re.compile(r"(?<![\w_])_(?=[^\s_])(.+?)(?<=[^\s_])_(?![\w_])"), "em"),
)


def inline_markdown(text: str) -> str:
    """One line of Markdown as HTML: `code`, **bold**, *italic* / _italic_, [links](url)
    and backslash escapes; everything is HTML-escaped first, code spans are kept
    verbatim, and a link to anything but a web, mail, anchor or relative address stays
    text."""
    slots: list[str] = []

    def keep(fragment: str) -> str:
        slots.append(fragment)
        return f"\x00{len(slots) - 1}\x00"

    text = html.escape(str(text).replace("\x00", ""), quote=True)
    text = re.sub(r"(`+)(.+?)\1", lambda m: keep(f"<code>{m.group(2).strip()}</code>"), text)
    text = re.sub(r"\\([\\`*_\[\]()#|!-])", lambda m: keep(m.group(1)), text)

    def link(m: re.Match) -> str:
        label, url = _emphasise(m.group(1)), m.group(2)
        if not _SAFE_URL.match(html.unescape(url)):
            return m.group(0)
        return keep(f'<a href="{url}">{label}</a>')

    text = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", link, text)
    text = _emphasise(text)
    while "\x00" in text:  # a code span inside a link's text: two levels
        text = re.sub(r"\x00(\d+)\x00", lambda m: slots[int(m.group(1))], text)
    return text


def _emphasise(text: str) -> str:
    for pattern, tag in _EMPHASIS:
        text = pattern.sub(lambda m, tag=tag: f"<{tag}>{m.group(1)}</{tag}>", text)
    return text


_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_BULLET = re.compile(r"^\s{0,3}[-*+]\s+(.*)$")
_NUMBERED = re.compile(r"^\s{0,3}\d+[.)]\s+(.*)$")
_RULE = re.compile(r"^\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?\s*$")
_COMMENT = re.compile(r"^<!--.*-->$")


def markdown_html(md: str) -> str:
    """A small, safe Markdown subset as HTML: headings (``#`` and ``##`` as ``<h2>``,
    ``###`` as ``<h3>``, ...; the page's ``<h1>`` is its title), paragraphs, ``-``/``*``
    and numbered lists (indented lines continue an item), pipe tables (header row and
    ``|---|`` rule; ``\\|`` is a pipe in a cell), fenced code, and the inline Markdown
    of :func:`inline_markdown`. Everything is escaped first; HTML comments are dropped."""
    lines = str(md).replace("\r\n", "\n").split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        s = lines[i].strip()
        if not s or _COMMENT.match(s):
            i += 1
        elif s.startswith("```"):
            end = next((j for j in range(i + 1, len(lines)) if lines[j].strip() == "```"), None)
            end = len(lines) if end is None else end
            code = html.escape("\n".join(lines[i + 1 : end]))
            out.append(f"<pre><code>{code}</code></pre>")
            i = end + 1
        elif m := _HEADING.match(s):
            level = max(2, len(m.group(1)))
            out.append(f"<h{level}>{inline_markdown(m.group(2))}</h{level}>")
            i += 1
        elif _BULLET.match(lines[i]) or _NUMBERED.match(lines[i]):
            i = _list(lines, i, out)
        elif s.startswith("|") and i + 1 < len(lines) and _RULE.match(lines[i + 1].strip()):
            i = _table(lines, i, out)
        else:
            start = i
            while i < len(lines) and lines[i].strip() and not _starts_block(lines, i):
                i += 1
            i = max(i, start + 1)
            text = " ".join(line.strip() for line in lines[start:i])
            out.append(f"<p>{inline_markdown(text)}</p>")
    return "\n".join(out)


def _starts_block(lines: list[str], i: int) -> bool:
    s = lines[i].strip()
    return bool(
        _HEADING.match(s)
        or _COMMENT.match(s)
        or _BULLET.match(lines[i])
        or _NUMBERED.match(lines[i])
        or s.startswith("```")
        or (s.startswith("|") and i + 1 < len(lines) and _RULE.match(lines[i + 1].strip()))
    )


def _list(lines: list[str], i: int, out: list[str]) -> int:
    """The list starting at line ``i`` into ``out``; returns the line after it."""
    pattern = _BULLET if _BULLET.match(lines[i]) else _NUMBERED
    items: list[str] = []
    while i < len(lines) and lines[i].strip():
        m = pattern.match(lines[i])
        if m:
            items.append(m.group(1).strip())
        elif lines[i][:1] in (" ", "\t") and items:
            items[-1] += " " + lines[i].strip()
        else:
            break
        i += 1
    tag = "ul" if pattern is _BULLET else "ol"
    body = "".join(f"<li>{inline_markdown(item)}</li>" for item in items)
    out.append(f"<{tag}>{body}</{tag}>")
    return i


def _cells(line: str) -> list[str]:
    """A pipe-table row's cells (outer pipes optional, ``\\|`` a pipe in a cell)."""
    s = line.strip()
    s = s[1:] if s.startswith("|") else s
    s = s[:-1] if s.endswith("|") and not s.endswith("\\|") else s
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", s)]


def _table(lines: list[str], i: int, out: list[str]) -> int:
    """The pipe table at line ``i`` (header, rule, rows) into ``out``; returns the line
    after it. Cells take inline Markdown; short rows are padded, long ones cut."""
    head = _cells(lines[i])
    rows = []
    i += 2
    while i < len(lines) and lines[i].strip().startswith("|"):
        cells = _cells(lines[i])
        rows.append((cells + [""] * len(head))[: len(head)])
        i += 1
    num = [
        ' class="num"' if rows and numeric_column([r[k] for r in rows]) else ""
        for k in range(len(head))
    ]
    th = "".join(f"<th{n}>{inline_markdown(h)}</th>" for h, n in zip(head, num, strict=True))
    trs = "".join(
        "<tr>"
        + "".join(f"<td{n}>{inline_markdown(c)}</td>" for c, n in zip(row, num, strict=True))
        + "</tr>"
        for row in rows
    )
    out.append(
        f'<div class="wide"><table class="md"><thead><tr>{th}</tr></thead>'
        f"<tbody>{trs}</tbody></table></div>"
    )
    return i
