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
PUBLISHED = sorted(p.name for p in (ROOT / "results").iterdir() if (p / "runs").is_dir())
"""The committed stores (``results/*/runs``), each published under ``reports/``."""


def _undated(text: str) -> list[str]:
    return [line for line in text.splitlines() if not line.startswith("Generated ")]


@pytest.mark.parametrize("name", PUBLISHED)
def test_a_committed_store_rebuilds_its_published_report(name, tmp_path):
    published = ROOT / "reports" / name / "REPORT.md"
    assert published.is_file(), f"results/{name} has no published reports/{name}/REPORT.md"
    copy = tmp_path / name  # the report's title is the store's folder name
    shutil.copytree(ROOT / "results" / name, copy)
    build_report(copy)
    assert _undated((copy / "REPORT.md").read_text()) == _undated(published.read_text())


def test_there_is_a_committed_store():
    assert "hard" in PUBLISHED
