"""The method registry: an explicit dict, name -> "module:attribute", imported lazily.

Adding a method is one file (a module exposing a :class:`~uavbench.methods.MethodSpec`)
and one line here. Nothing registers itself; nothing heavy is imported until a
method is used, so ``import uavbench`` stays free of torch, casadi, cvxpy and
pyswarms.
"""

from __future__ import annotations

import importlib
import importlib.util

METHODS: dict[str, str] = {
    "hover": "uavbench.baselines.heuristics:HOVER",
    "loiter": "uavbench.baselines.heuristics:LOITER",
    "gpso": "uavbench.baselines.pso:GPSO",
    "opso": "uavbench.baselines.pso:OPSO",
    "nlp": "uavbench.baselines.nlp:NLP",
    "sca": "uavbench.baselines.sca:SCA",
    "matd3": "uavbench.learners.specs:MATD3",
    "maddpg": "uavbench.learners.specs:MADDPG",
    "matd3-strong": "uavbench.learners.specs:MATD3_STRONG",
}


class MethodError(ValueError):
    """Unknown method, or a method whose module is missing or broken."""


def _installed(target: str) -> bool:
    module = target.split(":")[0]
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def methods() -> list[str]:
    """Registered method names whose module is present in this installation."""
    return [name for name, target in METHODS.items() if _installed(target)]


def get_method(name: str):
    """Import and return the MethodSpec registered under ``name``."""
    if name not in METHODS:
        raise MethodError(f"unknown method {name!r}; registered: {', '.join(methods())}")
    module_name, attr = METHODS[name].split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise MethodError(
            f"method {name!r} needs {exc.name or module_name!r}, which is not installed "
            "(pip install 'uavbench[all]')"
        ) from exc
    try:
        return getattr(module, attr)
    except AttributeError:
        raise MethodError(f"method {name!r}: {module_name} has no attribute {attr!r}") from None
