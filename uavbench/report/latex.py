"""The report's tables as booktabs LaTeX (``tables.tex`` and ``tables/*.tex``).

Every table is a ``table*`` in ``\\small`` type whose tabular is capped at the text
width by adjustbox. Headers of more than one word are set on two lines (a nested
tabular, no extra package: the unit or interval goes on the second line), and a table
too wide for a two-column page at that size is split by :data:`SPLITS` into parts
that repeat its key columns, so that adjustbox never shrinks the type below the page's
footnote size (a test measures every table in a two-column page). Every column of
the frame is in one of the parts.
"""

from __future__ import annotations

import re

import pandas as pd

LATEX_PREAMBLE = "\\usepackage[T1]{fontenc}\n\\usepackage{booktabs}\n\\usepackage{adjustbox}"
"""What a document needs to ``\\input`` the tables (every table is a ``table*`` whose
tabular is shrunk to the text width when wider: it fits a two-column page by
construction; the splits keep that shrinking above footnote size)."""

_NUMBER = r"-?\d+(?:\.\d+)?(?:e[+-]?\d+)?"
NUMERIC_CELL = re.compile(
    rf"^(?:{_NUMBER}\*?(?: \[{_NUMBER}, {_NUMBER}\])?(?: \(n=\d+\))?|\d+/\d+)$"
)
"""A number, with an optional rank mark *, 95 % interval and run count, or a count k/n."""

Part = tuple[str, str, tuple[str, ...]]
"""One part of a split table: (label suffix, what the part shows, its columns)."""

SPLITS: dict[str, tuple[tuple[str, ...], tuple[Part, ...]]] = {
    "ee": (
        ("experiment", "method", "scenario"),
        (
            ("", "EE, feasibility and rank", ("EE (Mbit/J) [95% CI] (n)", "feasible", "rank")),
            (
                "bound",
                "bound and gap",
                ("bound (Mbit/J)", "EE/bound (%)", "certified", "EE/best (%)"),
            ),
            (
                "quality",
                "coverage, violations, validity and times",
                (
                    "coverage (%)",
                    "unsafe slots (%)",
                    "rate viol. (%)",
                    "valid",
                    "offline (s)",
                    "online (s)",
                ),
            ),
        ),
    ),
    "violations": (
        ("experiment", "method", "scenario"),
        (
            (
                "",
                "safety and rate",
                (
                    "collision (% slots)",
                    "threat (% slots)",
                    "bounds (% slots)",
                    "any safety (% slots)",
                    "rate (% user-slots)",
                ),
            ),
            (
                "dynamics",
                "dynamics",
                (
                    "dynamics (UAV-slots)",
                    "accel. (UAV-slots)",
                    "max accel. (m/s^2)",
                    "max turn (deg)",
                ),
            ),
        ),
    ),
    "operations": (
        ("method", "scenario"),
        (
            (
                "",
                "the paper's formulas and numbers",
                (
                    "formula offline (ops)",
                    "formula online (ops)",
                    "paper offline (ops)",
                    "paper online (ops)",
                    "online (s/slot)",
                ),
            ),
            ("measured", "measured counts", ()),  # the rest: the measured columns
        ),
    ),
    "robustness": (
        ("method", "controller", "level"),
        (
            ("", "EE", ("EE (Mbit/J)", "feasible", "EE retained (%)")),
            (
                "quality",
                "coverage, violations and the decision's cost",
                (
                    "coverage (%)",
                    "unsafe slots (%)",
                    "rate viol. (%)",
                    "FLOP per decision",
                    "delay (slots)",
                ),
            ),
        ),
    ),
    "tuning": (
        ("experiment", "method"),
        (
            ("", "EE", ("default EE (Mbit/J)", "tuned EE (Mbit/J)", "change (%) [95% CI]")),
            ("search", "feasibility and the search", ()),  # the rest: feasible, scores, ...
        ),
    ),
}
"""Per table name (``robustness-<disturbance>`` as ``robustness``): the key columns each
part repeats, and the parts. A part with no columns named takes every column no other
part names; columns named nowhere form a last part ("further columns")."""


def numeric_column(values) -> bool:
    """True when every cell is numeric (:data:`NUMERIC_CELL`), "-" or "infeasible", and at
    least one is numeric."""
    cells = [str(v).strip() for v in values]
    numbers = 0
    for c in cells:
        if c in ("-", "infeasible"):
            continue
        if not NUMERIC_CELL.match(c):
            return False
        numbers += 1
    return numbers > 0


