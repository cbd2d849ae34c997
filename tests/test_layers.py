"""Strict floors: no core module (anything under uavbench/) imports a method package.

The methods live in the repository's top-level baselines/ and learners/, installed as
``uavbench.baselines`` and ``uavbench.learners``; they build on the core, never the
other way round. Every module under uavbench/ is parsed with :mod:`ast` and every node
is walked (function bodies included, so a lazy import counts too). An import of
``baselines``, ``learners``, ``uavbench.baselines``, ``uavbench.learners`` (or anything
below them), a relative one that resolves there (``.baselines``, ``..learners``,
``from . import baselines``) or ``importlib.import_module`` / ``__import__`` of such a
literal name fails the test. The registry (uavbench/registry.py) names the methods as
``"module:attr"`` strings and imports them by variable at call time; strings are not
imports, so it passes the same check with no exception.
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import write_file as _write

import uavbench
from uavbench import registry

CORE = Path(uavbench.__file__).resolve().parent
METHOD_PACKAGES = ("baselines", "learners")

ALLOWED: dict[str, str] = {}
"""Core modules (path relative to the package, posix) allowed to import a method
package, each with its reason. None today: the loiter/hover constructions the
environment and the references need live in uavbench/trajectories.py."""


def _forbidden_prefixes(package: str) -> tuple[str, ...]:
    names = {*METHOD_PACKAGES}
    for root in {package, "uavbench"}:
        names |= {f"{root}.{m}" for m in METHOD_PACKAGES}
    return tuple(sorted(names))


def _is_forbidden(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def _module_package(path: Path, root: Path, package: str) -> str:
    """The dotted package that ``path`` (a module under ``root``) lives in."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join([package, *parts[:-1]])


