"""The README and docs/ point at things that exist: repository paths in code spans,
Markdown links (their #anchors included) and dotted names of the code; and so do the
Sphinx cross-references (:func:, :class:, ...) of the code's docstrings."""

from __future__ import annotations

import builtins
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
HYPOTHETICAL = {"baselines/mymethod.py"}  # the README's "Adding a method" example
NOT_CODE = {"deploy.fleet_search", "env.state", "env.state_space", "uavbench.baselines.mymethod"}
"""A scenario key, methods of an environment instance, and the README's example."""


def _text(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_code_span_paths_exist(doc):
    spans = re.findall(r"`([\w./-]+/[\w.-]+\.(?:py|md|yaml|sh|png|json|tex|html))`", _text(doc))
    missing = [s for s in spans if s not in HYPOTHETICAL and not (ROOT / s).exists()]
    assert not missing, f"{doc.name} names missing files: {missing}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_links_and_anchors_resolve(doc):
    for target in re.findall(r"\]\(([^)\s]+)\)", _text(doc)):
        if re.match(r"[a-z]+:", target):
            continue  # a URL
        path, _, anchor = target.partition("#")
        file = (doc.parent / path).resolve() if path else doc
        assert file.exists(), f"{doc.name} links to missing {target}"
        if anchor:
            headings = re.findall(r"^#+ (.+)$", _text(file), flags=re.M)
            assert anchor in {_slug(h) for h in headings}, f"{doc.name}: no anchor {target}"


def _modules() -> dict[str, str]:
    """Short module names (``store``, ``sca``, ``train``) -> their import path."""
    names = {}
    for folder in ("uavbench", "baselines", "learners"):  # uavbench's name wins a clash
        for file in sorted((ROOT / folder).glob("*.py")):
            names.setdefault(file.stem, _import_name(file))
    names.pop("__init__", None)
    return names


def _is_submodule(package: str, name: str) -> bool:
    if not hasattr(importlib.import_module(package), "__path__"):
        return False  # a module, not a package
    return importlib.util.find_spec(f"{package}.{name}") is not None


def _resolves(module: str, attrs: list[str]) -> bool:
    obj = importlib.import_module(module)
    for attr in attrs:
        if not hasattr(obj, attr):
            return False
        obj = getattr(obj, attr)
    return True


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_dotted_names_exist(doc):
    modules = _modules()
    bad = []
    for name in re.findall(r"`((?:ub|uavbench|[a-z_]+)\.[A-Za-z_][\w.]*)[`(]", _text(doc)):
        head, *attrs = name.split(".")
        if name in NOT_CODE or attrs[-1] in {"py", "npz", "yaml", "md", "json"}:
            continue
        if head in ("ub", "uavbench"):
            module = "uavbench"
            while attrs and _is_submodule(module, attrs[0]):
                module, attrs = f"{module}.{attrs[0]}", attrs[1:]
        elif head in modules:
            module = modules[head]
        else:
            continue  # not a module of this repository (np.float64, torch.load ...)
        if not _resolves(module, attrs):
            bad.append(name)
    assert not bad, f"{doc.name} names what the code lacks: {bad}"


# --------------------------------------------------------------------------- docstrings

THIRD_PARTY = {"np", "numpy", "torch", "scipy", "cvxpy", "casadi", "pettingzoo", "gymnasium"}
THIRD_PARTY |= {"ray", "pandas", "matplotlib", "optuna", "pyswarms"}
SOURCES = [
    f
    for folder in ("uavbench", "baselines", "learners")
    for f in sorted((ROOT / folder).rglob("*.py"))
    if f.stem != "__main__"
]


def _import_name(file: Path) -> str:
    parts = list(file.relative_to(ROOT).with_suffix("").parts)
    if parts[0] in ("baselines", "learners"):
        parts.insert(0, "uavbench")
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _walk(obj, attrs: list[str], source: str) -> bool:
    """Follow ``attrs`` from ``obj``: submodules first, then attributes; the last may be
    a dataclass field or an attribute set on ``self`` in ``source``."""
    for i, attr in enumerate(attrs):
        package = getattr(obj, "__path__", None) is not None
        if package and importlib.util.find_spec(f"{obj.__name__}.{attr}") is not None:
            obj = importlib.import_module(f"{obj.__name__}.{attr}")
        elif hasattr(obj, attr):
            obj = getattr(obj, attr)
        else:
            fields = getattr(obj, "__dataclass_fields__", {})
            last = i == len(attrs) - 1
            return last and (attr in fields or f"self.{attr} =" in source)
    return True


def _resolves_in(module, ref: str, source: str) -> bool:
    """A Sphinx cross-reference of ``module``'s docstrings: a name of the module (or a
    member of one of its classes), of uavbench, or of a module by its short name."""
    head, *rest = ref.split(".")
    if head in THIRD_PARTY or (not rest and hasattr(builtins, head)):
        return True
    namespace = vars(module)
    if head in namespace and _walk(namespace[head], rest, source):
        return True
    if head in ("uavbench", "baselines", "learners"):
        start = importlib.import_module("uavbench")
        return _walk(start, rest if head == "uavbench" else [head, *rest], source)
    modules = _modules()
    if head in modules and _walk(importlib.import_module(modules[head]), rest, source):
        return True
    classes = [v for v in namespace.values() if isinstance(v, type)]
    own = [c for c in classes if c.__module__ == module.__name__]
    return not rest and any(_walk(c, [head], source) for c in own)


@pytest.mark.parametrize("file", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_docstring_cross_references_resolve(file):
    source = _text(file)
    module = importlib.import_module(_import_name(file))
    refs = re.findall(r":(?:func|class|meth|mod|attr|data|exc|obj):`~?([A-Za-z_][\w.]*)`", source)
    bad = [ref for ref in refs if not _resolves_in(module, ref, source)]
    assert not bad, f"{file.name} refers to what does not exist: {bad}"
