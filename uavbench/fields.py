"""Strict field readers for every YAML file the suite reads (scenarios, their
``disturbances:`` block, profiles), in one place.

A reader checks one value or one mapping and raises a one-line error naming where it
is (``users.hotspots[1].count must be >= 1, got -3``). The readers are the same for
every file; only the error class differs, so each file type gets its own
:class:`Fields` bound to its error (:data:`SCENARIO`, :data:`PROFILE`). Both error
classes live here so that a module can raise a scenario's error without importing the
scenario loader (this ended the scenario <-> disturbances import circle).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

NUMERIC_STR = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
"""A number written as a string (``"1e-3"``): YAML 1.1 reads ``1e-3`` as a string."""


class ScenarioError(ValueError):
    """A scenario file or override that is not a valid scenario."""


class ProfileError(ValueError):
    """A profile file that is not a valid profile, or a job of it that cannot run."""


@dataclass(frozen=True)
class Fields:
    """The strict readers, raising ``error`` (a ``ValueError`` subclass)."""

    error: type[ValueError]

    def keys(self, block: Any, where: str, allowed: set, required: set = frozenset()) -> None:
        """``block`` is a mapping whose keys are among ``allowed`` and include ``required``."""
        if not isinstance(block, dict):
            raise self.error(f"{where} must be a mapping, got {type(block).__name__}")
        unknown = set(block) - set(allowed)
        if unknown:
            raise self.error(
                f"{where}: unknown key(s) {sorted(map(str, unknown))}; allowed: {sorted(allowed)}"
            )
        missing = set(required) - set(block)
        if missing:
            raise self.error(f"{where}: missing key(s) {sorted(missing)}")

    def num(self, value: Any, where: str, minimum: float | None = None, strict: bool = False):
        """A finite number (a numeric string too), ``>= minimum`` (``>`` when ``strict``)."""
        if isinstance(value, str) and NUMERIC_STR.match(value.strip()):
            value = float(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(f"{where} must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(f"{where} must be finite, got {value}")
        if minimum is not None and (value <= minimum if strict else value < minimum):
            op = ">" if strict else ">="
            raise self.error(f"{where} must be {op} {minimum:g}, got {value:g}")
        return value

    def integer(
        self, value: Any, where: str, minimum: int | None = None, maximum: int | None = None
    ):
        """An integer (not a bool) in ``[minimum, maximum]``."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"{where} must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(f"{where} must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise self.error(f"{where} must be <= {maximum:.0e}, got {value}")
        return value

    def string(self, value: Any, where: str) -> str:
        """A string."""
        if not isinstance(value, str):
            raise self.error(f"{where} must be a string, got {value!r}")
        return value

    def point(self, value: Any, where: str) -> tuple[float, float]:
        """A pair ``[x, y]`` of finite numbers."""
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.error(f"{where} must be a pair [x, y], got {value!r}")
        return (self.num(value[0], f"{where}[0]"), self.num(value[1], f"{where}[1]"))

    def flag(self, value: Any, where: str) -> bool:
        """``true`` or ``false`` (not 0 / 1)."""
        if not isinstance(value, bool):
            raise self.error(f"{where} must be true or false")
        return value

    def seeds(self, value: Any, where: str) -> list:
        """A non-empty list of non-negative integers."""
        if (
            not isinstance(value, list)
            or not value
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
        ):
            raise self.error(f"{where} must be a non-empty list of non-negative integers")
        return value


SCENARIO = Fields(ScenarioError)
"""The readers of a scenario file and its ``disturbances:`` block."""
PROFILE = Fields(ProfileError)
"""The readers of a profile file."""
