"""``python -m uavbench report STORE --publish DIR``: copy a built report (REPORT.md,
tables.tex, index.html, figures/) into a folder of its own, e.g. the committed
``reports/quick/``, without the store. Runs never write there on their own: publishing
is the one, deliberate, way the committed report changes."""

from __future__ import annotations

import shutil
from pathlib import Path

from ..atomic import atomic_open

PUBLISHED_FILES = ("REPORT.md", "tables.tex", "index.html")
"""The report's files that a published copy holds, besides ``figures/``."""


def publish(root: str | Path, dest: str | Path, figures: list | None = None) -> list[Path]:
    """Copy the report built in the store ``root`` into ``dest``: the files of
    :data:`PUBLISHED_FILES` and its figures (``figures``, the paths the report build
    returned; None: every file in ``root/figures``, which may hold a figure an earlier
    report drew and this one did not); figures in ``dest/figures`` that the new report
    does not have are removed, so the copy is exactly this report. Each file appears
    whole (written atomically). Returns the paths written."""
    root, dest = Path(root), Path(dest)
    missing = [name for name in PUBLISHED_FILES if not (root / name).is_file()]
    if missing:
        names = ", ".join(missing)
        raise ValueError(f"{root}: no built report to publish (it lacks {names})")
    if dest.resolve() == root.resolve():
        raise ValueError(f"--publish {dest}: that is the store itself")
    if figures is None:
        figures = [p for p in (root / "figures").glob("*") if p.is_file()]
    figures = sorted(root / "figures" / Path(p).name for p in figures)
    (dest / "figures").mkdir(parents=True, exist_ok=True)
    written = []
    for src in [*(root / n for n in PUBLISHED_FILES), *figures]:
        target = dest / src.relative_to(root)
        with atomic_open(target, "wb") as fh, open(src, "rb") as data:
            shutil.copyfileobj(data, fh)
        written.append(target)
    keep = {p.name for p in figures}
    for old in (dest / "figures").glob("*"):
        if old.is_file() and old.name not in keep:
            old.unlink()
    return written
