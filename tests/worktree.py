"""What a test session leaves in the git work tree it runs in (see ``conftest.py``).

A test writes into its temporary folder only: a command run without ``--out`` (whose
default store is ``reports/...`` under the cwd), a figure or a log written to the cwd,
leaves a path in the checkout, often an ignored one (``reports/*``), so ``git status``
alone would not show it. :func:`tree_state` lists the paths ``git status`` shows as
untracked (``??``) or ignored (``!!``), every file of them, less the caches a test run
is expected to write (:data:`EXPECTED`); :func:`new_entries` is what a session added.

The checkout may be a developer's, edited while the suite runs, so what a person makes
meanwhile is left out: edits of tracked files, and new untracked files of the kinds a
person writes (:data:`AUTHORED`: sources, docs, configs). Every new ignored path counts
(stores, logs, figures and ``.npz`` files are ignored or untracked outputs, never
sources), and every new untracked file of another kind. In CI (``CI=true``: a fresh clone
nobody edits) every new untracked file counts. ``UAVBENCH_TREE_CHECK=0`` turns the
session check off (conftest.py).
"""

from __future__ import annotations

import fnmatch
import shutil
import subprocess
from pathlib import Path

EXPECTED = (
    "__pycache__",
    "*.pyc",
    ".pytest_cache",
    ".hypothesis",
    ".ruff_cache",
    ".mypy_cache",
    "*.egg-info",
    ".coverage",
    ".coverage.*",
)
"""Path components a test run may create or change (caches of Python and the tools)."""

AUTHORED = (".py", ".md", ".rst", ".txt", ".yaml", ".yml", ".toml", ".cfg", ".ini", ".sh")
"""Suffixes of the untracked files a developer writes (not blamed on the tests: someone
may add one while the suite runs); an ignored path of any suffix still counts."""


def git_root(path: str | Path) -> Path | None:
    """The top of the git work tree ``path`` is in; None outside one or without git."""
    if shutil.which("git") is None:
        return None
    out = subprocess.run(
        ["git", "-C", str(path), "rev-parse", "--show-toplevel"],
        capture_output=True,
        text=True,
    )
    return Path(out.stdout.strip()) if out.returncode == 0 and out.stdout.strip() else None


def expected(path: str) -> bool:
    """Whether ``path`` (relative, '/'-separated) is in a cache of :data:`EXPECTED`."""
    return any(fnmatch.fnmatch(part, pat) for part in path.split("/") for pat in EXPECTED)


def tree_state(root: str | Path, authored_ok: bool = True) -> set[str]:
    """The untracked and ignored files as ``git status --porcelain`` entries (``'?? path'``,
    ``'!! path'``), less the expected caches and (with ``authored_ok``: a developer's
    checkout) the untracked sources a person writes. Raises when git fails (a check that
    cannot look must not pass)."""
    out = subprocess.run(
        [
            "git",
            "-C",
            str(root),
            "status",
            "--porcelain=v1",
            "-z",
            "--untracked-files=all",
            "--ignored",
        ],
        capture_output=True,
        check=True,
    )
    fields = out.stdout.decode(errors="surrogateescape").split("\0")
    entries, skip = set(), False
    for field in fields:
        if skip:  # the source path of a rename or copy
            skip = False
            continue
        if len(field) < 4:
            continue
        status, path = field[:2], field[3:]
        skip = "R" in status or "C" in status
        authored = authored_ok and status == "??" and path.endswith(AUTHORED)
        if status in ("??", "!!") and not authored and not expected(path.rstrip("/")):
            entries.add(f"{status} {path}")
    return entries


def new_entries(before: set[str], after: set[str]) -> list[str]:
    """The entries of ``after`` that ``before`` lacks: what was created or changed."""
    return sorted(after - before)
