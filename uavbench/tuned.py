"""Tuned budgets, the files ``python -m uavbench tune`` writes (``<store>/tuned/<method>.json``)
and ``--budget tuned`` reads: where they are, reading and writing them, and resolving a
job's ``budget: tuned``. The Ray Tune driver is :mod:`uavbench.tuning`; ``run``, ``run-all``,
``merge`` and the report read tuned files through this module and never import it."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from .atomic import atomic_open

TUNED_DIR = "tuned"
"""A store's folder of tuned budget files."""
TUNED_VERSION = 1
"""The tuned budget file format's version."""


class TuneError(ValueError):
    """Bad tuning input (unknown method, empty space, missing tuned budget, overlap of
    tuning and scoring layouts)."""


def tuned_path(root: str | Path, method: str) -> Path:
    """``<store>/tuned/<method>.json``."""
    return Path(root) / TUNED_DIR / f"{method}.json"


def write_tuned(root: str | Path, method: str, content: dict) -> None:
    """Write a tuned budget file atomically."""
    path = tuned_path(root, method)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path, "w") as fh:
        json.dump(content, fh, indent=1, sort_keys=True, default=str)


def read_tuned(root: str | Path, method: str) -> dict:
    """The tuned budget file of ``method``; :class:`TuneError` when there is none."""
    path = tuned_path(root, method)
    if not path.is_file():
        raise TuneError(
            f"no tuned budget for {method} in {Path(root)} (expected {path}); run "
            f"`python -m uavbench tune {method} --out {Path(root)}` first"
        )
    return _tuned_file(path)


def _tuned_file(path: Path) -> dict:
    """A tuned budget file's content; :class:`TuneError` naming the file when it is not
    one (not JSON, not an object, another version, no settings mapping)."""
    try:
        content = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise TuneError(f"{path}: not valid JSON ({exc})") from None
    if (
        not isinstance(content, dict)
        or content.get("version") != TUNED_VERSION
        or not isinstance(content.get("settings"), dict)
        or not isinstance(content.get("best", {}), dict)
    ):
        raise TuneError(f"{path}: not a tuned budget file of version {TUNED_VERSION}")
    return content


def read_all_tuned(root: str | Path) -> list[dict]:
    """Every tuned budget file of a store, by method name."""
    folder = Path(root) / TUNED_DIR
    if not folder.is_dir():
        return []
    return [_tuned_file(p) for p in sorted(folder.glob("*.json"))]


def resolve_tuned_jobs(jobs: list, root: str | Path) -> list:
    """Jobs with ``budget: tuned`` get the complete tuned settings of their method from
    the store, as the budget ``{"tuned": settings}`` (so the job hash covers them and the
    record says the budget was tuned)."""
    cache: dict[str, dict] = {}
    out = []
    for job in jobs:
        if job.budget == "tuned":
            if job.method not in cache:
                cache[job.method] = read_tuned(root, job.method)["settings"]
            job = replace(job, budget={"tuned": dict(cache[job.method])})
        out.append(job)
    return out


def is_tuned(budget) -> bool:
    """True for a job budget that :func:`resolve_tuned_jobs` resolved."""
    return isinstance(budget, dict) and set(budget) == {"tuned"}
