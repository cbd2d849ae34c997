"""Strict JSON values and file digests, for every file the suite seals: numpy numbers and
non-finite floats to strict JSON and back (:func:`to_jsonable`, :func:`from_jsonable`),
and a file's sha256 (:func:`file_sha256`). Below the store and the plan cache, which
both write sealed JSON beside their files.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np


def to_jsonable(value: Any) -> Any:
    """numpy scalars and arrays -> Python numbers and lists, recursively; a non-finite
    float (numpy's or Python's, in an array or not) -> ``None`` for NaN and ``"inf"`` /
    ``"-inf"``, so the output is strict JSON and ``to_jsonable`` of what it returned, or of
    that read back from JSON, is the same (the records' results seal relies on it)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else str(value)
    return value


def from_jsonable(value: Any) -> Any:
    """The numbers :func:`to_jsonable` wrote: ``"inf"`` / ``"-inf"`` -> float infinities and
    ``None`` -> NaN, recursively (for the results fields of a record, whose numbers are
    all floats; ``to_jsonable`` of the output is the input, so the results seal holds)."""
    if isinstance(value, dict):
        return {k: from_jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_jsonable(v) for v in value]
    if value is None:
        return math.nan
    if value in ("inf", "-inf"):
        return float(value)
    return value


def file_sha256(path: Path) -> str:
    """sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