def _imported_names(node: ast.AST, here: str) -> list[str]:
    """The absolute module names an import node (or a literal dynamic import) brings in;
    ``here`` is the package of the module the node is in (for relative imports)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    if isinstance(node, ast.ImportFrom):
        if node.level:
            parts = here.split(".")
            base = ".".join(parts[: len(parts) - (node.level - 1)])
            module = f"{base}.{node.module}" if node.module else base
        else:
            module = node.module or ""
        return [module, *(f"{module}.{alias.name}" for alias in node.names)]
    if isinstance(node, ast.Call) and node.args:
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
        first = node.args[0]
        if name in ("import_module", "__import__") and isinstance(first, ast.Constant):
            if isinstance(first.value, str):
                return [first.value]
    return []


def core_modules(root: Path) -> list[Path]:
    """Every module under ``root``, any method package folder inside it left out (the
    methods are top-level folders of the repository, so there is none today)."""
    return sorted(
        p
        for p in root.rglob("*.py")
        if not any(part in METHOD_PACKAGES for part in p.relative_to(root).parts[:-1])
    )


def layer_violations(root: Path, package: str, allowed: dict[str, str] | None = None) -> list[str]:
    """``"file:line imports name"`` for each import of a method package by a module under
    ``root`` (the folder of package ``package``), the ``allowed`` modules left out."""
    allowed = allowed or {}
    prefixes = _forbidden_prefixes(package)
    found = []
    for path in core_modules(root):
        rel = path.relative_to(root).as_posix()
        if rel in allowed:
            continue
        here = _module_package(path, root, package)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            for name in _imported_names(node, here):
                if _is_forbidden(name, prefixes):
                    found.append(f"{package}/{rel}:{node.lineno} imports {name}")
                    break  # one report per import statement
    return found


def test_core_never_imports_a_method():
    broken = layer_violations(CORE, "uavbench", ALLOWED)
    assert not broken, (
        "core modules import a method package (move what they need into the core, e.g. "
        "uavbench/trajectories.py, or add an ALLOWED entry with its reason):\n  "
        + "\n  ".join(broken)
    )


def test_every_core_module_is_checked():
    """The scan is not vacuous: it reaches the core's modules and the report's."""
    checked = {p.relative_to(CORE).as_posix() for p in core_modules(CORE)}
    for expected in ("env.py", "references.py", "registry.py", "trajectories.py"):
        assert expected in checked, f"uavbench/{expected} was not checked"
    assert any(c.startswith("report/") for c in checked), "uavbench/report/ was not checked"
    assert len(checked) > 30, f"only {len(checked)} core modules checked: {sorted(checked)}"


def test_allowed_exceptions_are_needed():
    """Every ALLOWED entry names an existing module that still imports a method; a stale
    exception is removed rather than kept."""
    for rel, reason in ALLOWED.items():
        assert (CORE / rel).is_file(), f"ALLOWED names uavbench/{rel}, which does not exist"
        assert reason.strip(), f"ALLOWED uavbench/{rel} gives no reason"
        only = {r: v for r, v in ALLOWED.items() if r != rel}
        assert any(
            v.startswith(f"uavbench/{rel}:") for v in layer_violations(CORE, "uavbench", only)
        ), f"uavbench/{rel} no longer imports a method package: drop it from ALLOWED"


def test_registry_names_methods_by_string_only():
    """The registry points at every method package by ``"module:attr"`` strings and
    imports none of them itself."""
    targets = list(registry.METHODS.values())
    assert all(isinstance(t, str) and ":" in t for t in targets), targets
    assert {t.split(".")[1] for t in targets} == set(METHOD_PACKAGES), targets
    assert "registry.py" not in ALLOWED, "the registry needs no exception"
    broken = [
        v for v in layer_violations(CORE, "uavbench") if v.startswith("uavbench/registry.py:")
    ]
    assert not broken, f"the registry imports a method package: {broken}"


def test_checker_catches_planted_violations(tmp_path):
    root = tmp_path / "fakepkg"
    _write(root, "__init__.py", "")
    _write(root, "clean.py", 'import numpy\nfrom . import plan\nT = "uavbench.baselines.x:Y"\n')
    _write(root, "lookalike.py", "from .baselinesque import x\nimport learnerslib\n")
    _write(root, "lazy.py", "def f():\n    from uavbench.baselines.heuristics import loiter_plan\n")
    _write(root, "top.py", "import learners.train as t\n")
    _write(root, "rel.py", "from .baselines import heuristics\n")
    _write(root, "sub/__init__.py", "")
    _write(root, "sub/up.py", "class A:\n    def m(self):\n        from ..learners import specs\n")
    _write(root, "sub/name.py", "from .. import baselines\n")
    _write(
        root, "dyn.py", 'import importlib\nM = importlib.import_module("uavbench.learners.specs")\n'
    )
    _write(root, "baselines/ignored.py", "import learners\n")  # a method folder: not core

    broken = layer_violations(root, "fakepkg")
    assert sorted(broken) == [
        "fakepkg/dyn.py:2 imports uavbench.learners.specs",
        "fakepkg/lazy.py:2 imports uavbench.baselines.heuristics",
        "fakepkg/rel.py:1 imports fakepkg.baselines",
        "fakepkg/sub/name.py:1 imports fakepkg.baselines",
        "fakepkg/sub/up.py:3 imports fakepkg.learners",
        "fakepkg/top.py:1 imports learners.train",
    ], broken
    allowed = {"lazy.py": "test", "top.py": "test"}
    left = layer_violations(root, "fakepkg", allowed)
    assert not any("lazy.py" in v or "top.py" in v for v in left), left
    assert len(left) == 4, left


# --------------------------------------------------------------------------- layer order

LAYERS: dict[str, tuple[str, ...]] = {
    "base": (
        "atomic", "console", "fields", "jsonable", "mathops", "progress", "registry", "spaces",
        "settings", "version", "yamlio",
    ),
    "physics": (
        "channel", "deploy", "disturbances", "energy", "geometry", "params", "plan",
        "reference", "scenario", "sim", "subproblems",
    ),
    "evaluator": (
        "anytime", "bounds", "env", "env_world", "evaluator", "failure", "generator", "pool",
        "problems", "realised_bound", "references", "slot_relaxation", "trajectories",
    ),
    "methods": ("closedloop", "methods", "plancache"),
    "store": ("costs", "freshness", "jobs", "labels", "shards", "store", "tuned"),
    "runner": ("executors", "merge", "runner", "tuning"),
    "report": ("report",),
    "cli": ("__init__", "__main__", "cli", "cli_parser", "pettingzoo_env"),
}  # fmt: skip
"""The declared floors of the core, lowest first (docs/architecture.md): a module imports
only modules of its own floor or below. ``report`` is the whole ``uavbench/report/``
package; ``__init__`` is the package facade (``import uavbench``), at the top with the
command line and the PettingZoo adapter. A new module gets a floor here, or the test
fails."""

UPWARD_ALLOWED: dict[tuple[str, str], str] = {}
"""(importer, imported) pairs allowed to run up a floor, with the reason. None today."""

DATA_PACKAGES = ("scenarios", "profiles", "data")
"""Folders of data (shipped scenario and profile YAML, bound files), not code."""


def module_name(path: Path, root: Path) -> str:
    """``report/build.py`` -> ``report.build``; ``__init__.py`` -> ``__init__``."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if len(parts) > 1 and parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def floor_of(module: str, layers: dict[str, tuple[str, ...]]) -> int | None:
    for i, members in enumerate(layers.values()):
        if module in members or module.split(".")[0] in members and "." in module:
            return i
    return None


