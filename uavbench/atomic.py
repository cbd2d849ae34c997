"""Atomic file writes: a temporary file in the same folder, fsync, then ``os.replace``.

Every file the suite writes for others to read (records, plans, curves,
checkpoints, tables, figures, the report) goes through :func:`atomic_open`, so a
run killed at any moment leaves either the old file, the whole new one, or a
stray ``.NAME.PID.tmp`` that :func:`uavbench.store.clean_partial` removes.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO

TMP_SUFFIX = ".tmp"


def temporary_path(path: str | Path) -> Path:
    """The temporary sibling ``.NAME.PID.tmp`` that :func:`atomic_open` writes first."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}{TMP_SUFFIX}")


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs) -> Iterator[IO]:
    """Open ``path`` for writing so that it appears whole or not at all.

    ``mode`` is ``"w"`` (text) or ``"wb"``; ``kwargs`` go to :func:`open`. On an
    exception inside the block the temporary file is removed and ``path`` is
    left untouched.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes whole files: mode 'w' or 'wb', got {mode!r}")
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, mode, **kwargs) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:  # name the file the caller asked for, not the temporary one
        tmp.unlink(missing_ok=True)
        if exc.filename in (None, str(tmp)):
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def commit_texts(files: list[tuple[str | Path, str]]) -> None:
    """Write several text files so that none changes until all are written: each goes to
    its temporary sibling first (fsync), then all are renamed in the given order, so the
    last one (say REPORT.md) is never older than the others. On an error nothing moves
    and the temporary files are removed."""
    staged: list[tuple[Path, Path]] = []
    try:
        for path, text in files:
            path = Path(path)
            tmp = temporary_path(path)
            staged.append((tmp, path))
            with open(tmp, "w") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
    except BaseException:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, path in staged:
        os.replace(tmp, path)
