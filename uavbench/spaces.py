"""The search-space types a method declares its tunable settings with
(``MethodSpec.search_space``: base settings -> {name: :class:`LogUniform` |
:class:`Uniform` | :class:`Choice`}). A method's file imports them from here, the tuning
driver (:mod:`uavbench.tuning`) maps them to Ray Tune's samplers."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class LogUniform:
    """A positive number drawn log-uniformly from [low, high]."""

    low: float
    high: float


@dataclass(frozen=True)
class Uniform:
    """A number drawn uniformly from [low, high]."""

    low: float
    high: float


@dataclass(frozen=True)
class Choice:
    """One of ``options``: values of the field, or dicts of fields set together."""

    options: tuple
