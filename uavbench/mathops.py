"""The few array functions the model's formulas need, for numpy or for casadi.

SPEC 2 and 4 are written once (:mod:`uavbench.channel`, :mod:`uavbench.energy`) over an
:class:`ArrayOps`: the evaluator passes :data:`NUMPY`; the NLP passes :func:`casadi_ops`,
so its symbolic model is the same expression tree as the evaluator's arithmetic.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np


@dataclass(frozen=True)
class ArrayOps:
    """Elementwise functions of one array library."""

    asarray: Callable
    """Input conversion (float64 arrays for numpy; identity for casadi)."""
    sqrt: Callable
    exp: Callable
    atan: Callable
    log2: Callable


NUMPY = ArrayOps(
    asarray=lambda x: np.asarray(x, dtype=np.float64),
    sqrt=np.sqrt,
    exp=np.exp,
    atan=np.arctan,
    log2=np.log2,
)


@cache
def casadi_ops() -> ArrayOps:
    """The casadi functions (imported here, never by ``import uavbench``)."""
    import casadi as ca  # lazy: an optional solver; import uavbench must not load it

    inv_ln2 = 1.0 / math.log(2.0)
    return ArrayOps(
        asarray=lambda x: x,
        sqrt=ca.sqrt,
        exp=ca.exp,
        atan=ca.atan,
        log2=lambda x: ca.log(x) * inv_ln2,
    )