def split_frame(name: str, df: pd.DataFrame) -> list[tuple[str, str, pd.DataFrame]]:
    """The parts of table ``name`` for LaTeX: (label suffix, what it shows, frame), the
    whole frame as one part ("", "", df) when :data:`SPLITS` has no entry for it."""
    spec = SPLITS.get(name) or SPLITS.get(name.split("-", 1)[0] if "-" in name else "")
    if spec is None or df.empty:
        return [("", "", df)]
    keys = [c for c in spec[0] if c in df.columns]
    named = {c for _, _, cols in spec[1] for c in cols}
    rest = [c for c in df.columns if c not in named and c not in keys]
    parts = []
    for suffix, what, cols in spec[1]:
        chosen = [c for c in cols if c in df.columns] if cols else rest
        if not cols:
            rest = []
        if chosen:
            parts.append((suffix, what, df[keys + chosen]))
    if rest:
        parts.append(("more", "further columns", df[keys + rest]))
    return parts


def latex_tables(name: str, df: pd.DataFrame, caption: str) -> str:
    """Table ``name`` as one ``table*`` per part of :func:`split_frame`: the first labelled
    ``tab:<name>``, the others ``tab:<name>-<suffix>``, each caption saying which part of
    how many it is and what it shows."""
    parts = split_frame(name, df)
    out = []
    for i, (suffix, what, frame) in enumerate(parts, start=1):
        label = f"tab:{name}" + (f"-{suffix}" if suffix and i > 1 else "")
        text = caption if len(parts) == 1 else f"{caption} ({i} of {len(parts)}: {what})"
        out.append(to_latex(frame, text, label))
    return "\n".join(out)


def to_latex(df: pd.DataFrame, caption: str, label: str) -> str:
    """One ``\\input``-able booktabs ``table*`` (strings escaped for LaTeX): numeric
    columns right-aligned (their cells share the significant digits of the tables'
    formatting), text columns left-aligned, headers on up to two lines, and the tabular
    capped at the text width."""
    if df.empty:
        df = pd.DataFrame({"note": ["no rows"]})
    align = ["r" if numeric_column(df[c]) else "l" for c in df.columns]
    head = " & ".join(_header(str(c), a) for c, a in zip(df.columns, align, strict=True))
    rows = [" & ".join(latex_escape(str(v)) for v in row) for row in df.itertuples(index=False)]
    body = "".join(f"{r} \\\\\n" for r in rows)
    return (
        "\\begin{table*}[htbp]\n\\centering\\small\n"
        f"\\caption{{{latex_escape(caption)}}}\n\\label{{{label}}}\n"
        "\\begin{adjustbox}{max width=\\textwidth}\n"
        f"\\begin{{tabular}}{{{''.join(align)}}}\n\\toprule\n{head} \\\\\n\\midrule\n{body}"
        "\\bottomrule\n\\end{tabular}\n"
        "\\end{adjustbox}\n\\end{table*}\n"
    )


def header_lines(text: str, short: int = 10) -> list[str]:
    """A header on one line, or two: broken at the space before a bracket (a unit or an
    interval) that best balances the lines, else at the most balancing space; headers
    of ``short`` characters or fewer stay whole."""
    spaces = [i for i, ch in enumerate(text) if ch == " "]
    if len(text) <= short or not spaces:
        return [text]
    brackets = [i for i in spaces if text[i + 1 : i + 2] in ("(", "[")]
    best = min(brackets or spaces, key=lambda i: max(i, len(text) - i - 1))
    return [text[:best], text[best + 1 :]]


def _header(text: str, align: str) -> str:
    lines = [latex_escape(line) for line in header_lines(text)]
    if len(lines) == 1:
        return lines[0]
    stacked = " \\\\ {}".join(lines)  # {}: a "[" after a line break is no argument
    return f"\\begin{{tabular}}[b]{{@{{}}{align}@{{}}}}{stacked}\\end{{tabular}}"


_SPECIAL = {
    "\\": "\\textbackslash{}",
    "&": "\\&",
    "%": "\\%",
    "$": "\\$",
    "#": "\\#",
    "_": "\\_",
    "{": "\\{",
    "}": "\\}",
    "~": "\\textasciitilde{}",
    "^": "\\textasciicircum{}",
    "<": "$<$",
    ">": "$>$",
}


def latex_escape(text: str) -> str:
    """``text`` with every LaTeX special character escaped (``^2`` as a superscript)."""
    text = re.sub(r"[\\&%$#_{}~^<>]", lambda m: _SPECIAL[m.group()], text)
    return text.replace("\\textasciicircum{}2", "$^2$")
