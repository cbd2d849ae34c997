"""The published reports rebuild from their committed stores (``results/NAME`` ->
``reports/NAME``, docs/results.md): the report of a copy of the store, with no run, has the
committed REPORT.md's every line but the one that dates it. A change to the report code
or to a committed store that moves a published number fails here until the report is
published again (``python -m uavbench report results/NAME --publish reports/NAME``)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from uavbench.report.build import build_report

ROOT = Path(__file__).resolve().parents[1]
PUBLISHED = sorted(
    p.name
    for p in (ROOT / "results").iterdir()
    if (p / "runs").is_dir() and (ROOT / "reports" / p.name / "REPORT.md").is_file()
)
"""The committed stores (``results/*/runs``) with a published report under ``reports/``
(a store still being filled, results/README.md, has none yet)."""


def _undated(text: str) -> list[str]:
    return [line for line in text.splitlines() if not line.startswith("Generated ")]


@pytest.mark.parametrize("name", PUBLISHED)
def test_a_committed_store_rebuilds_its_published_report(name, tmp_path):
    published = ROOT / "reports" / name / "REPORT.md"
    copy = tmp_path / name  # the report's title is the store's folder name
    shutil.copytree(ROOT / "results" / name, copy)
    build_report(copy)
    assert _undated((copy / "REPORT.md").read_text()) == _undated(published.read_text())


def test_every_committed_store_is_published_or_said_to_be_in_progress():
    assert "hard" in PUBLISHED
    readme = (ROOT / "results" / "README.md").read_text()
    for store_dir in (ROOT / "results").iterdir():
        if (store_dir / "runs").is_dir() and store_dir.name not in PUBLISHED:
            entry = readme.partition(f"- `{store_dir.name}/`: ")[2].split("\n- `")[0]
            assert "in progress" in entry, f"results/{store_dir.name}: no report, not in progress"