def _local_targets(node: ast.AST, here: str, package: str, modules: set[str]) -> set[str]:
    """The modules under ``package`` (names relative to it; the facade is ``__init__``)
    an import node brings in: ``from .report import build`` is ``report.build``, ``from .
    import scenarios`` a data package (nothing), ``from . import __version__`` the
    facade, ``from .plan import Plan`` and ``import uavbench.plan`` ``plan``."""
    names = _imported_names(node, here)
    if isinstance(node, ast.ImportFrom):  # the base module, then base.alias per alias
        base, members = names[0], names[1:]
        subs = [m for m in members if _is_module(_relative(m, package), modules)]
        names = subs + ([base] if len(subs) < len(members) else [])
    found = set()
    for full in names:
        target = _relative(full, package)
        while target and target not in modules and target.split(".")[0] not in DATA_PACKAGES:
            target = target.rpartition(".")[0]
        if target in modules:
            found.add(target)
    return found


def _relative(full: str, package: str) -> str:
    """``uavbench.plan`` -> ``plan``; ``uavbench`` -> ``__init__``; elsewhere ``""``."""
    if full == package:
        return "__init__"
    return full[len(package) + 1 :] if full.startswith(package + ".") else ""


def _is_module(name: str, modules: set[str]) -> bool:
    """A module of the package, or one of its data packages."""
    return name in modules or name.split(".")[0] in DATA_PACKAGES


def import_edges(root: Path, package: str) -> list[tuple[str, str, int]]:
    """``(importer, imported, line)`` for every import between modules under ``root``,
    function bodies included."""
    modules = {
        module_name(p, root): p
        for p in core_modules(root)
        if not any(part in DATA_PACKAGES for part in p.relative_to(root).parts[:-1])
    }
    edges = []
    for name, path in modules.items():
        here = _module_package(path, root, package)
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            targets = _local_targets(node, here, package, set(modules)) - {name}
            edges += [(name, target, node.lineno) for target in sorted(targets)]
    return edges


def upward_imports(root, package, layers, allowed=None) -> tuple[list[str], list[str]]:
    """(modules with no floor, ``"a:line imports b"`` for each import up a floor)."""
    allowed = allowed or {}
    names = {module_name(p, root) for p in core_modules(root)}
    names = {n for n in names if n.split(".")[0] not in DATA_PACKAGES}
    unplaced = sorted(n for n in names if floor_of(n, layers) is None)
    up = []
    for src, dst, line in import_edges(root, package):
        a, b = floor_of(src, layers), floor_of(dst, layers)
        if a is not None and b is not None and b > a and (src, dst) not in allowed:
            up.append(f"{src}:{line} imports {dst}")
    return unplaced, up


def import_circles(root: Path, package: str) -> list[list[str]]:
    """The groups of modules that import each other in a loop (strongly connected
    components of more than one module, function-body imports included)."""
    graph: dict[str, set[str]] = {}
    for src, dst, _ in import_edges(root, package):
        graph.setdefault(src, set()).add(dst)
        graph.setdefault(dst, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while not group or group[-1] != v:
                group.append(stack.pop())
            if len(group) > 1:
                circles.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_every_import_keeps_the_layer_order():
    unplaced, up = upward_imports(CORE, "uavbench", LAYERS, UPWARD_ALLOWED)
    assert not unplaced, f"give these modules a floor in LAYERS: {unplaced}"
    assert not up, "imports that run up a floor:\n  " + "\n  ".join(up)
    assert len(UPWARD_ALLOWED) <= 3, "at most 3 upward imports, each with its reason"


def test_no_import_circles():
    circles = import_circles(CORE, "uavbench")
    assert not circles, f"modules importing each other in a loop: {circles}"


def test_layer_checker_catches_planted_violations(tmp_path):
    root = tmp_path / "fakepkg"
    _write(root, "__init__.py", "from .low import x\n")
    _write(root, "low.py", "def f():\n    from .high import y\n")  # up: a circle of 3
    _write(root, "high.py", "from fakepkg.low import x\nfrom . import mid\n")
    _write(root, "mid.py", "import fakepkg.low\nfrom . import scenarios\n")
    _write(root, "facade.py", "from fakepkg import x\n")  # up: the facade is on top
    _write(root, "new.py", "")
    _write(root, "scenarios/paper.py", "")
    _write(root, "scenarios/__init__.py", "")  # data: not a module to place
    _write(root, "sub/__init__.py", "")
    _write(root, "sub/deep.py", "from ..high import y\n")
    layers = {"a": ("low", "facade"), "b": ("mid", "sub"), "c": ("high", "__init__")}
    unplaced, up = upward_imports(root, "fakepkg", layers)
    assert unplaced == ["new"], unplaced
    assert up == ["facade:1 imports __init__", "low:2 imports high", "sub.deep:1 imports high"]
    assert import_circles(root, "fakepkg") == [["high", "low", "mid"]]
    _, up = upward_imports(root, "fakepkg", layers, {("low", "high"): "test"})
    assert up == ["facade:1 imports __init__", "sub.deep:1 imports high"], up
