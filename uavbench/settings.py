"""Validation helpers for the methods' settings dataclasses.

Every method's settings are one frozen dataclass (``PSOSettings``,
``NLPSettings``, ``SCASettings``, ``MATD3Config``, ...) with a docstring under
each field. Its ``__post_init__`` calls these helpers, so a wrong type or a
value out of range is a :class:`SettingsError` naming the method, the field
and the value, raised before any work starts. Vocabulary: a *budget* is a name
(``quick``, ``paper``, ``tuned``); the *settings* are the resolved, validated
object a method's ``solve`` receives (:meth:`uavbench.methods.MethodSpec.resolve_budget`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

CLUSTERINGS = ("takm", "ckm")


class SettingsError(ValueError):
    """A method setting of the wrong type or out of its range."""


def show(value: Any) -> str:
    """A value as the user wrote it (numpy scalars as plain numbers)."""
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()
    return repr(value)


def _fail(obj, name: str, what: str) -> None:
    raise SettingsError(f"{_owner(obj)}: {name} must be {what}, got {show(getattr(obj, name))}")


def _owner(obj) -> str:
    return getattr(obj, "method_name", type(obj).__name__)


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_ints(obj, *names: str, minimum: int = 1) -> None:
    """Each field is an integer >= minimum."""
    for name in names:
        if not (_is_int(getattr(obj, name)) and getattr(obj, name) >= minimum):
            _fail(obj, name, f"an integer >= {minimum}")


def check_numbers(
    obj, *names: str, low: float | None = None, high: float | None = None, low_open: bool = False
) -> None:
    """Each field is a finite number in [low, high] (``(low, high]`` with ``low_open``)."""
    for name in names:
        value = getattr(obj, name)
        ok = _is_number(value)
        if ok and low is not None:
            ok = value > low if low_open else value >= low
        if ok and high is not None:
            ok = value <= high
        if not ok:
            lo = "" if low is None else f"{'>' if low_open else '>='} {low:g}"
            hi = "" if high is None else f"<= {high:g}"
            _fail(
                obj,
                name,
                "a finite number"
                + (f" {lo}" if lo else "")
                + (" and " if lo and hi else " " if hi else "")
                + hi,
            )


def check_bools(obj, *names: str) -> None:
    """Each field is True or False."""
    for name in names:
        if not isinstance(getattr(obj, name), bool):
            _fail(obj, name, "true or false")


def check_choice(obj, name: str, choices: tuple) -> None:
    """The field is one of ``choices``."""
    if getattr(obj, name) not in choices:
        _fail(obj, name, f"one of {', '.join(map(str, choices))}")


def as_dict(settings) -> dict:
    """JSON-ready fields of a settings dataclass (tuples as lists)."""
    return {
        k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(settings).items()
    }


def json_form(value):
    """``value`` as it reads back from JSON (tuples as lists, keys sorted, others as str):
    the form in which settings from a record or a tuned file are compared."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def changed_fields(ran: dict, now: dict, defaults: dict) -> list[str]:
    """The settings fields in which ``ran`` and ``now`` differ, sorted. A field either
    lacks counts as ``defaults``' value (it was written before the field existed, i.e.
    without it); a field neither has nor ``defaults`` knows counts as changed."""
    ran, now, defaults = json_form(ran), json_form(now), json_form(defaults)
    missing = object()
    return sorted(
        k
        for k in set(ran) | set(now)
        if ran.get(k, defaults.get(k, missing)) != now.get(k, defaults.get(k, missing))
    )


def field_names(settings_type) -> list[str]:
    """The settings a budget or ``--config`` may name."""
    return [f.name for f in dataclasses.fields(settings_type)]
